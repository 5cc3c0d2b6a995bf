"""The flags the third-party training scripts share (marl_atc/env/train_scripts.py)."""

import argparse

import pytest
import yaml

import marl_atc
from marl_atc.env.train_scripts import (
    ROOT_CONF_REWARD,
    add_env_arguments,
    env_kwargs,
    reward_preset,
)


def parse(*argv):
    p = argparse.ArgumentParser()
    add_env_arguments(p, fixed_agents=True)
    return p.parse_args(list(argv))


def test_reward_flag_flies_the_preset_file_of_conf_reward():
    """``--reward safety``: the env's task pays exactly conf/reward/safety.yaml's costs (the
    file Hydra's ``reward=safety`` reads); the default is the paper's reward."""
    with open(ROOT_CONF_REWARD / "safety.yaml") as f:
        want = yaml.safe_load(f)
    kw = env_kwargs(parse("--traffic", "poisson", "--duration-s", "600", "--reward", "safety"))
    reward = marl_atc.parallel_env(**kw).env.task.config.reward
    for name, value in want.items():
        if not (isinstance(value, str) and "${" in value):
            assert getattr(reward, name) == value, name
    assert reward.los_penalty < 0
    paper = marl_atc.parallel_env(**env_kwargs(parse("--traffic", "poisson"))).env.task
    assert paper.config.reward == marl_atc.task.RewardConfig()


def test_unknown_reward_is_refused():
    with pytest.raises(SystemExit):
        parse("--reward", "kind")
    with pytest.raises(ValueError, match="reward must be one of"):
        reward_preset("kind")
