"""The MARLATC BlueSky plugin: the translation functions against plain references, the mirror
on synthetic traffic, the plugin file and its installer, and (slow, skipped without
``bluesky-simulator``) BlueSky itself flying a head-on conflict with ``RESO OFF``, the MVP rule
and the shipped learned checkpoint, with bad ``MARLATC POLICY`` input answered in the echo."""

from __future__ import annotations

import ast
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from marl_atc.bluesky_plugin import install, plugin_file
from marl_atc.bluesky_plugin.__main__ import main as plugin_cli
from marl_atc.bluesky_plugin.headless import pair_separation
from marl_atc.bluesky_plugin.mirror import (
    PolicyMirror,
    TrafficView,
    auto_centre,
    climb_rate_mps,
    clip_goal,
    in_domain,
    load_policy,
    off_goal,
    resolve_policy_source,
)
from marl_atc.evaluation.bluesky_export import EARTH_RADIUS_M, GeoReference
from marl_atc.sim.config import AirspaceConfig

ROOT = Path(__file__).resolve().parent.parent
CHECKPOINT = "results/beyond-teacher/checkpoints/gat-rl_planner_seed0.pt"
AIR = AirspaceConfig()


# --------------------------------------------------------------------------- translation
def test_in_domain_matches_a_plain_loop():
    rng = np.random.default_rng(0)
    n = 400
    x, y = rng.uniform(-200e3, 200e3, (2, n))
    z = rng.uniform(5000.0, 11000.0, n)
    v = rng.uniform(200.0, 260.0, n)
    got = in_domain(x, y, z, v, AIR)
    for k in range(n):
        want = (math.sqrt(x[k] ** 2 + y[k] ** 2) <= AIR.radius_m
                and AIR.alt_min_m - 1.0 <= z[k] <= AIR.alt_max_m + 1.0
                and AIR.speed_min_mps - 0.5 <= v[k] <= AIR.speed_max_mps + 0.5)
        assert got[k] == want


def test_off_goal_clip_goal_and_climb_rate_match_plain_references():
    rng = np.random.default_rng(1)
    n = 300
    alt, goal_alt = rng.uniform(6000.0, 10000.0, (2, n))
    goal_alt[::3] = alt[::3] + rng.uniform(-49.0, 49.0, alt[::3].size)
    spd, goal_spd = rng.uniform(215.0, 250.0, (2, n))
    goal_spd[::2] = spd[::2] + rng.uniform(-2.4, 2.4, spd[::2].size)
    hdg, goal_hdg = rng.uniform(0.0, 360.0, (2, n))
    goal_hdg[::2] = (hdg[::2] + rng.uniform(-2.4, 2.4, hdg[::2].size)) % 360.0
    got = off_goal(alt, spd, hdg, goal_alt, goal_spd, goal_hdg, AIR)
    for k in range(n):
        d_h = abs((hdg[k] - goal_hdg[k] + 180.0) % 360.0 - 180.0)
        want = (abs(alt[k] - goal_alt[k]) >= 50.0 or abs(spd[k] - goal_spd[k]) >= 2.5
                or d_h >= 2.5)
        assert got[k] == want
    # heading wraps: 359° and 1° are 2° apart
    assert not off_goal([8000.0], [230.0], [359.0], 8000.0, 230.0, 1.0, AIR)[0]
    a, s, h = clip_goal([5000.0, 8000.0, 12000.0], [100.0, 230.0, 300.0], [-10.0, 370.0, 5.0],
                        AIR)
    assert list(a) == [6000.0, 8000.0, 10000.0] and list(s) == [215.0, 230.0, 250.0]
    assert np.allclose(h, [350.0, 10.0, 5.0])
    assert climb_rate_mps(230.0, AIR) == pytest.approx(230.0 * math.sin(math.radians(7.5)))


def test_auto_centre_and_pair_separation():
    c = auto_centre([51.0, 53.0], [3.0, 5.0])
    assert (c.lat_deg, c.lon_deg) == pytest.approx((52.0, 4.0))
    across = auto_centre([0.0, 0.0], [179.0, -179.0])         # across the antimeridian
    assert abs(abs(across.lon_deg) - 180.0) < 1e-9
    with pytest.raises(ValueError):
        auto_centre([], [])
    # pair geometry against a plain loop (flat earth around the pair's mean latitude)
    rng = np.random.default_rng(2)
    lat, lon = 52.0 + rng.uniform(-0.5, 0.5, 6), 4.0 + rng.uniform(-0.5, 0.5, 6)
    alt = rng.uniform(8000.0, 9000.0, 6)
    (i, j), hdist, sep = pair_separation(lat, lon, alt)
    assert i.size == 15
    for p in range(i.size):
        a, b = i[p], j[p]
        mid = math.radians(0.5 * (lat[a] + lat[b]))
        dx = math.radians(lon[b] - lon[a]) * math.cos(mid) * EARTH_RADIUS_M
        dy = math.radians(lat[b] - lat[a]) * EARTH_RADIUS_M
        assert hdist[p] == pytest.approx(math.hypot(dx, dy))
        assert sep[p] == pytest.approx(max(math.hypot(dx, dy) / 10_000.0,
                                           abs(alt[b] - alt[a]) / 600.0))


