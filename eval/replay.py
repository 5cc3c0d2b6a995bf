r"""Write a replay to watch: a policy flying an evaluation window or an encounter, as a GIF.

    python eval/replay.py mvp --start-s 3600 --duration-s 600 --out docs/replay_mvp.gif
    python eval/replay.py results/learned-control/checkpoints/gat-rl_goalhold_inside16m_seed0.pt \
        --start-s 3600 --duration-s 600 --out docs/replay_learned.gif
    python eval/replay.py nominal --encounter crossing --duration-s 240 --out /tmp/crossing.gif

The window is part of the evaluation day at that density and seed (the aircraft the evaluation
flies there), flown by the policy from midnight; frames are the PettingZoo env's ``rgb_array``
renders (top and side view, C1/C2 rings, labels), one every ``--every`` decision steps (5 s).
Details: ``marl_atc.evaluation.replay``.  The file is written atomically; ``.mp4`` needs
``pip install -e '.[replay]'``.  Exit status 2 on an invalid argument, with nothing written.
"""

from __future__ import annotations

import argparse
import sys
import time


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
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from marl_atc.evaluation.replay import (
        FORMATS,
        GifEncoder,
        ReplayWindow,
        fly_frames,
        replay_env,
        write_replay,
    )

    t0 = time.perf_counter()
    try:
        # Every argument is checked before the (possibly long) flight.
        if not args.out.lower().endswith(tuple(FORMATS)):
            raise ValueError(f"--out must end in one of {sorted(FORMATS)}, got {args.out!r}")
        if args.seed < 0:
            raise ValueError(f"--seed must be >= 0, got {args.seed}")
        window = ReplayWindow(args.start_s, args.duration_s, args.every)
        GifEncoder(fps=args.fps, scale=args.scale)
        env = replay_env(args.density, args.preset, args.encounter,
                         end_s=args.start_s + args.duration_s)
        from marl_atc.baselines import make_policy

        policy = make_policy(args.policy)
        n = write_replay(args.out, fly_frames(env, policy, args.seed, window), fps=args.fps,
                         scale=args.scale)
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    what = (f"encounter {args.encounter}" if args.encounter else
            f"density {args.density:g}, seed {args.seed}")
    print(f"wrote {args.out}: {policy.name}, {what}, {n} frames from t = {args.start_s:g} s "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
