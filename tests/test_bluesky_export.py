"""BlueSky scenario export (marl_atc/evaluation/bluesky_export.py, eval/export_bluesky.py).

The optional slow test at the end flies an exported hour in BlueSky itself (``bluesky-simulator``,
installed in this interpreter or in the one named by ``MARL_ATC_BLUESKY_PYTHON``) and compares its
loss-of-separation count with ours under the noop policy; it is skipped without BlueSky.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import textwrap
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from marl_atc.baselines.simple import NoopPolicy
from marl_atc.evaluation import fly
from marl_atc.evaluation.bluesky_export import (
    FT_M,
    KNOWN_COMMANDS,
    KT_MPS,
    LINE_RE,
    NM_M,
    SECTOR_POLY_VERTICES,
    GeoReference,
    day_traffic,
    export_day,
    format_time,
    scenario_lines,
    tas_to_cas,
)
from marl_atc.sim.core import OUTCOME_CRASH

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "eval" / "export_bluesky.py"
HOUR = 3600.0


def parse(path: Path) -> list[tuple[float, str, list[str]]]:
    """``(time_s, command, args)`` per line; asserts every line's syntax."""
    out = []
    for line in path.read_text(encoding="ascii").splitlines():
        m = LINE_RE.match(line)
        assert m, f"bad scenario line {line!r}"
        h, mi, s, cmd, args = m.groups()
        assert cmd in KNOWN_COMMANDS, line
        out.append((int(h) * 3600 + int(mi) * 60 + float(s), cmd,
                    args.split(",") if args else []))
    return out


def cre_rows(parsed):
    return [(t, args) for t, cmd, args in parsed if cmd == "CRE"]


@pytest.fixture(scope="module")
def hour(tmp_path_factory):
    """One exported hour (density 1, seed 3) and the noop evaluation run of the same hour."""
    path = tmp_path_factory.mktemp("scn") / "day.scn"
    day = export_day(path, density=1.0, seed=3, duration_s=HOUR)
    run = fly(NoopPolicy(), day.config, [3], compute_nominal=False)[0]
    return path, day, run


def test_every_line_is_a_timed_known_command(hour):
    path, day, _ = hour
    parsed = parse(path)
    times = [t for t, _, _ in parsed]
    assert times == sorted(times)                        # BlueSky reads them in file order
    header = {cmd: args for t, cmd, args in parsed if cmd not in ("CRE", "ALT", "SPD", "HDG")}
    assert all(t == 0.0 for t, cmd, _ in parsed if cmd in header)
    lines = path.read_text().splitlines()
    assert lines[:2] == ["00:00:00.00>ASAS ON", "00:00:00.00>RESO OFF"]
    air = day.config.airspace
    assert abs(float(header["ZONER"][0]) * NM_M - air.c2_radius_m) < 1e-3
    assert abs(float(header["ZONEDH"][0]) * FT_M - air.c2_half_height_m) < 1e-3
    assert float(header["DTLOOK"][0]) == 300.0
    # No deletion area by default: BlueSky 1.1.1's AREA plugin fails on it under numpy 2.x.
    assert "AREA" not in header and "CIRCLE" not in header
    # Each CRE is followed at once by its ALT, SPD, HDG (same aircraft, same instant).
    for k, (t, cmd, args) in enumerate(parsed):
        if cmd == "CRE":
            follow = parsed[k + 1:k + 4]
            assert [c for _, c, _ in follow] == ["ALT", "SPD", "HDG"]
            assert all(ft == t and fa[0] == args[0] for ft, _, fa in follow)
    assert not list(path.parent.glob(".*.tmp"))          # the atomic write left nothing


