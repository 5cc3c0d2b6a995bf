"""Baseline controllers and the learned-policy wrapper on the batched core."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from marl_atc.baselines import (
    BASELINES,
    NOMINAL_ORDER,
    GroupedPolicy,
    LearnedPolicy,
    MVPPolicy,
    NominalPolicy,
    NoopPolicy,
    RandomPolicy,
    make_policy,
)
from marl_atc.baselines.mvp import conflict_matrix, nearest_action
from marl_atc.models import GraphNet, ModelConfig
from marl_atc.sim import BatchedAirspace, ObsSpec, SimConfig, obs_dim
from marl_atc.sim.core import OUTCOME_EXIT
from marl_atc.sim.goal import at_goal


def ac(x, y, heading, z=8000.0, speed=230.0, pair=0, dz=None, ds=None, dh=None, t=0.0):
    return dict(t_s=t, x_m=x, y_m=y, z_m=z, heading_deg=heading, speed_mps=speed,
                desired_alt_m=z if dz is None else dz,
                desired_speed_mps=speed if ds is None else ds,
                desired_heading_deg=heading if dh is None else dh, pair=pair)


def scenario(items, step_limit=1000, b=1):
    cfg = SimConfig()
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = items
    cfg.traffic.step_limit = step_limit
    sim = BatchedAirspace(cfg, b)
    sim.reset(seeds=list(range(b)))
    return sim


def fly_until_done(sim, policy, max_steps=2000):
    policy.reset(sim, list(range(sim.n_airspaces)))
    for _ in range(max_steps):
        if sim.done.all():
            break
        sim.step(policy.act(sim))
    return sim


# Two aircraft on a collision course, same altitude: head-on 100 km apart, and a 90° crossing
# where both reach the origin at t = 200 s.
HEAD_ON = [ac(0, -50_000, 0), ac(0, 50_000, 180)]
CROSSING = [ac(-46_000, 0, 90), ac(0, -50_000, 0, speed=250)]
# A shallow 30° overtaking-ish convergence with different speeds (both reach P at t = 240 s).
OBLIQUE = [ac(-240 * 230 * np.sin(np.deg2rad(15)), -240 * 230 * np.cos(np.deg2rad(15)), 15),
           ac(240 * 245 * np.sin(np.deg2rad(15)), -240 * 245 * np.cos(np.deg2rad(15)), 345,
              speed=245)]


@pytest.mark.parametrize("items", [HEAD_ON, CROSSING, OBLIQUE],
                         ids=["head_on", "crossing", "oblique"])
def test_mvp_resolves_encounter_that_no_action_crashes(items):
    noop = fly_until_done(scenario(items), NoopPolicy())
    assert noop.crash_events[0] == 1
    sim = fly_until_done(scenario(items), MVPPolicy())
    assert sim.crash_events[0] == 0
    assert sim.los_events[0] == 0          # not even a loss of separation
    rec = sim.finished_records(0)
    assert (rec["outcome"] == OUTCOME_EXIT).all()
    assert rec["correct_exit"].all()       # resumed its desired state after the encounter


def test_mvp_detects_the_pair_conflict_and_only_that():
    sim = scenario(HEAD_ON + [ac(100_000, 0, 90, pair=1)])
    conf = conflict_matrix(sim)
    assert conf[0, 0, 1] and conf[0, 1, 0]
    assert not conf[0, 2].any() and not conf[0, :, 2].any()


def test_nearest_action_mapping():
    sim = scenario([ac(0, 0, 0), ac(50_000, 0, 0, z=10000, pair=1),
                    ac(-50_000, 0, 0, speed=250, pair=2)])
    b = np.zeros(3, np.int64)
    m = np.arange(3)
    east, up, north = [30.0, 0, 0], [0, 0, 25.0], [0, 8.0, 0]
    got = nearest_action(sim, b, m, np.array([east, up, north]))
    assert got.tolist() == [6, 0, 0]   # right turn; at the ceiling no climb; at v_max no +5
    got = nearest_action(sim, b, m, np.array([[-30.0, 0, 0], [0, 0, -25.0], [0, -8.0, 0]]))
    assert got.tolist() == [5, 2, 4]
    got = nearest_action(sim, b, m, np.array([[1.0, 0, 0], [0, 0, 0], [0, 0, 12.0]]))
    assert got.tolist() == [0, 0, 1]


def test_nominal_reaches_desired_state_in_minimum_steps():
    # Δh = +30° (6 steps), Δz = −700 m (7), Δs = +15 m/s (3): 16 steps, heading first.
    sim = scenario([ac(0, -140_000, 0, z=8000, speed=220, dh=30.0, dz=7300.0, ds=235.0)])
    pol = NominalPolicy()
    pol.reset(sim, [0])
    taken = []
    while len(taken) < 20:
        z_d, s_d, h_d = sim.diffs()
        if at_goal(z_d, s_d, h_d, sim.config.airspace)[0, 0]:
            break
        a = pol.act(sim)
        taken.append(int(a[0, 0]))
        sim.step(a)
    assert len(taken) == 16
    assert taken == [6] * 6 + [2] * 7 + [3] * 3
    assert NOMINAL_ORDER == ("heading", "altitude", "speed")
    assert (pol.act(sim) == 0).all()        # at the goal: no further action
    fly_until_done(sim, pol)
    rec = sim.finished_records(0)
    assert rec["n_actions"][0] == 16 and rec["correct_exit"][0]


def test_nominal_turns_the_short_way_across_north():
    sim = scenario([ac(0, -140_000, 355, dh=15.0), ac(0, 140_000, 10, dh=340.0, pair=1)])
    a = NominalPolicy().act(sim)
    assert a[0, 0] == 6 and a[0, 1] == 5


def _conflicted_sim(b=2):
    """A batch where one aircraft of the head-on pair is uncontrollable (pair inside C2)."""
    sim = scenario(HEAD_ON + [ac(100_000, 0, 90, pair=1)], b=b)
    while not sim.in_c2[:, 0, 1].all():
        sim.step(np.zeros((b, sim.n_slots), np.int64))
    assert (~sim.controllable[:, :2]).any(axis=1).all()
    return sim


def test_random_respects_action_mask_and_is_seeded():
    sim = _conflicted_sim()
    mask = sim.action_mask()
    pol = RandomPolicy()
    pol.reset(sim, [11, 12])
    seen = np.zeros((2, sim.n_slots, 7), bool)
    for _ in range(300):
        a = pol.act(sim)
        assert mask[np.arange(2)[:, None], np.arange(sim.n_slots)[None, :], a].all()
        assert (a[~sim.present] == 0).all()
        seen[np.arange(2)[:, None], np.arange(sim.n_slots)[None, :], a] = True
    locked = sim.present & ~sim.controllable
    assert (seen[locked].sum(axis=-1) == 1).all()                   # only action 0
    assert seen[sim.controllable].all()                              # every action occurs
    p1, p2 = RandomPolicy(), RandomPolicy()
    p1.reset(sim, [11, 12])
    p2.reset(sim, [11, 12])
    np.testing.assert_array_equal(p1.act(sim), p2.act(sim))
    # Run b's draws depend on its own seed only.
    p3 = RandomPolicy()
    p3.reset(sim, [99, 12])
    p1.reset(sim, [11, 12])
    np.testing.assert_array_equal(p1.act(sim)[1], p3.act(sim)[1])


def test_baselines_give_no_action_to_uncontrollable_aircraft():
    sim = _conflicted_sim()
    locked = sim.present & ~sim.controllable
    for name in BASELINES:
        pol = make_policy(name)
        pol.reset(sim, [0, 1])
        assert (pol.act(sim)[locked] == 0).all(), name


def test_unknown_policy_name():
    with pytest.raises(ValueError, match="mvp.*nominal.*noop.*random"):
        make_policy("mpv")
    assert isinstance(make_policy("mvp"), MVPPolicy)


def _actor(k=0, layer="gat", seed=0):
    torch.manual_seed(seed)
    return GraphNet(obs_dim(k), 7, layer)


def test_learned_policy_actions_valid_and_greedy():
    sim = _conflicted_sim()
    pol = LearnedPolicy(_actor(), ObsSpec())
    pol.reset(sim, [0, 1])
    a = pol.act(sim)
    assert a.shape == (2, sim.n_slots) and a.dtype == np.int64
    assert ((a >= 0) & (a < 7)).all()
    assert (a[~sim.controllable] == 0).all()
    np.testing.assert_array_equal(a, pol.act(sim))               # greedy: deterministic


def test_learned_sampling_seeded_per_run():
    sim = _conflicted_sim(b=3)
    net = _actor(k=2)
    p1 = LearnedPolicy(net, ObsSpec(n_intruders=2), sample=True)
    p2 = LearnedPolicy(net, ObsSpec(n_intruders=2), sample=True)
    p1.reset(sim, [5, 6, 7])
    p2.reset(sim, [5, 6, 7])
    draws1 = [p1.act(sim) for _ in range(5)]
    draws2 = [p2.act(sim) for _ in range(5)]
    for x, y in zip(draws1, draws2, strict=True):
        np.testing.assert_array_equal(x, y)
        assert (x[~sim.controllable] == 0).all()
    assert any((x != draws1[0]).any() for x in draws1[1:])     # it does sample


def test_grouped_policy_equals_separate_policies():
    sim = _conflicted_sim(b=4)
    nets = [_actor(seed=1), _actor(seed=2)]
    grouped = GroupedPolicy([LearnedPolicy(n, ObsSpec()) for n in nets], [[0, 1], [2, 3]])
    grouped.reset(sim, [0, 1, 0, 1])
    a = grouped.act(sim)
    for k, rows in enumerate(([0, 1], [2, 3])):
        single = LearnedPolicy(nets[k], ObsSpec())
        single.reset(sim, [0, 1, 0, 1])
        np.testing.assert_array_equal(a[rows], single.act(sim)[rows])


def test_make_policy_from_checkpoint(tmp_path):
    from marl_atc.checkpoint import save_checkpoint

    net = _actor(k=3, layer="gcn")
    cfg = {"model": dataclasses.asdict(ModelConfig(layer="gcn")), "sim": {"n_intruders": 3},
           "density": 1.5}
    path = save_checkpoint(tmp_path / "final.pt", {
        "format_version": 1, "actor": net.state_dict(), "critic": {}, "optimizer": {},
        "rng": {}, "config": cfg, "counters": {}, "actor_spec": {"obs_dim": obs_dim(3),
                                                                 "n_actions": 7}})
    pol = make_policy(str(path))
    # A legacy-layout config (the settings inside "sim", no intruder_features) reads as basic.
    assert isinstance(pol, LearnedPolicy) and pol.name == "GCN"
    assert pol.obs == ObsSpec(n_intruders=3)
    sim = _conflicted_sim()
    ref = LearnedPolicy(net, ObsSpec(n_intruders=3))
    np.testing.assert_array_equal(pol.act(sim), ref.act(sim))
    with pytest.raises(FileNotFoundError):
        make_policy(str(tmp_path / "missing.pt"))


def _legacy_checkpoint(path, config, obs_dim_=9):
    from marl_atc.checkpoint import save_checkpoint

    net = GraphNet(obs_dim_, 7, "gat")
    return save_checkpoint(path, {
        "format_version": 1, "actor": net.state_dict(), "critic": {}, "optimizer": {},
        "rng": {}, "config": {"model": {"layer": "gat"}, **config}, "counters": {},
        "actor_spec": {"obs_dim": obs_dim_, "n_actions": 7}})


@pytest.mark.parametrize("config, expected", [
    # Current layout: the settings under "obs".
    ({"obs": {"n_intruders": 2, "intruder_features": "cpa", "cpa_lookahead_s": 200.0},
      "sim": {"cpa_lookahead_s": 300.0}}, ObsSpec(2, "cpa", 200.0)),
    # Legacy layouts (the committed checkpoints): inside "sim", the oldest without a feature set.
    ({"sim": {"n_intruders": 6, "intruder_features": "cpa_goal", "cpa_lookahead_s": 300.0}},
     ObsSpec(6, "cpa_goal")),
    ({"sim": {"n_intruders": 2, "cpa_lookahead_s": 300.0}}, ObsSpec(2, "basic")),
    ({"sim": {"n_intruders": None}}, ObsSpec()),
    ({}, ObsSpec()),
])
def test_obs_spec_from_config_reads_both_layouts(config, expected):
    from marl_atc.baselines.checkpoint import obs_spec_from_config

    assert obs_spec_from_config(config) == expected


def test_checkpoint_observation_settings_are_checked(tmp_path):
    from marl_atc.baselines.checkpoint import load_actor

    bad = _legacy_checkpoint(tmp_path / "bad.pt", {"obs": {"intruder_features": "fancy"}})
    with pytest.raises(ValueError, match="bad.pt.*intruder_features.*fancy"):
        load_actor(bad)
    wide = _legacy_checkpoint(tmp_path / "wide.pt", {"sim": {"n_intruders": 2}})
    with pytest.raises(ValueError, match="wide.pt.*23 features.*takes 9"):
        load_actor(wide)


def test_committed_checkpoints_read_their_observation_settings():
    """Every checkpoint under results/ (all of the legacy layout) loads, and its ObsSpec has
    the width of its actor's input."""
    from pathlib import Path

    from marl_atc.baselines.checkpoint import load_checkpoint, obs_spec_from_config

    paths = sorted((Path(__file__).resolve().parents[1] / "results").rglob("*.pt"))
    if not paths:
        pytest.skip("no committed checkpoints")
    for path in paths:
        state = load_checkpoint(path)
        assert obs_spec_from_config(state["config"]).dim == state["actor_spec"]["obs_dim"], path


def test_learned_policy_compaction_matches_full_slots():
    """Running the net on the present aircraft only (compacted) gives the actions of the
    full, padded slot layout."""
    import torch

    from marl_atc.baselines import LearnedPolicy
    from marl_atc.models import make_actor_net
    from marl_atc.sim import BatchedAirspace, SimConfig, observations

    torch.manual_seed(0)
    cfg = SimConfig(initial_slots=40)
    sim = BatchedAirspace(cfg, n_airspaces=3)
    sim.reset(seed=2)
    for layer in ("gat", "gcn"):
        net = make_actor_net(9 + 7 * 2, layer=layer)
        policy = LearnedPolicy(net, ObsSpec(n_intruders=2))
        acts = policy.act(sim)
        obs = torch.from_numpy(observations(sim, cfg.airspace, 2))
        adj = [torch.from_numpy(a.copy()) for a in sim.adjacency()]
        with torch.no_grad():
            logits = net(obs, torch.from_numpy(sim.present), *adj)
        logits = logits.masked_fill(~torch.from_numpy(sim.action_mask()), float("-inf"))
        full = np.where(sim.present, logits.argmax(-1).numpy(), 0)
        assert np.array_equal(acts, full)
