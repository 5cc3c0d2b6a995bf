"""The reward ranking check (marl_atc.evaluation.reward_ranking, eval/reward_ranking.py)."""

import math
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from marl_atc.baselines.registry import make_policy
from marl_atc.evaluation.protocol import day_config
from marl_atc.evaluation.reward_ranking import (
    BaselineScore,
    Ranking,
    rank_baselines,
    reward_config,
    reward_label,
)
from marl_atc.sim import BatchedAirspace, SimConfig
from marl_atc.task import RewardConfig, Task, TaskConfig

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf" / "reward"


@pytest.fixture(scope="module")
def short_day():
    """1 hour at 1x, seed 0, under the paper's and the safety reward."""
    return {name: rank_baselines(reward_config(name, conf_dir=CONF), hours=1.0, density=1.0,
                                 seeds=[0])
            for name in ("paper", "safety")}


def loop_return(name, reward, hours, density, seed):
    """The plain reference: fly one airspace, add every reward paid to an aircraft present at
    the step's start, one slot at a time."""
    cfg = day_config(density, hours * 3600.0, base=SimConfig())
    sim = BatchedAirspace(cfg, 1)
    task = Task(TaskConfig(reward=reward))
    sim.reset(seeds=[seed])
    task.sync(sim)
    policy = make_policy(name)
    policy.reset(sim, [seed])
    total = 0.0
    while not sim.done.all():
        actions = policy.act(sim, None)
        task.begin_step(sim)
        res = sim.step(actions)
        r = task.rewards(sim, res)
        for i in range(r.shape[1]):
            if res.was_present[0, i]:
                total += float(r[0, i])
    return total / int(sim.n_spawned[0]), int(sim.los_events[0]), int(sim.crash_events[0])


@pytest.mark.parametrize("reward_name", ["paper", "safety"])
def test_figures_equal_a_plain_loop(short_day, reward_name):
    ranking = short_day[reward_name]
    for name, score in ranking.scores.items():
        per_aircraft, los, crashes = loop_return(name, ranking.reward, 1.0, 1.0, 0)
        assert score.mean == pytest.approx(per_aircraft, rel=1e-12, abs=1e-9)
        assert int(score.los_events.sum()) == los and int(score.crash_events.sum()) == crashes
        assert score.std == 0.0


def test_paper_reward_is_not_fit_and_safety_is(short_day):
    paper, safety = short_day["paper"], short_day["safety"]
    assert paper.scores["nominal"].mean > paper.scores["mvp"].mean
    assert not paper.fit and "verdict: NOT FIT" in paper.format("paper")
    assert safety.fit and "verdict: FIT" in safety.format("safety")
    # the same traffic under both rewards: same aircraft, same conflicts
    for name in ("noop", "nominal", "mvp"):
        a, b = paper.scores[name], safety.scores[name]
        assert np.array_equal(a.n_spawned, b.n_spawned)
        assert np.array_equal(a.los_events, b.los_events)
    assert paper.scores["mvp"].los_events.sum() < paper.scores["nominal"].los_events.sum()


def test_mean_spread_and_verdict_rule():
    """Mean and population std over seeds, as `statistics`; FIT needs mvp − nominal > 2 spread
    and nominal > noop."""
    def score(name, per_aircraft):
        n = np.full(len(per_aircraft), 100)
        return BaselineScore(name, list(range(len(n))), np.array(per_aircraft) * n, n,
                             np.zeros(len(n), int), np.zeros(len(n), int))

    vals = {"noop": [-90.0, -95.0, -100.0], "nominal": [100.0, 104.0, 96.0],
            "mvp": [112.0, 108.0, 110.0]}
    r = Ranking(RewardConfig(), 6.0, 1.0, [0, 1, 2],
                {k: score(k, v) for k, v in vals.items()})
    for k, v in vals.items():
        assert r.scores[k].mean == pytest.approx(statistics.fmean(v))
        assert r.scores[k].std == pytest.approx(statistics.pstdev(v))
    spread = max(statistics.pstdev(vals["mvp"]), statistics.pstdev(vals["nominal"]))
    assert r.spread == pytest.approx(spread)
    assert r.mvp_margin == pytest.approx(10.0) and 10.0 > 2 * spread and r.fit
    r.scores["mvp"] = score("mvp", [104.0, 100.0, 102.0])      # +2 < 2 spread
    assert not r.fit
    r.scores["mvp"] = score("mvp", [200.0, 200.0, 200.0])
    r.scores["noop"] = score("noop", [300.0, 300.0, 300.0])    # goal not paid
    assert not r.fit


def test_reward_config_presets_and_overrides():
    assert reward_config() == RewardConfig()
    assert reward_config("paper", conf_dir=CONF) == RewardConfig()
    assert reward_label(RewardConfig()) == "paper"
    safety = reward_config("safety", conf_dir=CONF)
    assert safety.safety and safety.los_penalty < 0 and safety.goal_reward > 0
    cp = reward_config(None, ["conflict_penalty=-50", "reward.gamma=0.95"])
    assert (cp.conflict_penalty, cp.gamma) == (-50.0, 0.95)
    assert reward_label(cp) == "conflict_penalty=-50.0, gamma=0.95"
    assert reward_config(CONF / "safety.yaml") == safety
    for bad, match in ((("safty", ()), "unknown reward preset"),
                       ((None, ["conflict_penalti=-1"]), "conflict_penalti"),
                       ((None, ["conflict_penalty"]), "key=value"),
                       ((None, ["los_penalty=5"]), "los_penalty"),
                       ((None, ["gamma=abc"]), "gamma")):
        with pytest.raises(ValueError, match=match):
            reward_config(*bad, conf_dir=CONF)


def test_cli_prints_a_table_and_rejects_a_bad_key():
    cmd = [sys.executable, str(ROOT / "eval" / "reward_ranking.py")]
    proc = subprocess.run(cmd + ["--reward", "safety", "--hours", "0.25", "--seeds", "0", "1"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("reward: safety (") and "los_penalty=" in lines[0]
    assert [ln.split()[0] for ln in lines[3:6]] == ["noop", "nominal", "mvp"]
    assert lines[6].startswith("verdict: ")
    assert all(math.isfinite(float(ln.split()[1])) for ln in lines[3:6])
    proc = subprocess.run(cmd + ["--set", "bogus=1"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and proc.stderr.startswith("error: ") and "bogus" in proc.stderr