def test_aircraft_and_entry_times_are_the_evaluations(hour):
    """One CRE per aircraft the evaluation day spawns at that seed (the noop run of the same
    hour), at its entry time, position and state; ids follow the entry order."""
    path, day, run = hour
    rows = cre_rows(parse(path))
    assert len(rows) == run.n_spawned == day.table.shape[0] > 20
    rec = np.sort(run.records, order="agent_id")
    assert rec.size == run.n_spawned and np.array_equal(rec["agent_id"], np.arange(rec.size))
    times = np.array([t for t, _ in rows])
    np.testing.assert_array_equal(times, rec["entry_time_s"])
    np.testing.assert_array_equal(day.entry_time_s, rec["entry_time_s"])
    # The core places an aircraft at the first decision step at or after its queued arrival.
    lag = day.entry_time_s - day.column("t_s")
    assert (lag > -1e-6).all() and (lag < day.config.airspace.decision_dt_s + 1e-6).all()
    assert [a[0] for _, a in rows] == [f"AC{k:05d}" for k in range(len(rows))]
    ref = GeoReference()
    lat = np.array([float(a[2]) for _, a in rows])
    lon = np.array([float(a[3]) for _, a in rows])
    x, y = ref.to_xy(lat, lon)
    assert np.abs(x - rec["entry_x_m"]).max() < 1.0 and np.abs(y - rec["entry_y_m"]).max() < 1.0
    hdg = np.array([float(a[4]) for _, a in rows])
    np.testing.assert_allclose(hdg, rec["entry_heading_deg"], atol=0.006)
    alt_ft = np.array([float(a[5]) for _, a in rows])
    np.testing.assert_allclose(alt_ft * FT_M, rec["entry_z_m"], atol=0.01)
    cas = np.array([float(a[6]) for _, a in rows])
    np.testing.assert_allclose(cas, tas_to_cas(rec["entry_speed_mps"], rec["entry_z_m"])
                               / KT_MPS, atol=0.006)


def test_queue_is_the_cores_and_the_preset_and_duration_count():
    """The same seed gives the same aircraft; another seed, preset or density other ones; a
    whole day's export and the step limit agree with flying it (counted without flying: the
    queue rows due before the step limit)."""
    a = day_traffic(1.0, 0, duration_s=HOUR)
    b = day_traffic(1.0, 0, duration_s=HOUR)
    np.testing.assert_array_equal(a.table, b.table)
    assert not np.array_equal(day_traffic(1.0, 1, duration_s=HOUR).table[:4], a.table[:4])
    spec = day_traffic(1.0, 0, "spec")
    paper = day_traffic(1.0, 0, "paper_count")
    dense = day_traffic(1.5, 0, "spec")
    assert paper.table.shape[0] < spec.table.shape[0] < dense.table.shape[0]
    # ~650 pairs a day at 1x (Poisson): 1300 aircraft, a few % either way
    assert 1150 < spec.table.shape[0] < 1450
    assert (spec.entry_step < spec.config.step_limit).all()
    with pytest.raises(ValueError, match="traffic_preset"):
        day_traffic(1.0, 0, "busy")
    with pytest.raises(ValueError, match="density"):
        day_traffic(0.0, 0)
    with pytest.raises(ValueError, match="seed"):
        day_traffic(1.0, -1)


def test_projection_round_trips_and_keeps_north():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-150_000, 150_000, (2, 1000))
    for ref in (GeoReference(), GeoReference(52.3, 4.76), GeoReference(-33.9, 151.2)):
        lat, lon = ref.to_latlon(x, y)
        # printed with 7 decimals, as in the file
        lat, lon = np.round(lat, 7), np.round(lon, 7)
        bx, by = ref.to_xy(lat, lon)
        assert np.abs(bx - x).max() < 1.0 and np.abs(by - y).max() < 1.0
        # 1 km north is +1 km / R_E in latitude only
        lat1, lon1 = ref.to_latlon(0.0, 1000.0)
        assert lon1 == ref.lon_deg and abs(np.radians(lat1 - ref.lat_deg) * 6_371_000 - 1000) < 1e-6
    with pytest.raises(ValueError, match="latitude"):
        GeoReference(89.0, 0.0)


