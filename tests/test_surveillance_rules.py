"""Surveillance noise for the rules (baselines/surveillance.py, ``EvalConfig.surveillance``):
MVP's detection on the picture against a plain loop, the hold rules' summaries equal to the noisy
observation's, a zero picture is the truth bit for bit, every controller of the evaluation gets
the one setting, and bad settings are refused before anything flies."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from test_mvp_hold import _poisson_sim
from test_obs_noise import NOISY

from marl_atc.baselines import make_policy
from marl_atc.baselines.hybrid import HybridPolicy
from marl_atc.baselines.learned import GroupedPolicy
from marl_atc.baselines.mvp import detect_conflicts, velocities
from marl_atc.baselines.mvp_hold import goal_hold
from marl_atc.baselines.surveillance import SurveillanceConfig, with_surveillance
from marl_atc.evaluation import day_config, fly
from marl_atc.evaluation.config import EvalConfig
from marl_atc.evaluation.metrics import conflicts_solved_pct
from marl_atc.sim import ObsSpec
from marl_atc.sim.observation import (
    SUMMARY_FEATURES,
    SurveillanceNoise,
    SurveillancePicture,
    draw_surveillance,
    summary_features,
)

ROOT_CKPT = "results/beyond-teacher/checkpoints/gat-rl_planner_seed0.pt"


def _picture(sim, seed=5, **noise) -> SurveillancePicture:
    gens = [np.random.default_rng([seed, b]) for b in range(sim.n_airspaces)]
    return draw_surveillance(sim.present, SurveillanceNoise(**{
        k.removeprefix("noise_"): v for k, v in (noise or NOISY).items()}), gens)


def _loop_conflict(d, dv, r, hh, lookahead_s):
    """One ordered pair's state-based conflict, the obvious way: the horizontal and vertical
    intrusion intervals of the straight-line relative motion, intersected."""
    dx, dy, dz = d
    dvx, dvy, dvz = dv
    vr2 = dvx * dvx + dvy * dvy
    if vr2 > 1e-9:
        t_cpa = -(dx * dvx + dy * dvy) / vr2
        miss2 = max(dx * dx + dy * dy - t_cpa * t_cpa * vr2, 0.0)
        if miss2 >= r * r:
            return False
        half = math.sqrt((r * r - miss2) / vr2)
        t_in_h, t_out_h = t_cpa - half, t_cpa + half
    else:
        if dx * dx + dy * dy >= r * r:
            return False
        t_in_h, t_out_h = -math.inf, math.inf
    if abs(dvz) > 1e-6:
        t1, t2 = (-hh - dz) / dvz, (hh - dz) / dvz
        t_in_v, t_out_v = min(t1, t2), max(t1, t2)
    else:
        if abs(dz) >= hh:
            return False
        t_in_v, t_out_v = -math.inf, math.inf
    t_in, t_out = max(t_in_h, t_in_v), min(t_out_h, t_out_v)
    return t_in <= t_out and t_out > 0.0 and t_in < lookahead_s


def test_detection_on_the_picture_matches_a_plain_loop():
    """Each ordered pair (own i, intruder j): j's broadcast (truth + error) minus i's exact state,
    a pair i misses is no pair at all."""
    sim = _poisson_sim(steps=300, density=2.0)
    pic = _picture(sim)
    air = sim.config.airspace
    geo = detect_conflicts(sim, 300.0, picture=pic)
    assert geo.ordered
    got = {(int(b), int(i), int(j)): bool(c)
           for b, i, j, c in zip(geo.b, geo.i, geo.j, geo.conflict, strict=True)}
    vx, vy, vz = velocities(sim)
    want = {}
    for b in range(sim.n_airspaces):
        for i in range(sim.n_slots):
            for j in range(sim.n_slots):
                if i == j or not (sim.present[b, i] and sim.present[b, j]) or \
                        pic.dropped[b, i, j]:
                    continue
                e = pic.error[b, j]
                d = (sim.x_m[b, j] + e[0] - sim.x_m[b, i], sim.y_m[b, j] + e[1] - sim.y_m[b, i],
                     sim.z_m[b, j] + e[2] - sim.z_m[b, i])
                dv = (vx[b, j] + e[3] - vx[b, i], vy[b, j] + e[4] - vy[b, i],
                      vz[b, j] + e[5] - vz[b, i])
                want[(b, i, j)] = _loop_conflict(d, dv, air.c2_radius_m, air.c2_half_height_m,
                                                 300.0)
    assert got == want
    assert sum(want.values()) > 0 and pic.dropped.any()


def test_a_zero_picture_is_the_truth_bit_for_bit():
    """Noise of σ 0 and no dropout: every rule's actions are those of the truth."""
    for name in ("mvp", "mvp_goalhold_inside", "mvp_hold"):
        sim = _poisson_sim(steps=300, density=2.0)
        truth, seen = make_policy(name), make_policy(name)
        seen.surveillance = SurveillanceNoise()
        for p in (truth, seen):
            p.reset(sim, [0, 1])
        for _ in range(60):
            a = truth.act(sim)
            np.testing.assert_array_equal(seen.act(sim), a)
            sim.step(a)


def test_hold_summaries_on_the_picture_are_the_noisy_observations():
    """The hold rule reads exactly the summaries a student with obs.summary observes under the
    same draw."""
    sim = _poisson_sim(steps=300, density=2.0)
    spec = ObsSpec(summary=True, **NOISY)
    obs = spec.compute(sim, rng=[np.random.default_rng([5, b]) for b in range(sim.n_airspaces)])
    got = summary_features(sim, sim.config.airspace, spec.cpa_lookahead_s, SUMMARY_FEATURES,
                           _picture(sim))
    np.testing.assert_allclose(got, obs[..., -len(SUMMARY_FEATURES):], rtol=0, atol=1e-6)
    # and the hold decision follows it (here: noise moves some aircraft's hold)
    truth = goal_hold(sim, 1.5 * 1.05, spec.cpa_lookahead_s)
    noisy = goal_hold(sim, 1.5 * 1.05, spec.cpa_lookahead_s, _picture(sim))
    assert (truth != noisy).any()