def test_policy_sources_and_errors():
    assert resolve_policy_source("mvp") == "mvp"
    # a checkpoint path relative to the repository root is found from any directory
    assert Path(resolve_policy_source(CHECKPOINT)).is_file()
    with pytest.raises(ValueError, match="unknown policy"):
        load_policy("no_such_policy")
    with pytest.raises(FileNotFoundError, match="not found"):
        load_policy("results/no_such_checkpoint.pt")


# --------------------------------------------------------------------------- the mirror
class ScriptedPolicy:
    """Gives the aircraft with mirror agent id 0 the next action of ``script`` (0 after)."""

    name = "scripted"

    def __init__(self, script):
        self.script = list(script)

    def reset(self, sim, seeds):
        pass

    def act(self, sim, rng=None):
        out = np.zeros((1, sim.n_slots), np.int64)
        slot = np.flatnonzero(sim.present[0] & (sim.agent_id[0] == 0))
        if slot.size and self.script:
            out[0, slot] = self.script.pop(0)
        return out


def view_of(states, ids=None) -> TrafficView:
    """A TrafficView of rows ``(lat, lon, alt_m, hdg_deg, tas_mps)``, goal = state."""
    s = np.array(states, float).reshape(-1, 5)
    ids = ids or [f"AC{k}" for k in range(len(s))]
    return TrafficView(ids, s[:, 0], s[:, 1], s[:, 2], s[:, 3], s[:, 4], np.zeros(len(s)),
                       s[:, 2], s[:, 4], s[:, 3], np.zeros(len(s)))


def test_mirror_holds_while_off_goal_and_releases():
    centre = GeoReference(52.0, 4.0)
    # climb, climb, descend, descend: held for three decisions, released at the fourth
    mirror = PolicyMirror(ScriptedPolicy([1, 1, 2, 2]), centre)
    ac0, far, low = (52.0, 4.0, 8000.0, 90.0, 230.0), (52.0, 8.0, 8000.0, 0.0, 230.0), \
        (52.1, 4.0, 3000.0, 0.0, 230.0)
    out = mirror.decide(view_of([ac0, far, low]), 0.0)
    # only AC0 is in the domain (AC1 is ~270 km east, AC2 below the envelope)
    assert list(out.mirrored) == [True, False, False]
    assert list(out.active) == [True, False, False]
    assert out.alt_m[0] == 8100.0 and out.trk_deg[0] == 90.0 and out.tas_mps[0] == 230.0
    assert out.vs_mps[0] == pytest.approx(climb_rate_mps(230.0, AIR))
    # the others keep their autopilot targets
    assert out.alt_m[1] == 8000.0 and out.alt_m[2] == 3000.0
    held = []
    for t in (5.0, 10.0, 15.0):
        out = mirror.decide(view_of([ac0, far, low]), t)
        held.append((bool(out.active[0]), float(out.alt_m[0])))
    assert held == [(True, 8200.0), (True, 8100.0), (False, 8000.0)]
    assert "1 aircraft mirrored, 0 held" in mirror.status()
    # a deleted aircraft leaves the mirror; a gap of more than 1.5 steps restarts it
    out = mirror.decide(view_of([far], ["AC1"]), 20.0)
    assert int(mirror.sim.present.sum()) == 0 and not out.active.any()
    mirror.decide(view_of([ac0]), 60.0)
    assert int(mirror.sim.step_count[0]) == 1


def test_mirror_resooff_and_mvp_resolves_a_head_on_pair():
    centre = GeoReference(52.0, 4.0)
    mirror = PolicyMirror(ScriptedPolicy([6]), centre)
    out = mirror.decide(view_of([(52.0, 4.0, 8000.0, 90.0, 230.0)]), 0.0, np.array([True]))
    assert out.mirrored[0] and not out.active[0]          # RESOOFF: seen, never commanded
    # MVP on two aircraft 40 km apart head-on at one level: it holds (at least) one of them
    d_deg = math.degrees(20_000.0 / (EARTH_RADIUS_M * math.cos(math.radians(52.0))))
    mvp = PolicyMirror(load_policy("mvp"), centre)
    view = view_of([(52.0, 4.0 - d_deg, 8000.0, 90.0, 230.0),
                    (52.0, 4.0 + d_deg, 8000.0, 270.0, 230.0)])
    out = mvp.decide(view, 0.0)
    assert out.mirrored.all() and out.active.any()
    k = np.flatnonzero(out.active)
    changed = (np.abs(out.alt_m[k] - 8000.0) > 1.0) | (np.abs(out.tas_mps[k] - 230.0) > 1.0) \
        | (np.abs((out.trk_deg[k] - view.goal_hdg_deg[k] + 180.0) % 360.0 - 180.0) > 1.0)
    assert changed.all()


