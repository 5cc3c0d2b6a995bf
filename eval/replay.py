r"""Write a replay to watch: a policy flying an evaluation window or an encounter, as a GIF.

    python eval/replay.py mvp --start-s 3600 --duration-s 600 --out docs/replay_mvp.gif
    python eval/replay.py results/learned-control/checkpoints/gat-rl_goalhold_inside16m_seed0.pt \
        --start-s 3600 --duration-s 600 --out docs/replay_learned.gif
    python eval/replay.py nominal --encounter crossing --duration-s 240 --out /tmp/crossing.gif
    python eval/replay.py noop --start-s 3600 --duration-s 1800 --zoom-km 30 --zoom-s 120 \
        --out /tmp/first_los.gif

The window is part of the evaluation day at that density and seed (the aircraft the evaluation
flies there), flown by the policy from midnight; one frame every ``--every`` decision steps
(5 s), drawn from the env's simulator (``marl_atc.env.render.frame_from_sim``) by the env's
renderer: top and side view, C1/C2 rings, labels that do not overprint (aircraft number, the
action given in the step, flight level, speed; a label with no free spot is dropped and
counted), aircraft in loss of separation in red with their C2 circle, aircraft in predicted
conflict (straight-line CPA within the lookahead inside C2) in amber, the legend below.

The replay ends at the episode's last step with aircraft: at the step limit it shows the
aircraft still present there (drawn even off the ``--every`` grid); after the last aircraft
has left, the last frame with aircraft.  A sector emptied by a crash keeps that final frame,
which shows where they crashed.

Zoom (``--zoom-km Z``): the window is flown first; its first loss of separation (involving
aircraft ``--zoom-agent N`` if given), or its first predicted conflict if there is none, is
the encounter.  The top view shows its centre ± Z km east and north (the pair's midpoint at
the first loss of separation; for a conflict, at the pair's closest approach flown in the
window), the side view the same east range with only the aircraft inside, and ``--zoom-s S``
keeps only the frames within ± S s of the encounter's first instant.  No encounter: exit status
2, nothing written.

Details: ``marl_atc.evaluation.replay``.  The file is written atomically; ``.mp4`` needs
``pip install -e '.[replay]'``.  Exit status 2 on an invalid argument, with nothing written.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from marl_atc.evaluation.config import TRAFFIC_PRESETS
    from marl_atc.evaluation.encounters import ENCOUNTERS

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split("\n\n", 1)[1])
    p.add_argument("policy", help="baseline name (noop, nominal, mvp, random, hybrid:<...>) or "
                                  "checkpoint path (.pt)")
    p.add_argument("--out", required=True, help="the .gif (or .mp4) file to write")
    p.add_argument("--density", type=float, default=1.0,
                   help="traffic density of the evaluation day (default 1.0)")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed (default 0)")
    p.add_argument("--preset", choices=sorted(TRAFFIC_PRESETS), default="spec",
                   help="traffic preset (pairs per day at 1x; default spec)")
    p.add_argument("--encounter", choices=sorted(ENCOUNTERS), default=None,
                   help="fly this two-aircraft encounter instead of the evaluation day")
    p.add_argument("--start-s", type=float, default=0.0,
                   help="start of the window, simulated seconds (default 0)")
    p.add_argument("--duration-s", type=float, default=600.0,
                   help="length of the window, simulated seconds (default 600)")
    p.add_argument("--fps", type=float, default=10.0, help="playback frames per second "
                                                           "(default 10)")
    p.add_argument("--every", type=int, default=1,
                   help="a frame every this many decision steps (default 1: every 5 s)")
    p.add_argument("--scale", type=float, default=1.0,
                   help="GIF frame size relative to the 1280x640 render (default 1)")
    p.add_argument("--zoom-km", type=float, default=None,
                   help="zoom on the window's first loss of separation (else first predicted "
                        "conflict): its centre ± this many km (default: the whole sector)")
    p.add_argument("--zoom-s", type=float, default=None,
                   help="with --zoom-km: only the frames within ± this many seconds of the "
                        "encounter (default: the whole window)")
    p.add_argument("--zoom-agent", type=int, default=None,
                   help="with --zoom-km: the encounter must involve aircraft_<N>")
    return p.parse_args(argv)


class Encounter(NamedTuple):
    """What a zoom centres on: ``kind`` ("loss of separation" or "predicted conflict") of the
    aircraft ``names``, first seen at ``time_s``, centred at ``centre_km`` (east, north).
    (A NamedTuple, not a dataclass: the tests load this script without registering it as a
    module, which dataclasses need.)"""

    kind: str
    names: tuple[str, str]
    time_s: float
    centre_km: tuple[float, float]


def _pair_position_km(frame, names: tuple[str, str]) -> tuple[np.ndarray, float] | None:
    """``(midpoint [2] km, horizontal distance km)`` of the two aircraft ``names`` in
    ``frame``, None if either is absent."""
    if names[0] not in frame.names or names[1] not in frame.names:
        return None
    i, j = frame.names.index(names[0]), frame.names.index(names[1])
    a = np.array([frame.x_m[i], frame.y_m[i]]) / 1000.0
    b = np.array([frame.x_m[j], frame.y_m[j]]) / 1000.0
    return (a + b) / 2.0, float(np.hypot(*(a - b)))


def find_encounter(frames: list, agent: int | None = None) -> Encounter | None:
    """The first loss of separation of ``frames`` (``RenderFrame`` s from ``frame_from_sim``,
    in time order), or if none the first predicted conflict; only pairs involving
    ``aircraft_<agent>`` when given.  Centre: the pair's midpoint at the first loss of
    separation; for a conflict, the pair's midpoint at their closest approach over the frames
    from its first prediction on (the prediction's own instant may be minutes before it)."""
    want = None if agent is None else f"aircraft_{agent}"

    def first(kind: str) -> tuple[int, tuple[str, str]] | None:
        for k, f in enumerate(frames):
            pairs = f.los_pairs if kind == "loss of separation" else f.conflict_pairs
            for i, j in (pairs if pairs is not None else []):
                names = (f.names[i], f.names[j])
                if want is None or want in names:
                    return k, names
        return None

    found = first("loss of separation")
    if found is not None:
        k, names = found
        centre, _ = _pair_position_km(frames[k], names)
        return Encounter("loss of separation", names, frames[k].time_s, tuple(centre))
    found = first("predicted conflict")
    if found is None:
        return None
    k, names = found
    seen = [p for p in (_pair_position_km(f, names) for f in frames[k:]) if p is not None]
    centre = min(seen, key=lambda p: p[1])[0]
    return Encounter("predicted conflict", names, frames[k].time_s, tuple(centre))


def around(frames: Iterable, time_s: float, half_s: float | None) -> list:
    """The frames within ``time_s ± half_s`` (all of them for None)."""
    return [f for f in frames if half_s is None or abs(f.time_s - time_s) <= half_s + 1e-9]


def _check_zoom(args: argparse.Namespace) -> None:
    if args.zoom_km is None:
        for flag, value in (("--zoom-s", args.zoom_s), ("--zoom-agent", args.zoom_agent)):
            if value is not None:
                raise ValueError(f"{flag} needs --zoom-km")
        return
    if not (math.isfinite(args.zoom_km) and args.zoom_km > 0):
        raise ValueError(f"--zoom-km must be a positive number of km, got {args.zoom_km}")
    if args.zoom_s is not None and not (math.isfinite(args.zoom_s) and args.zoom_s > 0):
        raise ValueError(f"--zoom-s must be a positive number of seconds, got {args.zoom_s}")
    if args.zoom_agent is not None and args.zoom_agent < 0:
        raise ValueError(f"--zoom-agent must be >= 0, got {args.zoom_agent}")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from marl_atc.env.render import AirspaceRenderer
    from marl_atc.evaluation.replay import (
        FORMATS,
        GifEncoder,
        ReplayWindow,
        replay_env,
        replay_frames,
        write_replay,
    )

    t0 = time.perf_counter()
    zoomed = ""
    try:
        # Every argument is checked before the (possibly long) flight.
        if not args.out.lower().endswith(tuple(FORMATS)):
            raise ValueError(f"--out must end in one of {sorted(FORMATS)}, got {args.out!r}")
        if args.seed < 0:
            raise ValueError(f"--seed must be >= 0, got {args.seed}")
        _check_zoom(args)
        window = ReplayWindow(args.start_s, args.duration_s, args.every)
        GifEncoder(fps=args.fps, scale=args.scale)
        env = replay_env(args.density, args.preset, args.encounter,
                         end_s=args.start_s + args.duration_s)
        from marl_atc.baselines import make_policy

        policy = make_policy(args.policy)
        renderer = AirspaceRenderer(env.config.airspace, "rgb_array",
                                    lookahead_s=env.config.cpa_lookahead_s)
        frames = replay_frames(env, policy, args.seed, window)
        if args.zoom_km is not None:
            frames = list(frames)
            enc = find_encounter(frames, args.zoom_agent)
            if enc is None:
                who = "" if args.zoom_agent is None else f" of aircraft_{args.zoom_agent}"
                raise ValueError(f"no loss of separation or predicted conflict{who} in the "
                                 "window: nothing to zoom on")
            frames = around(frames, enc.time_s, args.zoom_s)
            renderer.set_view(enc.centre_km, args.zoom_km)
            zoomed = (f", zoom ±{args.zoom_km:g} km on the {enc.kind} of "
                      f"{enc.names[0]}/{enc.names[1]} at t = {enc.time_s:g} s (frames "
                      f"{frames[0].time_s:g}–{frames[-1].time_s:g} s)")
        n = write_replay(args.out, (renderer.draw(f) for f in frames), fps=args.fps,
                         scale=args.scale)
        renderer.close()
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    what = (f"encounter {args.encounter}" if args.encounter else
            f"density {args.density:g}, seed {args.seed}")
    print(f"wrote {args.out}: {policy.name}, {what}, {n} frames from t = {args.start_s:g} s"
          f"{zoomed} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