def test_tas_to_cas_matches_bluesky():
    """Reference values of BlueSky 1.1.1's ``tools.aero.vtas2cas`` (m/s), whose ``vcas2tas``
    gives the TAS back; at sea level CAS = TAS."""
    for tas, h, cas in ((250.0, 10_000.0, 154.06994327197626), (215.0, 6000.0, 162.3640819804661),
                        (230.0, 8000.0, 157.06832281506877), (250.0, 12_000.0, 134.84160137284113)):
        assert abs(tas_to_cas(tas, h) - cas) < 1e-9
    assert abs(tas_to_cas(100.0, 0.0) - 100.0) < 1e-6


def test_options_resolver_targets_reference(tmp_path):
    day = day_traffic(1.0, 0, duration_s=900.0)
    mvp = scenario_lines(day, resolver="mvp", targets=False, ref=GeoReference(52.0, 4.0),
                         actype="A320", dtlook_s=120.0)
    assert mvp[:2] == ["00:00:00.00>ASAS ON", "00:00:00.00>RESO MVP"]
    assert "00:00:00.00>DTLOOK 120.00" in mvp and not any(">AREA" in s for s in mvp)
    # the opt-in deletion area: the sector circle's circumscribed polygon around the reference
    ref = GeoReference(52.0, 4.0)
    area = scenario_lines(day, ref=ref, delete_at_exit=True)
    k = area.index("00:00:00.00>AREA SECTOR")
    assert area[k - 1].startswith("00:00:00.00>POLY SECTOR,")
    coords = np.array(area[k - 1].split(" ", 1)[1].split(",")[1:], float).reshape(-1, 2)
    assert coords.shape == (SECTOR_POLY_VERTICES, 2)
    x, y = ref.to_xy(coords[:, 0], coords[:, 1])
    radius = day.config.airspace.radius_m
    # plain reference: the vertex radius R / cos(pi / n), and every edge's midpoint (its point
    # nearest the centre) at least R from the centre, at most 6 m beyond it (7 decimals ~ 1 cm)
    assert np.allclose(np.hypot(x, y), radius / np.cos(np.pi / SECTOR_POLY_VERTICES), atol=0.05)
    mid = np.hypot(0.5 * (x + np.roll(x, -1)), 0.5 * (y + np.roll(y, -1)))
    assert mid.min() > radius - 0.05 and mid.max() < radius + 6.0
    assert area[k + 1] == "00:00:00.00>PAN 52.0000000,4.0000000"
    assert [s for s in area if ">POLY " not in s and ">AREA " not in s] == \
        scenario_lines(day, ref=ref)
    assert "00:00:00.00>PAN 52.0000000,4.0000000" in mvp
    cre = [s for s in mvp if ">CRE " in s]
    assert len(cre) == day.table.shape[0] and all(",A320," in s for s in cre)
    assert not any(">ALT " in s or ">SPD " in s or ">HDG " in s for s in mvp)
    off = scenario_lines(day, resolver="off")
    assert off[:2] == ["00:00:00.00>ASAS OFF", "00:00:00.00>RESO OFF"]
    for bad in ({"resolver": "ssd"}, {"actype": "b 744"}, {"dtlook_s": 0.0}):
        with pytest.raises(ValueError):
            scenario_lines(day, **bad)
    assert format_time(0.0) == "00:00:00.00" and format_time(86_395.0) == "23:59:55.00"
    assert format_time(90_061.5) == "25:01:01.50"


