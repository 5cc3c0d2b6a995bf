"""Planner: the look-ahead search teacher (``marl_atc.baselines.planner``) on the 1× day.

Flies ``make_planner()`` (the default ``PlannerConfig``: 120 s horizon over
``mvp_goalhold_inside``) on ``day_config(1.0)`` for one airspace, beside its base rule on the
same day in the same process, and reports aircraft-decisions per second (present aircraft per
decision step, summed), the projected 24-hour day, the planner's cost as a multiple of the
rule's (a ratio measured side by side, so robust to the machine's load) and its work counters
(airspace checks and candidate futures flown).  ``--quick`` flies the first 2 h (the note says
so); the full run flies 6 h, the 24-h figure is scaled by steps either way.
"""

from __future__ import annotations

from common import Result, Timer, check_target, skipped, try_import

SECTION = "planner"


def _fly(policy, hours: float, seed: int):
    from marl_atc.evaluation import day_config, fly

    cfg = day_config(1.0, duration_s=hours * 3600.0)
    with Timer() as t:
        runs = fly(policy, cfg, [seed], compute_nominal=False)
    return t, runs[0]


def run(quick: bool) -> list[Result]:
    if try_import("marl_atc.baselines.planner")[0] is None:
        return [skipped(SECTION, "planner", "marl_atc.baselines.planner not importable")]
    from marl_atc.baselines import make_planner, make_policy

    hours = 2.0 if quick else 6.0
    seed = 1000            # a validation day: figures of speed, not of safety
    planner = make_planner()
    t_plan, run_plan = _fly(planner, hours, seed)
    t_base, _ = _fly(make_policy(planner.config.base), hours, seed)
    st = planner.stats
    scale = 24.0 / hours
    settings = {"density": 1.0, "hours_flown": hours, "seed": seed,
                "planner": {"horizon_s": planner.config.horizon_s,
                            "base": planner.config.base,
                            "macro_steps": list(planner.config.macro_steps),
                            "check_every": planner.config.check_every}}
    day_cpu = t_plan.cpu * scale
    target, met = check_target("planner_day", day_cpu)
    return [
        Result(section=SECTION, name="aircraft-decisions/s (1x day, B=1)",
               value=st.decisions / t_plan.cpu, unit="decisions/s", cpu_s=t_plan.cpu,
               wall_s=t_plan.wall, value_wall=st.decisions / t_plan.wall,
               note=(f"{st.decisions} decisions, {st.checks} airspace checks, "
                     f"{st.candidates} candidate futures, {st.overridden} overridden; "
                     f"{run_plan.los_events} LoS"), settings=settings),
        Result(section=SECTION, name="24-h 1x day under the planner (B=1)", value=day_cpu,
               unit="s (CPU)", cpu_s=t_plan.cpu, wall_s=t_plan.wall,
               value_wall=t_plan.wall * scale, target=target, target_met=met,
               note=f"first {hours:g} h scaled x{scale:g}", settings=settings),
        Result(section=SECTION, name="planner cost / its base rule's (same day)",
               value=t_plan.cpu / max(t_base.cpu, 1e-9), unit="x", cpu_s=t_base.cpu,
               wall_s=t_base.wall, value_wall=t_plan.wall / max(t_base.wall, 1e-9),
               note=f"base {planner.config.base}: {t_base.cpu:.1f} s CPU for {hours:g} h",
               settings=settings),
    ]