# --------------------------------------------------------------------------- plugin file
def test_plugin_file_is_what_bluesky_discovers(tmp_path, capsys):
    src = plugin_file().read_text()
    tree = ast.parse(src)
    init = next(f for f in tree.body if isinstance(f, ast.FunctionDef)
                and f.name == "init_plugin")
    # BlueSky 1.1.1 reads the config from a literal dict assigned in init_plugin (its AST)
    config = next(s.value for s in init.body if isinstance(s, ast.Assign)
                  and isinstance(s.value, ast.Dict))
    keys = {k.value: v.value for k, v in zip(config.keys, config.values, strict=True)}
    assert keys == {"plugin_name": "MARLATC", "plugin_type": "sim"}
    assert ast.get_docstring(tree)
    assert plugin_cli(["--print-plugin-path"]) == 0
    assert capsys.readouterr().out.strip() == str(plugin_file())
    assert plugin_cli(["--install", str(tmp_path / "plugins")]) == 0
    assert (tmp_path / "plugins" / "marlatc.py").read_text() == src
    assert install(tmp_path / "p2").read_text() == src


# --------------------------------------------------------------------------- BlueSky itself
#: Two B744 head-on at FL280 (closing at ~440 m/s, meeting after ~2 minutes) and a third far
#: below the envelope, which the policy must leave alone.
HEAD_ON = ["00:00:00.00>CRE AC1,B744,52.0,3.6,90,28000,280",
           "00:00:00.00>CRE AC2,B744,52.0,4.4,270,28000,280",
           "00:00:00.00>CRE LOW,B744,52.3,4.0,180,12000,250"]


def fly(tmp_path: Path, name: str, header: list[str], duration_s: float = 300.0) -> dict:
    """Fly ``header`` + :data:`HEAD_ON` in a BlueSky process of its own; its report."""
    scn = tmp_path / f"{name}.scn"
    scn.write_text("\n".join(header + HEAD_ON) + "\n")
    out = tmp_path / f"{name}.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "marl_atc.bluesky_plugin.headless", str(scn),
                           "--duration-s", str(duration_s), "--workdir", str(tmp_path / name),
                           "--json", str(out)], capture_output=True, text=True, cwd=tmp_path,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return json.loads(out.read_text())


@pytest.mark.slow
def test_bluesky_flies_the_plugin_and_it_resolves_the_conflict(tmp_path):
    pytest.importorskip("bluesky")
    load = ["00:00:00.00>PLUGIN LOAD MARLATC"]
    off = fly(tmp_path, "off", load + ["00:00:00.00>RESO OFF"])
    # bad input first: answered in the echo, the simulation goes on; then the MVP rule
    mvp = fly(tmp_path, "mvp", load + ["00:00:00.00>MARLATC POLICY no_such_policy",
                                       "00:00:00.00>MARLATC POLICY results/missing.pt",
                                       "00:00:00.00>MARLATC POLICY mvp",
                                       "00:00:00.00>RESO MARLATC"])
    gat = fly(tmp_path, "gat", load + [f"00:00:00.00>MARLATC POLICY {CHECKPOINT}",
                                       "00:00:00.00>RESO MARLATC"])
    pair = {name: run["pairs"]["AC1 AC2"] for name, run in (("off", off), ("mvp", mvp),
                                                              ("gat", gat))}
    print("\nhead-on FL280, 300 s, AC1-AC2: min max(d_h/10 km, |dz|/600 m) (min d_h) " + ", ".join(
        f"{name} {p['min_sep_norm']:.3f} ({p['min_hdist_m']:.0f} m)" for name, p in pair.items())
        + f"; RESO OFF in LoS {off['los_pair_s']:.0f} pair-s")
    assert off["los_pairs"] == [["AC1", "AC2"]] and off["min_sep_norm"] < 0.1
    echo = "\n".join(mvp["echo"])
    assert "Successfully loaded plugin MARLATC" in echo
    assert "unknown policy 'no_such_policy'" in echo
    assert "checkpoint not found: results/missing.pt" in echo
    assert "Selected MARLATC as CR method." in echo
    for run in (mvp, gat):
        assert run["simt_s"] >= 300.0 - 1e-6
        assert run["los_pairs"] == [] and run["min_sep_norm"] > 1.0
        assert run["pairs"]["AC1 AC2"]["min_sep_norm"] > 10 * off["min_sep_norm"]
        # resolved and released: back on the autopilot's heading and level, nobody held
        for acid, hdg in (("AC1", 90.0), ("AC2", 270.0)):
            final = run["final"][acid]
            assert not final["held"] and abs(final["hdg_deg"] - hdg) < 1.0
            assert abs(final["alt_m"] - 28000 * 0.3048) < 1.0
        assert run["final"]["LOW"]["hdg_deg"] == pytest.approx(180.0)
        assert not run["final"]["LOW"]["held"]