def test_cli_writes_the_file_and_reports_errors(tmp_path):
    out = tmp_path / "sub" / "day.scn"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(SCRIPT), "--out", str(out), "--density", "1.5",
                           "--seed", "2", "--hours", "0.5", "--resolver", "mvp",
                           "--preset", "paper_count"], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    day = day_traffic(1.5, 2, "paper_count", duration_s=1800.0)
    rows = cre_rows(parse(out))
    assert len(rows) == day.table.shape[0]
    assert f"{len(rows)} aircraft" in proc.stdout and str(out) in proc.stdout
    assert out.read_text().splitlines()[1] == "00:00:00.00>RESO MVP"
    assert ">AREA" not in out.read_text()                  # the default flies in BlueSky 1.1.1
    spec = importlib.util.spec_from_file_location("export_bluesky", SCRIPT)
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    opt_in, old_flag = tmp_path / "area.scn", tmp_path / "old.scn"
    assert cli.main(["--out", str(opt_in), "--hours", "0.1", "--delete-area"]) == 0
    assert "00:00:00.00>AREA SECTOR" in opt_in.read_text().splitlines()
    assert cli.main(["--out", str(old_flag), "--hours", "0.1", "--no-delete-area"]) == 0
    assert ">AREA" not in old_flag.read_text()             # the old opt-out: now the default
    bad = subprocess.run([sys.executable, str(SCRIPT), "--out", str(tmp_path / "x.scn"),
                          "--density", "-1"], capture_output=True, text=True, cwd=ROOT,
                         env=env, timeout=120)
    assert bad.returncode == 2 and "density" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.scn").exists()


# --------------------------------------------------------------------------- BlueSky itself

#: Runs a scenario headless in BlueSky (its own interpreter) and prints the LoS onsets as JSON.
BLUESKY_DRIVER = textwrap.dedent("""
    import json, sys
    from importlib import resources
    from pathlib import Path
    scn, duration, dt, work = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), Path(sys.argv[4])
    work.mkdir(parents=True, exist_ok=True)
    # BlueSky's own default settings (compiled geo functions included), as a user's BlueSky
    # reads the scenario; a settings file of the work directory keeps ~/bluesky out of it.
    cfg = resources.files("bluesky").joinpath("resources/default.cfg").read_text()
    (work / "settings.cfg").write_text(cfg)
    import bluesky as bs
    bs.init(mode="sim", detached=True, workdir=str(work), configfile=str(work / "settings.cfg"))
    bs.stack.stack(f"IC {scn}")
    bs.stack.stack(f"DT {dt}")
    prev, events, created, peak = set(), [], set(), 0
    while bs.sim.simt < duration - 1e-6:
        bs.sim.step()
        created.update(bs.traf.id)
        peak = max(peak, bs.traf.ntraf)
        now = set(bs.traf.cd.lospairs_unique)
        events += [[bs.sim.simt, *sorted(p)] for p in now - prev]
        prev = now
    print("RESULT " + json.dumps({"los": events, "created": len(created), "peak": peak,
                                  "simt": bs.sim.simt, "rpz_m": float(bs.traf.cd.rpz_def),
                                  "hpz_m": float(bs.traf.cd.hpz_def),
                                  "final_latlon": [[float(a), float(o)] for a, o in
                                                   zip(bs.traf.lat, bs.traf.lon)]}))
""")


def bluesky_python() -> str | None:
    exe = os.environ.get("MARL_ATC_BLUESKY_PYTHON")
    if exe:
        return exe
    try:
        metadata.distribution("bluesky-simulator")
    except metadata.PackageNotFoundError:
        return None
    return sys.executable