def _one_hour(policy, seeds=(1000, 1001), density=1.5):
    runs = fly(policy, day_config(density, duration_s=3600.0), list(seeds),
               compute_nominal=False)
    return [(r.los_events, conflicts_solved_pct(r)) for r in runs]


def test_rules_fly_reproducibly_and_the_noise_changes_their_day():
    heavy = SurveillanceConfig(noise_pos_m=3000.0, noise_vel_mps=20.0, dropout=0.3)
    base = _one_hour(make_policy("mvp_goalhold_inside"))
    a = _one_hour(with_surveillance(make_policy("mvp_goalhold_inside"), heavy))
    b = _one_hour(with_surveillance(make_policy("mvp_goalhold_inside"), heavy))
    assert a == b                    # the picture is drawn from the run seeds' own stream
    assert a != base
    # heavy noise and dropout make the rule lose separation more often
    assert sum(x[0] for x in a) > sum(x[0] for x in base)


def test_every_controller_gets_the_setting():
    s = SurveillanceConfig(noise_pos_m=50.0, dropout=0.05)
    mvp = with_surveillance(make_policy("mvp"), s)
    assert mvp.surveillance == SurveillanceNoise(50.0, 0.0, 0.0, 0.05)
    for name in ("noop", "nominal", "random"):   # they never look at another aircraft
        assert with_surveillance(make_policy(name), s) is not None
    learned = make_policy(ROOT_CKPT)
    trained = learned.obs
    hybrid = with_surveillance(HybridPolicy(GroupedPolicy([learned], [[0]])), s)
    assert learned.obs.noise_pos_m == 50.0 and learned.obs.dropout == 0.05
    assert learned.obs.n_intruders == trained.n_intruders    # only the noise changed
    assert hybrid.mvp.surveillance == mvp.surveillance
    # zeros are the truth: an untrained-for-noise policy is left as it was, and a policy
    # trained under noise (its checkpoint's obs.noise_*) observes exactly, as the rules do
    fresh = make_policy(ROOT_CKPT)
    assert with_surveillance(fresh, SurveillanceConfig()).obs == trained
    noisy = make_policy(ROOT_CKPT)
    noisy.obs = dataclasses.replace(trained, noise_pos_m=500.0, noise_vel_mps=8.0, dropout=0.1)
    assert with_surveillance(GroupedPolicy([noisy], [[0]]), SurveillanceConfig()) is not None
    assert noisy.obs == trained
    assert with_surveillance(make_policy("mvp"), SurveillanceConfig()).surveillance is None
    assert with_surveillance(make_policy("planner"), SurveillanceConfig()) is not None
    with pytest.raises(ValueError, match="planner"):
        with_surveillance(make_policy("planner"), s)
    with pytest.raises(TypeError, match="object"):
        with_surveillance(object(), s)


@pytest.mark.parametrize("field,value", [("noise_pos_m", -1.0), ("noise_vel_mps", math.nan),
                                         ("dropout", 1.5)])
def test_bad_settings_name_the_field(field, value):
    cfg = EvalConfig()
    setattr(cfg.surveillance, field, value)
    with pytest.raises(ValueError, match=f"surveillance.{field}"):
        cfg.validate()


def test_the_planner_is_refused_before_anything_flies():
    cfg = EvalConfig(baselines=["mvp", "planner"])
    cfg.surveillance.noise_pos_m = 100.0
    with pytest.raises(ValueError, match="planner"):
        cfg.validate()


def test_the_evaluation_composes_and_flies_the_setting(tmp_path):
    """``surveillance.*`` composes from the command line (a misspelt key fails), and a run
    with it differs from the truth, is reproducible, and says so in summary.md."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import ConfigCompositionException
    from omegaconf import OmegaConf

    from marl_atc.evaluation.config import register_configs
    from marl_atc.evaluation.runner import run_evaluation

    root = Path(__file__).resolve().parent.parent
    register_configs()
    with initialize_config_dir(str(root / "conf"), version_base="1.3"):
        cfg = OmegaConf.to_object(compose("evaluate", overrides=[
            "surveillance.noise_pos_m=2000", "surveillance.dropout=0.2"]))
        assert cfg.surveillance == SurveillanceConfig(noise_pos_m=2000.0, dropout=0.2)
        assert OmegaConf.to_object(compose("evaluate")).surveillance.exact
        with pytest.raises(ConfigCompositionException):
            compose("evaluate", overrides=["surveillance.noise_pos=2000"])
    common = dict(baselines=["mvp"], checkpoints=[str(root / ROOT_CKPT)],
                  learned_density="all", densities=[1.5], seeds=[1000], duration_s=1800.0,
                  progress=False, plots=False)
    noisy = dict(common, surveillance=cfg.surveillance)
    out = {k: run_evaluation(EvalConfig(out_dir=str(tmp_path / k), **kw), log=lambda s: 0)
           for k, kw in (("truth", common), ("a", noisy), ("b", noisy))}
    runs = {k: (v / "runs.csv").read_text() for k, v in out.items()}
    assert runs["a"] == runs["b"] and runs["a"] != runs["truth"]
    assert "surveillance (every controller): noise_pos_m=2000.0, dropout=0.2" in \
        (out["a"] / "summary.md").read_text()
