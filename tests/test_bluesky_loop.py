"""BlueSky in the loop: the crash rule on sampled tracks, the core's external-flight hook, the
sim-to-sim table, the CLI's checks, and (slow, skipped without ``bluesky-simulator``) a short
day flown in BlueSky itself."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from marl_atc.baselines import make_policy
from marl_atc.baselines.simple import NoopPolicy
from marl_atc.evaluation.bluesky_loop import comparison_markdown, comparison_rows
from marl_atc.evaluation.metrics import all_metrics
from marl_atc.evaluation.protocol import day_config, fly
from marl_atc.evaluation.track_crashes import track_crashes
from marl_atc.sim.crashes import Crashes
from marl_atc.sim.external import FlownStep

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "eval" / "bluesky_fly.py"


# --------------------------------------------------------------------------- track crashes
def crashes_loop(track: np.ndarray, d_m: float, n_fine: int = 400) -> set[tuple[int, int]]:
    """Plain reference: every pair, every interval, the distance on a fine grid of the
    straight-line motion between the two samples."""
    out = set()
    s1, n, _ = track.shape
    u = np.linspace(0.0, 1.0, n_fine)
    for i in range(n):
        for j in range(i + 1, n):
            for k in range(s1 - 1):
                a = track[k, i] + u[:, None] * (track[k + 1, i] - track[k, i])
                b = track[k, j] + u[:, None] * (track[k + 1, j] - track[k, j])
                if np.linalg.norm(a - b, axis=1).min() < d_m:
                    out.add((i, j))
                    break
    return out


def test_track_crashes_matches_the_plain_loop():
    rng = np.random.default_rng(0)
    for _ in range(20):
        n = int(rng.integers(2, 9))
        # aircraft in a 2 km box, each on a random-walk track of 10 samples 0.5 s apart
        start = rng.uniform(-1000.0, 1000.0, (n, 3))
        vel = rng.uniform(-250.0, 250.0, (n, 3)) * np.array([1.0, 1.0, 0.1])
        wiggle = rng.normal(0.0, 5.0, (11, n, 3)).cumsum(axis=0)
        track = start + 0.5 * np.arange(11)[:, None, None] * vel + wiggle
        i, j = track_crashes(track, 300.0)
        assert list(zip(i, j, strict=True)) == sorted(crashes_loop(track, 300.0))
        assert (i < j).all()


def test_head_on_pass_between_samples_is_a_crash():
    """Two aircraft closing at 500 m/s with a 50 m miss that falls between two 1 s samples:
    the sampled distances never drop below 100 m, the segment CPA does."""
    t = np.arange(0.0, 5.01, 1.0)
    a = np.stack([-1125.0 + 250.0 * t, np.zeros_like(t), np.full_like(t, 8000.0)], axis=-1)
    b = np.stack([1125.0 - 250.0 * t, np.full_like(t, 50.0), np.full_like(t, 8000.0)], axis=-1)
    track = np.stack([a, b], axis=1)
    assert np.linalg.norm(track[:, 0] - track[:, 1], axis=1).min() > 100.0
    i, j = track_crashes(track, 100.0)
    assert (i.tolist(), j.tolist()) == ([0], [1])
    far = track.copy()
    far[:, 1, 1] = 150.0
    assert track_crashes(far, 100.0)[0].size == 0
    assert track_crashes(track[:1], 100.0)[0].size == 0          # one instant: no approach
    with pytest.raises(ValueError, match="shape"):
        track_crashes(np.zeros((3, 2)), 100.0)


# --------------------------------------------------------------------------- the core's hook
class StraightFlight:
    """An external flight that flies what the core flies under no action (straight and level
    at constant speed), sampled every 0.1 s for :func:`track_crashes`."""

    def __init__(self):
        self.calls = 0

    def fly(self, sim, actions, acting):
        assert not actions[acting].any()        # noop: every applied action is 0
        self.calls += 1
        dt = sim.config.airspace.decision_dt_s
        t = np.linspace(0.0, dt, 51)[:, None, None]
        h = np.deg2rad(sim.heading_deg)
        x = sim.x_m + t * sim.speed_mps * np.sin(h)
        y = sim.y_m + t * sim.speed_mps * np.cos(h)
        z = np.broadcast_to(sim.z_m, x.shape)
        hits = None
        b, slots = np.nonzero(acting)
        crashed = np.zeros(acting.shape, bool)
        cb, ci, cj = [], [], []
        for bb in np.unique(b):
            s = slots[b == bb]
            track = np.stack([x[:, bb, s], y[:, bb, s], z[:, bb, s]], axis=-1)
            i, j = track_crashes(track, sim.config.airspace.crash_distance_m)
            cb += [bb] * i.size
            ci += list(s[i])
            cj += list(s[j])
        if ci:
            crashed[cb, ci] = True
            crashed[cb, cj] = True
            hits = Crashes(crashed, np.array(cb), np.array(ci), np.array(cj))
        return FlownStep(x[-1], y[-1], sim.z_m.copy(), sim.heading_deg.copy(),
                         sim.speed_mps.copy(), np.zeros_like(sim.z_m), hits)


def test_external_flight_of_the_cores_motion_gives_the_cores_run():
    """Flying the noop day through the hook with the core's own (straight) motion gives the
    core's run: the same aircraft, outcomes, end times and positions, losses of separation
    and crashes, hence the same metrics."""
    cfg = day_config(1.0, 3600.0)
    seeds = [3, 4]
    ours = fly(NoopPolicy(), cfg, seeds)
    flight = StraightFlight()
    ext = fly(NoopPolicy(), cfg, seeds, flight=flight)
    assert flight.calls == cfg.step_limit
    assert sum(r.crash_events for r in ours) > 0 and sum(r.los_events for r in ours) > 0
    for a, b in zip(ours, ext, strict=True):
        assert (a.n_spawned, a.los_events, a.los_pairs, a.crash_events) == \
            (b.n_spawned, b.los_events, b.los_pairs, b.crash_events)
        ra, rb = np.sort(a.records, order="agent_id"), np.sort(b.records, order="agent_id")
        for f in ("agent_id", "outcome", "end_time_s", "ever_in_c2", "crash_with",
                  "n_conflicts", "correct_exit"):
            np.testing.assert_array_equal(ra[f], rb[f], err_msg=f)
        np.testing.assert_allclose(ra["end_x_m"], rb["end_x_m"], atol=1e-6)
        for f in a.los_log.dtype.names:           # field by field: NaN equals NaN
            np.testing.assert_array_equal(a.los_log[f], b.los_log[f], err_msg=f)
        np.testing.assert_array_equal(a.present_counts, b.present_counts)
        ma, mb = all_metrics(a), all_metrics(b)
        assert ma.keys() == mb.keys()
        for k in ma:
            assert ma[k] == mb[k] or (np.isnan(ma[k]) and np.isnan(mb[k])), k


# --------------------------------------------------------------------------- table and CLI
def _row(method, seed, solved, los):
    return {"method": method, "density": 1.0, "seed": seed, "duration_s": 14400.0,
            "conflicts_solved_pct": solved, "los_per_hour": los, "crashes": 0.0,
            "correct_exit_pct": 90.0, "avg_extra_maneuvers": 1.0, "avg_delay_s": 3.0}


def test_comparison_rows_pair_ours_with_bluesky():
    ours = [_row("mvp", s, 80.0 + s, 2.0) for s in (0, 1, 2)] + [_row("nominal", 0, 1, 1)]
    theirs = [_row("mvp", s, 70.0 + s, 3.0 + s) for s in (0, 1)]
    rows = comparison_rows(ours, theirs)
    assert [(r["method"], r["simulator"]) for r in rows] == [("mvp", "ours"), ("mvp", "BlueSky")]
    assert rows[0]["conflicts_solved_pct"] == 80.5 and rows[0]["seeds"] == "0;1"
    assert rows[1]["los_per_hour"] == 3.5 and rows[1]["los_per_hour_seeds"] == "3;4"
    md = comparison_markdown(rows, {"days": "4 h"})
    assert "| mvp | BlueSky | 70.5 (70, 71) |" in md and "- days: 4 h" in md
    with pytest.raises(ValueError, match="not in ours"):
        comparison_rows(ours, [_row("GAT", 0, 1.0, 1.0)])


def _cli(*args: str, env_extra: dict | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), **(env_extra or {})}
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True,
                          text=True, cwd=ROOT, env=env, timeout=300)


def test_cli_help_and_bad_input(tmp_path):
    """--help needs no BlueSky (a stub that fails on import stands in for a missing one);
    an unknown policy or a missing checkpoint exits 2 with one line and writes nothing."""
    stub = tmp_path / "stub"
    (stub / "bluesky").mkdir(parents=True)
    (stub / "bluesky" / "__init__.py").write_text("raise ImportError('no BlueSky here')\n")
    no_bs = {"PYTHONPATH": f"{stub}{os.pathsep}{ROOT}"}
    proc = _cli("--help", env_extra=no_bs)
    assert proc.returncode == 0 and "--out-dir" in proc.stdout and "BlueSky" in proc.stdout
    out = tmp_path / "out"
    for args, needle in ((["bogus"], "unknown policy"), (["missing.pt"], "not found"),
                         (["nominal", "--hours", "0"], "--hours"),
                         (["nominal"], "bluesky-simulator")):
        proc = _cli(*args, "--out-dir", str(out), env_extra=no_bs)
        assert proc.returncode == 2, proc.stderr
        assert needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


# --------------------------------------------------------------------------- BlueSky itself
@pytest.mark.slow
def test_a_short_day_in_bluesky(tmp_path):
    """Twenty minutes at 1x, seed 0, in BlueSky: the day's aircraft enter BlueSky when our
    queue says (and leave it with our airspace), the nominal policy's commands reach
    BlueSky's autopilot (aircraft end at their desired state), and MVP flies too; the records
    are complete and the metrics finite."""
    pytest.importorskip("bluesky")
    from marl_atc.evaluation.bluesky_loop import BlueSkyFlight, fly_in_bluesky

    cfg = day_config(1.0, 1200.0)
    flight = BlueSkyFlight(sim_dt_s=0.5, workdir=tmp_path / "bs")
    ours = fly(make_policy("nominal"), cfg, [0])[0]
    run = fly_in_bluesky(make_policy("nominal"), cfg, 0, flight)
    assert run.n_spawned == ours.n_spawned > 5
    rec = np.sort(run.records, order="agent_id")
    np.testing.assert_array_equal(rec["entry_time_s"],
                                  np.sort(ours.records, order="agent_id")["entry_time_s"])
    bs = flight.bs
    assert abs(bs.sim.simt - 1200.0) < 1e-6
    # BlueSky holds the aircraft still in our airspace at the end (truncated) and those that
    # left it in the last step (deleted at the next one), no others
    alive = {f"AC{k:05d}" for k in rec["agent_id"][rec["outcome"] == 2]}
    last = {f"AC{k:05d}" for k in rec["agent_id"][rec["end_time_s"] == 1200.0]}
    assert alive <= set(bs.traf.id) <= last
    exited = rec[rec["outcome"] == 0]
    assert exited.size > 0 and np.hypot(exited["end_x_m"], exited["end_y_m"]).min() > 150e3
    assert exited["correct_exit"].mean() > 0.5
    m = all_metrics(run)
    assert np.isfinite([m["conflicts_solved_pct"], m["los_per_hour"], m["crashes"]]).all()
    again = fly_in_bluesky(make_policy("mvp"), cfg, 0, flight)       # a second day: reset
    assert again.n_spawned == run.n_spawned


def test_temporary_bluesky_workdir_is_removed_when_the_process_ends(tmp_path):
    """Without ``workdir``, BlueSky's work directory is a temporary one that is gone once the
    process exits (each run used to leave ~16 MB behind).  A stand-in ``bluesky`` package (its
    settings file and a no-op ``init``) replaces the real one, in a child process."""
    import textwrap

    fake = tmp_path / "fake" / "bluesky"
    (fake / "resources").mkdir(parents=True)
    (fake / "resources" / "default.cfg").write_text("# stand-in\n")
    (fake / "__init__.py").write_text("def init(**kwargs):\n    pass\n")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    code = textwrap.dedent("""
        from marl_atc.evaluation import bluesky_loop
        bluesky_loop._bluesky(0.5, None)
        work = bluesky_loop._BLUESKY["workdir"]
        assert (work / "settings.cfg").read_text().endswith("simdt = 0.5\\n")
        print(work)
    """)
    env = {**os.environ, "PYTHONPATH": f"{fake.parent}:{ROOT}", "TMPDIR": str(tmp)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    work = Path(out.stdout.strip())
    assert work.parent == tmp and not work.exists()
    given = tmp_path / "kept"
    code_kept = code.replace("_bluesky(0.5, None)", f"_bluesky(0.5, {str(given)!r})")
    subprocess.run([sys.executable, "-c", code_kept], env=env, capture_output=True, check=True)
    assert (given / "settings.cfg").exists()     # a directory the user gave is theirs