@pytest.mark.slow
def test_bluesky_los_count_matches_noop(tmp_path):
    """One exported hour without targets (straight, level flight: our noop) flown in BlueSky
    with detection on and no resolution: every loss of separation of ours is one of BlueSky's,
    and BlueSky's count, less the ones involving an aircraft that had already left our run
    (BlueSky has no crashes, and without the deletion area its aircraft fly on after the
    exit), matches ours within 10 %.  The scenario is the default export, as a user gets it."""
    exe = bluesky_python()
    if exe is None:
        pytest.skip("bluesky-simulator not installed (set MARL_ATC_BLUESKY_PYTHON to an "
                    "interpreter that has it)")
    seed = 0
    scn = tmp_path / "hour.scn"
    day = export_day(scn, density=1.0, seed=seed, duration_s=HOUR, targets=False)
    assert ">AREA" not in scn.read_text()
    run = fly(NoopPolicy(), day.config, [seed], compute_nominal=False)[0]
    driver = tmp_path / "driver.py"
    driver.write_text(BLUESKY_DRIVER)
    proc = subprocess.run([exe, str(driver), str(scn), str(HOUR), "1.0", str(tmp_path / "bs")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    out = json.loads(next(s for s in proc.stdout.splitlines()
                          if s.startswith("RESULT "))[len("RESULT "):])
    air = day.config.airspace
    assert abs(out["rpz_m"] - air.c2_radius_m) < 0.01
    assert abs(out["hpz_m"] - air.c2_half_height_m) < 0.01
    assert out["created"] == run.n_spawned

    def acid(k: int) -> str:
        return f"AC{k:05d}"

    ours = {frozenset((acid(i), acid(j))) for i, j in
            zip(run.los_log["agent_i"], run.los_log["agent_j"], strict=True)}
    theirs = [(t, frozenset((a, b))) for t, a, b in out["los"]]
    ended_at = {acid(r["agent_id"]): r["end_time_s"] for r in run.records}
    n_crashed = sum(1 for r in run.records if r["outcome"] == OUTCOME_CRASH)
    comparable = [(t, p) for t, p in theirs
                  if all(t <= ended_at.get(a, np.inf) + 1e-6 for a in p)]
    missing = ours - {p for _, p in theirs}
    print(f"\nBlueSky vs ours (noop, 1 h, density 1, seed {seed}): aircraft {out['created']} / "
          f"{run.n_spawned}; LoS events BlueSky {len(theirs)} (before either aircraft left "
          f"ours {len(comparable)}), ours {run.los_events} (distinct pairs {run.los_pairs}); "
          f"crashes ours {run.crash_events} ({n_crashed} aircraft); our pairs not in BlueSky "
          f"{len(missing)}; "
          f"peak BlueSky traffic {out['peak']}")
    assert not missing
    assert abs(len(comparable) - run.los_events) <= max(2, 0.1 * run.los_events)


@pytest.mark.slow
def test_bluesky_deletion_area_flies_under_default_settings(tmp_path):
    """The opt-in deletion area (a polygon) flies under BlueSky's default settings, compiled
    geo functions included (a CIRCLE area stopped BlueSky 1.1.1 with a kwikdist SystemError
    under numpy 2.x): BlueSky deletes the aircraft that left the sector and keeps the others,
    every one of which is inside it."""
    exe = bluesky_python()
    if exe is None:
        pytest.skip("bluesky-simulator not installed (set MARL_ATC_BLUESKY_PYTHON to an "
                    "interpreter that has it)")
    scn = tmp_path / "area.scn"
    ref = GeoReference(0.0, 0.0)
    day = export_day(scn, density=1.0, seed=0, duration_s=900.0, targets=False, ref=ref,
                     delete_at_exit=True)
    driver = tmp_path / "driver.py"
    driver.write_text(BLUESKY_DRIVER)
    # 25 minutes: the first aircraft have crossed (<= 300 km at ~230 m/s), the last have not
    proc = subprocess.run([exe, str(driver), str(scn), "1500", "1.0", str(tmp_path / "bs")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "kwikdist" not in proc.stdout + proc.stderr
    out = json.loads(next(s for s in proc.stdout.splitlines()
                          if s.startswith("RESULT "))[len("RESULT "):])
    assert out["simt"] >= 1500.0 - 1e-6 and out["created"] == day.table.shape[0]
    final = np.array(out["final_latlon"]).reshape(-1, 2)
    x, y = ref.to_xy(final[:, 0], final[:, 1])
    # deleted within one 1 s step (< 260 m of flight) of leaving the polygon (< 6 m outside)
    assert np.all(np.hypot(x, y) <= day.config.airspace.radius_m + 300.0)
    print(f"\ndeletion area: {out['created']} aircraft created, {final.shape[0]} left after "
          f"{out['simt']:.0f} s")
    assert 0 < final.shape[0] < out["created"]
