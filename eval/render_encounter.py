"""Fly a two-aircraft encounter (head-on or crossing) with a policy and save radar frames of it.

    python eval/render_encounter.py \
        --policy results/learned-control/checkpoints/gat-rl_goalhold_inside16m_seed0.pt \
        --out docs/encounter.png
    python eval/render_encounter.py --policy mvp --out /tmp/mvp.png

The encounter (``marl_atc.evaluation.encounters``) is a user scenario: two aircraft at the same
flight level on reciprocal headings, 60 km apart and 400 m abeam, each wanting to keep its state
— under no action they pass 400 m apart after ≈ 130 s (a loss of separation, no crash).
``--encounter crossing``: cross traffic instead, two aircraft at the same level converging at 90°
from 40 km (under no action they collide after ≈ 174 s).
The picture shows the PettingZoo env's ``rgb_array`` frame at the closest approach (full width,
at its own pixel size) above the altitude profile flown.
"""

import argparse

import numpy as np

import marl_atc
from marl_atc.baselines import make_policy
from marl_atc.evaluation.encounters import ENCOUNTERS


def main() -> None:
    parser = argparse.ArgumentParser(
        description="render a two-aircraft encounter flown by a policy")
    parser.add_argument("--policy", required=True, help="checkpoint path or baseline name")
    parser.add_argument("--out", required=True)
    parser.add_argument("--steps", type=int, default=80)
    parser.add_argument("--encounter", choices=sorted(ENCOUNTERS), default="head_on")
    args = parser.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    policy = make_policy(args.policy)
    env = marl_atc.parallel_env(scenario=ENCOUNTERS[args.encounter], render_mode="rgb_array",
                                step_limit=args.steps)
    env.reset(seed=0)
    policy.reset(env.sim, [0])
    closest, frame_closest, track = np.inf, None, []
    while env.agents:
        sim = env.sim
        acts = policy.act(sim)[0]
        actions = {f"aircraft_{int(sim.agent_id[0, s])}": int(acts[s])
                   for s in np.flatnonzero(sim.present[0])}
        env.step(actions)
        p = env.sim.present[0]
        track.append(np.stack([env.sim.x_m[0, :2], env.sim.y_m[0, :2], env.sim.z_m[0, :2]]))
        if p[:2].all():
            d = np.hypot(env.sim.x_m[0, 0] - env.sim.x_m[0, 1],
                         env.sim.y_m[0, 0] - env.sim.y_m[0, 1])
            if d < closest:
                closest, frame_closest = d, env.render()
    records = env.sim.finished_records(0)
    outcome = "crash" if (records["outcome"] == 1).any() else "no crash"
    # The radar frame spans the full width at its own pixel size (1280 px = 16 in at 80 dpi) so
    # that its labels stay readable; the altitude profile is a strip below it.
    fig, axes = plt.subplots(2, 1, figsize=(16, 12.5), height_ratios=(8.4, 3.6))
    axes[0].imshow(frame_closest)
    axes[0].set_title(f"closest approach: {closest / 1000:.1f} km horizontal")
    t = np.array(track)
    for k, colour in ((0, "tab:blue"), (1, "tab:red")):
        axes[1].plot(t[:, 0, k] / 1000, t[:, 2, k], colour, label=f"aircraft_{k}")
    axes[1].set_xlabel("east (km)")
    axes[1].set_ylabel("altitude (m)")
    axes[1].set_title(f"{policy.name}: altitude along the encounter ({outcome})")
    axes[1].legend()
    axes[0].axis("off")
    fig.tight_layout()
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}: closest horizontal distance {closest:.0f} m, {outcome}")


if __name__ == "__main__":
    main()
