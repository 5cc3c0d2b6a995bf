"""
# Airspace

| Import             | `from marl_atc.env import parallel_env` (or `marl_atc.parallel_env`) |
|--------------------|----------------------------------------------------------------------|
| Registered id      | `marl_atc/Airspace-v0`, once `marl_atc.env` is imported              |
| Actions            | Discrete                                                             |
| Parallel API       | Yes (AEC: `parallel_to_aec(env)` or `marl_atc.env.aec_env()`)        |
| Manual Control     | No                                                                   |
| Agents             | `['aircraft_0', 'aircraft_1', ...]`, entering and leaving in-episode |
| Agents (possible)  | training 30 (`max_total`); poisson: bound (below); scenario: its size |
| Action Shape       | `Discrete(7)`                                                        |
| Action Values      | 0 none, 1/2 climb/descend 100 m, 3/4 speed ±5 m/s, 5/6 turn left/right 5° |
| Observation Shape  | `(9 + F·K,)`, K = `obs.n_intruders` (default 0: `(9,)`), F = 7/10/12 |
| Observation Values | `Box(low, high)`, float32, finite per-feature bounds ("Observation")  |
| State Shape        | `(len(possible_agents) · 11,)`                                       |
| State Values       | `Box(low, high)`, float32: own-feature bounds, flags in [0, 1]       |

## Description

En-route air traffic control in a free-route circular sector (radius 150 km, flight levels
6000–10000 m), after Mollinga & van Hoof.  Aircraft enter on the border in pairs on a
guaranteed collision course; every 5 s each aircraft (an agent) picks one of seven discrete
commands.  The agents must keep the aircraft apart (C2: 10 km / ±600 m; a crash is a 3-D
distance under 100 m) while steering each one to its desired altitude, speed and heading before
it leaves.  The physics and traffic live in :class:`marl_atc.sim.BatchedAirspace`, the reward and
the observation in a :class:`marl_atc.task.Task` (``env.task``) over it; this class is a thin
PettingZoo face over one airspace (B = 1).  The simulator itself is reachable as
``env.sim`` (e.g. ``env.sim.finished_records(0)`` for per-aircraft outcomes).

## Agents

Agent ``aircraft_<k>`` is the k-th aircraft to enter in the current episode (the core's
``agent_id``); names count up and are never reused within an episode.

* **Appearing**: an aircraft that enters during a step is in ``env.agents`` after that step and
  in that step's observation, reward (0), termination (False), truncation (False) and info
  dicts.  Aircraft present at reset are in ``reset()``'s dicts.
* **Leaving**: an aircraft that exits the circle or crashes is *terminated*; at the step limit
  every aircraft still flying is *truncated*.  Either way it is in that step's dicts one last time
  and then removed from ``env.agents`` (PettingZoo semantics).
* **End of episode**: ``env.agents`` is empty exactly when the episode is over, so
  ``while env.agents:`` runs a whole episode.  When the sector empties while more traffic is still
  scheduled (Poisson arrivals, scenario entry times), the environment advances the simulator
  through the empty steps inside the same ``step()`` (or ``reset()``) call until the next
  aircraft enters or the step limit is reached; nobody observes those steps.  ``env.time_s`` and
  ``env.sim_step`` give the simulated clock.
* ``possible_agents`` is a fixed cap, available before ``reset()``, the traffic mode's
  ``max_aircraft`` (:mod:`marl_atc.sim.traffic`): training mode ``2·(max_total // 2)``;
  scenario mode the number of scenario aircraft; poisson mode ``2·⌊E + 10·√E + 20⌋`` with
  ``E = density · pairs_per_day_at_1x · duration_s / 86400``, the size of the arrival draw of
  ``marl_atc.sim.traffic.poisson_queue`` (``arrival_draw_size``; checked on every reset).

## Fixed-agent view

``parallel_env(..., fixed_agents=True)`` (:mod:`marl_atc.env.fixed_agents`, the details) is the
same simulation seen by ``N`` constant agents ``slot_0 … slot_{N-1}`` for libraries built on a
fixed agent set (TorchRL's ``PettingZooWrapper``, BenchMARL, SuperSuit + Stable-Baselines3,
skrl, AgileRL); ``N = n_slots`` (default: the traffic mode's ``slot_capacity``, 20 in training
traffic).  Slot k is the simulator's slot k; with the same seed and the same action per
aircraft every aircraft flies and earns as in this env (training and scenario traffic; in Poisson
traffic an arrival that finds all ``N`` slots taken waits).  ``agents`` equals
``possible_agents`` until the episode's last step.  A slot observes its aircraft's observation
plus ``active = 1`` (last entry); an empty slot observes zeros (``active = 0``), gets reward 0 and
may only take action 0 (``infos[slot]["action_mask"]``; a valid nonzero action is ignored, an
invalid one raises ``ValueError``).  How the ends map to fixed-agent libraries:

* **An aircraft's end** (exit, crash) is *not* an agent's end: the slot stays alive
  (``terminated = truncated = False``), the step's reward is the aircraft's last, the next
  observation is the empty slot's (or the next aircraft's, ``infos[slot]["entered"]``), and
  ``infos[slot]`` reports ``ended_aircraft_id``, ``ended_terminated``, ``ended_truncated``.
* **Episode end**: every slot ends in the same step, so libraries that reset on *any* agent done
  (TorchRL's default ``done_on_any``, SuperSuit's vector envs) and those that wait for *all*
  agree.  All slots are ``truncated`` when the step limit cut the traffic (aircraft still flying
  or arrivals still due), else all ``terminated`` (nothing left to fly).
* **Bootstrapping**: a library that bootstraps per slot treats a slot's stream of aircraft as
  one continuing task: an aircraft's last transition bootstraps from the empty slot's (or the
  newcomer's) value, where this env's per-aircraft return stops (value 0 after an exit or crash).
  For the per-aircraft objective, use ``infos[slot]["ended_terminated"]`` as the done flag of the
  value targets (GAE, TD), e.g. copy it into TorchRL's ``("next", "slot", "terminated")``
  before the advantage module.  At the step limit a flying aircraft's observation is complete:
  bootstrap from it (``truncated``), as in the dynamic env.

## Observation

Per aircraft, from :mod:`marl_atc.sim.observation` (float32), as the ``obs`` argument
(:class:`marl_atc.sim.ObsSpec`) sets it:

* own state (9): ``x / R``, ``y / R``, ``(z − z_mid) / z_half``, ``sin h``, ``cos h``,
  ``(s − s_mid) / s_half``, ``z_diff / z_range``, ``s_diff / s_range``, ``h_diff / 180°``
  (``*_diff`` = desired − current, heading wrapped to (−180°, 180°]);
* ``obs.n_intruders = K`` nearest intruders by horizontal distance (7 each): relative
  east/north/up position over the C1 size (30 km, 1200 m), relative east/north velocity over
  ``2·v_max``, horizontal distance over ``R_C1`` and a validity flag (all zero when fewer than K
  other aircraft are present);
* with ``obs.intruder_features="cpa"``, 3 more per intruder (10 each) - time to the closest
  point of approach within ``obs.cpa_lookahead_s`` (300 s) over that lookahead, the horizontal
  miss there over ``R_C2`` and the vertical separation there over ``H_C2`` (both clipped to
  ±4) - and the K intruders are ordered by threat: predicted C2 intrusions first (soonest
  first), then other approaching aircraft by how close their CPA comes, then diverging ones by
  distance;
* with ``obs.intruder_features="cpa_goal"``, 2 more (12 each): the horizontal miss / R_C2 and the
  vertical separation / H_C2 at the closest approach the aircraft would have if it flew its
  desired heading, speed and altitude from now on (clipped to ±4);
* with ``obs.intruder_features="cpa_goal_body"``, 6 more (18 each): relative position, relative
  velocity and the horizontal miss vector at the CPA in the own heading frame (along-track,
  cross-track to the right);
* with ``obs.summary=True``, 3 own features after the intruders, over *all* intruders: the
  smallest goal-CPA closeness, the smallest horizontal miss of a converging intruder, and the
  predicted-intrusion count / 4;
* with ``obs.prev_action=True``, 7 more at the end: the one-hot of the action the aircraft flew
  at the previous step (all 0 for a newcomer) - memory for a feed-forward policy;
* with ``obs.exit_time=True``, 2 more at the end: the time until the aircraft crosses the
  sector's circle flying straight on with its current heading and speed, and with its desired
  ones, each over ``obs.cpa_lookahead_s`` and clipped to [0, 1] - how long it has to be back at
  its desired state before it exits;
* with ``obs.command=True``, 3 more at the end: the altitude, speed and heading command minus
  the state (the pending command, in [-1, 1]) - what a policy needs when a command takes several
  steps (the response world option);
* with ``obs.vertical_edge=True``, 2 more at the end: over the intruders horizontally inside
  C2's radius, the clearance above and below in altitude steps before the two C2 boxes meet
  (clipped to 4 steps, / 4; 1 when there is none) - on the 100 m altitude grid a pair exactly
  600 m apart is one step from a loss of separation.

The observation returned together with ``terminated=True`` is the aircraft's final own state
(outside the circle after an exit) with an all-zero intruder block; its value is 0, so learners
must not bootstrap from it.  A truncated aircraft's observation is complete (bootstrap from it).

``observation_space`` is ``Box(low, high)`` with the finite per-feature bounds of
``obs.bounds(airspace)`` (:func:`marl_atc.sim.observation.observation_bounds`): ±1 for
the own features except ``x / R``, ``y / R`` in ±(1 + v_max·dt / R) (≈ ±1.0083, the final
observation after an exit); intruder positions and distance within ``2R / R_C1`` (10), vertical
offset within ``(z_max − z_min) / H_C1`` (≈ 3.33), velocities ±1, flags and the CPA time in
[0, 1], the clipped CPA misses in [0, 4] / [−4, 4].  Every observation lies inside it.

Global state (``env.state()``, ``env.state_space``): row ``k`` describes ``aircraft_k``: its 9 own
features followed by ``present`` and ``controllable`` flags (all zero before it enters and after it
leaves), flattened row-major to ``len(possible_agents) · 11`` floats; ``state_space`` bounds them
by the own-feature bounds and [0, 1].

## Actions

Each action moves the aircraft's *command* by one grid step (clamped to the envelope, heading
wrapped to [0°, 360°)); the aircraft flies toward it at ≤ 1.5 °/s and a flight-path angle ≤ 7.5°,
and every action completes within its 5 s step.

* An agent missing from the action dict (or given ``None``) takes action 0, "no action".
* An action for a name that is not in ``env.agents`` (a typo, an aircraft that already left or has
  not entered yet), or a value that is not an integer in 0–6 (``7``, ``-1``, ``2.5``, NaN, a
  string), raises ``ValueError`` naming the agent and the value; nothing is stepped.
* An aircraft that lost control (it entered another's C2 and the seeded RNG picked it) ignores
  its actions: a nonzero action is silently replaced by 0, not an error.  Its
  ``infos[agent]["action_mask"]`` then allows only action 0.  It regains control when that pair
  leaves C2 (unless ``uncontrollable_permanent=True``).

## Rewards

Per aircraft per step (docs/model.md §5; paper eq. 6–9): ``r = R(s, a, s') + γ·Φ(s') − Φ(s)``.

* ``R`` (eq. 7): −100 if it crashed; else −1 if inside another aircraft's C2; else +1 if at its
  desired altitude, speed and heading (|Δz| < 50 m, |Δs| < 2.5 m/s, |Δh| < 2.5°); else 0.
* ``Φ`` (eq. 8): ``−k·‖s − goal‖₁`` in action steps (|Δz|/100 m + |Δs|/5 m/s + |Δh|/5°,
  k = 0.1) when no aircraft is within its C1; ``b·(max(d_h/R_C2, d_z/H_C2) − 1)`` toward its
  nearest C2 intruder (eq. 9 with c1 = b/2R_C2, c2 = b/2H_C2, b = 1) when one is in its C2;
  0 otherwise, while uncontrollable, and after exit or crash.  ``shaping=False`` drops ``F``.
  ``c1_potential="goal"`` keeps the goal term while a neighbour is in C1 only (the specification's 0
  there pays a bonus for approaching traffic).  ``predicted_conflict_potential=c > 0`` adds
  ``−c·max_j clip(1 − max(miss_h/R_C2, |miss_z|/H_C2)/predicted_margin, 0, 1)`` over
  neighbours still approaching (straight-line CPA within the simulator's ``cpa_lookahead_s``).
* A crash gives ``−100 − Φ(s)`` (Φ after it is 0); an exit ``R − Φ(s)``.
* An aircraft that was uncontrollable at the start of the step gets 0, unless it crashed (or
  a safety term below is on).  A newly entered aircraft gets 0 in its first dicts.
* **Safety terms** (opt-in, all 0 by default: the paper's reward; ``conf/reward/safety.yaml``
  turns them on, Hydra ``reward=safety``).  Each is a cost (≤ 0), read at s', added to ``R``
  of *every* aircraft present at the step's start — also an uncontrollable one, so both
  aircraft of a pair pay — and replaced by the crash reward for a crashed one:
  ``los_penalty`` once per entry into another aircraft's C2 (× the pairs entering that step);
  ``intrusion_penalty·(1 − max(d_h/R_C2, d_z/H_C2))`` each step inside C2 (the deepest
  intrusion: 0 on the boundary, 1 when coinciding); ``predicted_penalty·max_j clip(1 −
  max(miss_h/R_C2, |miss_z|/H_C2), 0, 1)`` each step, over neighbours still approaching whose
  straight-line CPA within ``cpa_lookahead_s`` (300 s) lies inside C2 (with
  ``predicted_buffer_z_m`` > 0, inside C2 grown by that much vertically; with
  ``predicted_opening``, also over the neighbours no longer approaching, at their current
  separation); ``vertical_closing_penalty`` once per step in which the aircraft's own
  altitude change brought it vertically closer to a neighbour horizontally inside R_C2 and
  within H_C2 + ``vertical_closing_buffer_z_m`` (100 m) vertically.  ``safety.yaml``:
  ``los_penalty=-100``, ``intrusion_penalty=-10``, ``predicted_penalty=-3``,
  ``crash_penalty=-500``, paper goal terms; under it MVP out-scores nominal, and nominal a
  conflict-free policy that never reaches its goal (``eval/reward_ranking.py``).
* **Efficiency terms** (opt-in, 0 by default), added like the safety terms:
  ``maneuver_penalty`` each step a controllable aircraft flies an action other than 0 (what the
  extra-maneuvers metric counts), ``exit_penalty`` once when it exits away from its desired
  altitude, speed or heading (what the correct-exits metric counts as wrong).

## Termination and truncation

* ``terminated``: the aircraft exited (horizontal distance > radius) or crashed (both aircraft of
  a crash).  ``truncated``: the step limit was reached while it was still flying.
* Step limit: ``step_limit`` (default 1000 steps = 5000 s) in training and scenario modes;
  ``duration_s / decision_dt_s`` (17 280 steps for the 24-hour day) in poisson mode.
* Training episodes also end when all ``max_total`` aircraft have left; poisson and scenario
  episodes when the sector is empty and nothing more is scheduled.

## Arguments

``parallel_env(config=None, render_mode=None, obs=None, task=None, fixed_agents=False,
**overrides)``.  ``config`` is a :class:`marl_atc.sim.SimConfig` (copied, never mutated); any
field of it, of its sub-configs or of the reward (:class:`marl_atc.task.RewardConfig`) may be
overridden by bare name (unknown names raise ``TypeError`` with close matches; invalid values
raise ``ValueError``).  ``obs`` says what each aircraft observes; ``task`` (a
:class:`marl_atc.task.TaskConfig`: the reward and ``obs`` together) replaces both ``obs`` and the
reward's keywords (giving it beside them raises ``TypeError``);
``fixed_agents=True`` builds the fixed-agent view (above; it also takes ``n_slots``).  The common
ones, with defaults:

* ``obs=None``: a :class:`marl_atc.sim.ObsSpec` (None: ``ObsSpec()``) or its ``to_dict()``
  form (a mapping, for plain-data channels such as ``pettingzoo.make(..., obs={...})`` or
  RLlib's ``env_config``): ``n_intruders=0`` (K nearest intruders in each observation),
  ``intruder_features="basic"`` (``"cpa"``, ``"cpa_goal"``) and ``cpa_lookahead_s=300`` (the
  CPA features' horizon).  ``env.obs`` holds it.  Surveillance noise (opt-in, off by default):
  ``noise_pos_m``, ``noise_alt_m``, ``noise_vel_mps`` (σ of each observed intruder's position per
  axis, altitude and velocity per component; one ADS-B error per intruder per step, seen by every
  receiver) and ``dropout`` (probability that an intruder is missing from an aircraft's
  observation); the own state and the simulator (rewards, records, metrics) stay exact, and the
  noise comes from the task's generator, seeded by ``reset(seed=)``.
* ``render_mode=None``: ``"rgb_array"`` (``render()`` returns an ``H×W×3`` uint8 frame) or
  ``"human"`` (a matplotlib window, redrawn every step).
* ``traffic="training"``: ``"training"`` (≤ ``max_concurrent=10`` at once, ``max_total=30``
  aircraft), ``"poisson"`` (the evaluation day: ``density=1.0`` × 650 pairs/day over
  ``duration_s=86400``) or ``"scenario"``.
* ``scenario=None``: a list of aircraft dicts or a YAML/CSV path (see
  :mod:`marl_atc.sim.traffic.scenario`); giving it selects ``traffic="scenario"``.
* ``step_limit=1000`` (alias ``max_cycles``): truncation in training/scenario mode (poisson mode
  rejects it: set ``duration_s``).
* ``min_warning_time_s=120``, ``desired_heading_offset_max_deg=30``: traffic generation.
* ``c1_radius_m=30000``, ``c1_half_height_m=1200``, ``c2_radius_m=10000``,
  ``c2_half_height_m=600``, ``crash_distance_m=100``, ``uncontrollable_permanent=False``,
  ``radius_m=150000``: geometry and separation.
* ``gamma=0.99``, ``shaping=True``, ``goal_potential_k=0.1``, ``conflict_potential_b=1.0``,
  ``goal_reward=1``, ``conflict_penalty=-1``, ``crash_penalty=-100``, ``c1_potential="zero"``,
  ``predicted_conflict_potential=0``, ``predicted_margin=2``, ``los_penalty=0``,
  ``intrusion_penalty=0``, ``predicted_penalty=0``, ``maneuver_penalty=0``,
  ``exit_penalty=0``: reward.
* ``cpa_lookahead_s=300``: the simulator's CPA horizon (the predicted-separation reward terms and
  the IPR metric's predicted conflicts); the observation's is ``obs.cpa_lookahead_s``.
* ``command_delay_steps=0`` (world): command latency, an action takes effect that many steps after
  it is given (the aircraft flies its previous commands meanwhile; ``sim.pending_actions``).
* ``noncompliant_fraction=0`` (world): each aircraft is drawn at entry to ignore every command
  with this probability; it stays controllable in the mask (``sim.noncompliant`` is the truth).
* ``wind_east_mps=0``, ``wind_north_mps=0``, ``wind_gust_std_mps=0``, ``wind_gust_tau_s=600``
  (world): a uniform wind plus a Gauss-Markov gust per airspace (``sim.wind_gust_mps``); ground
  track = air track + wind; the observed heading and speed stay air-relative.

Seeding: ``reset(seed=s)`` re-seeds the simulator (traffic draws and the uncontrollable pick)
and the task's observation noise (``SeedSequence([s, OBS_NOISE_STREAM, 0])``, only with a noisy
``obs``); the same seed and actions give the same trajectory and observations.
``reset(seed=None)`` continues the current generators.  ``options`` is accepted and ignored.

## Version History

* v0: initial release (marl_atc 0.1.0).  Later additions that leave the defaults unchanged:
  ``intruder_features="cpa"``/``"cpa_goal"``, ``c1_potential="goal"`` and
  ``predicted_conflict_potential``
  (opt-in, for the "beat it" variants of ``docs/variants.md``); the safety terms
  ``los_penalty``, ``intrusion_penalty``, ``predicted_penalty`` (opt-in); the efficiency terms
  ``maneuver_penalty``, ``exit_penalty`` (opt-in).
* v0, observation argument: the flat keywords ``n_intruders=`` and ``intruder_features=`` became
  one argument, ``obs=ObsSpec(n_intruders=..., intruder_features=..., cpa_lookahead_s=...)``
  (or its dict form), with the observation's own CPA lookahead (the flat ``cpa_lookahead_s=``
  used to set the observation's and the simulator's at once; it now sets the simulator's
  only).  Defaults, observations, spaces and trajectories are unchanged, so the id stays v0;
  code passing the old keywords gets a ``TypeError`` that names ``obs=``.
* v0, mixed-density Poisson traffic (``density_max``): ``possible_agents`` is now bounded at
  ``density_max`` instead of ``density``, so a day drawn denser can no longer run out of agent
  names.  Other configurations are unchanged.
* v0, observation options ``cpa_goal_body``, ``summary`` and ``prev_action`` (opt-in; the
  default observation is unchanged).
* v0, observation option ``exit_time`` (opt-in; the default observation is unchanged).
* v0, observation option ``command`` (opt-in; the default observation is unchanged).
* v0, observation option ``vertical_edge`` (opt-in; the default observation is unchanged).
* v0, reward option ``predicted_buffer_z_m`` (opt-in; the default reward is unchanged).
* v0, reward option ``predicted_opening`` (opt-in; the default reward is unchanged).
* v0, reward option ``vertical_closing_penalty`` (opt-in; the default reward is unchanged).
* v0, fixed-agent view (``fixed_agents=True``, ``n_slots``; "Fixed-agent view" above): an
  opt-in face with constant slot agents for fixed-agent libraries; the dynamic-agent env, its
  defaults and trajectories are unchanged, so the id stays v0.
* v0, the task outside the simulator: the reward moved from ``SimConfig.reward`` to the env's
  task (``env.task``, ``task=TaskConfig(...)``); the flat reward keywords are unchanged and set
  the task's reward.  Rewards, observations and trajectories are bit for bit the same, so the
  id stays v0; ``env.config.reward`` no longer exists (read ``env.task.reward``).
* v0, world options ``command_delay_steps`` and ``noncompliant_fraction`` (``SimConfig.world``;
  opt-in, off by default: trajectories and random draws are bit for bit unchanged, so the id
  stays v0).  Rewards and ``last_action`` keep reporting the actions given.
* v0, surveillance noise (``obs.noise_pos_m``, ``noise_alt_m``, ``noise_vel_mps``,
  ``dropout``; opt-in): the other aircraft observed with ADS-B-like errors and dropouts from a
  generator seeded by ``reset(seed=)``; the default observation, spaces and trajectories are
  unchanged, so the id stays v0.
* v0, wind (``wind_east_mps``, ``wind_north_mps``, ``wind_gust_std_mps``, ``wind_gust_tau_s``;
  ``SimConfig.world``, opt-in, off by default: trajectories and random draws are bit for bit
  unchanged, so the id stays v0).  Under wind the final observation after an exit may lie up
  to ``|w|·dt / R`` beyond the ``x / R``, ``y / R`` bounds.
* v0, PettingZoo's ``observation_spaces`` / ``action_spaces`` dicts on both views (every possible
  agent to its shared space, as ``observation_space(agent)`` returns it), for libraries that read
  them (skrl's wrapper); nothing else changes.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ..sim.config import SimConfig
from ..sim.core import BatchedAirspace, StepResult
from ..sim.dynamics import N_ACTIONS
from ..sim.obs_spec import ObsSpec
from ..sim.observation import OWN_FEATURES, own_feature_bounds, own_features
from ..sim.traffic import traffic_mode
from ..task import Task, TaskConfig
from .options import build_config, task_config

AGENT_PREFIX = "aircraft_"
#: Per-aircraft columns of ``state()``.
def did_you_mean(name: Any, candidates: list[str]) -> str:
    """``"; did you mean 'a', 'b'?"`` for the names of ``candidates`` closest to ``name``, or
    ``""`` when none is close."""
    close = difflib.get_close_matches(str(name), candidates, n=3)
    return f"; did you mean {', '.join(map(repr, close))}?" if close else ""


def not_live_error(agent: Any, why: str) -> ValueError:
    """The error of an action addressed to ``agent``, which is not a live agent (``why``)."""
    return ValueError(f"step() got an action for {agent!r}, which is not a live agent ({why})")


STATE_FEATURES = (*OWN_FEATURES, "present", "controllable")
#: Keys of ``infos[agent]`` (besides ``action_mask``): the raw physical state, SI units.
INFO_KEYS = ("x_m", "y_m", "z_m", "heading_deg", "speed_mps", "desired_alt_m",
             "desired_speed_mps", "desired_heading_deg", "controllable", "pair_id")
_FLOAT_INFO = INFO_KEYS[:8]

_ONLY_NO_ACTION = np.zeros(N_ACTIONS, np.int8)
_ONLY_NO_ACTION[0] = 1
_ALL_ACTIONS = np.ones(N_ACTIONS, np.int8)


def agent_name(agent_id: int) -> str:
    """PettingZoo name of the aircraft with per-episode id ``agent_id``."""
    return f"{AGENT_PREFIX}{int(agent_id)}"


def parse_action(agent: Any, value: Any) -> int:
    """One agent's action as an int in 0–6 (``None`` means 0); ``ValueError`` naming the
    agent and the value for anything else (``7``, ``-1``, ``2.5``, NaN, a string)."""
    if value is None:
        return 0
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # ragged lists and the like
        arr = np.asarray(None)
    scalar = arr.reshape(()).item() if arr.size == 1 else None
    problem = None
    if isinstance(scalar, bool) or not isinstance(scalar, (int, float)):
        problem = "not an integer"
    elif isinstance(scalar, float) and not math.isfinite(scalar):
        problem = "not finite"
    elif isinstance(scalar, float) and not scalar.is_integer():
        problem = "not an integer"
    elif not 0 <= scalar < N_ACTIONS:
        problem = "out of range"
    if problem is not None:
        raise ValueError(f"invalid action for {agent!r}: {value!r} ({problem}; expected an "
                         f"integer in 0–{N_ACTIONS - 1})")
    return int(scalar)


def max_agents(config: SimConfig) -> int:
    """The ``possible_agents`` cap of a (validated) config: its traffic mode's
    ``max_aircraft``; see the module docstring."""
    return traffic_mode(config.traffic).max_aircraft(config.airspace)


class AirspaceParallelEnv(ParallelEnv):
    """PettingZoo ``ParallelEnv`` over one :class:`BatchedAirspace`; see the module docstring."""

    metadata = {"name": "marl_atc_airspace_v0", "render_modes": ["human", "rgb_array"],
                "render_fps": 10, "is_parallelizable": True}

    def __init__(self, config: SimConfig | None = None, render_mode: str | None = None,
                 obs: ObsSpec | Mapping[str, Any] | None = None, task: TaskConfig | None = None,
                 **overrides: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of "
                             f"{self.metadata['render_modes']}, got {render_mode!r}")
        self.config, reward = build_config(config, **overrides)
        self.task = Task(task_config(task, obs, reward))
        self.obs = self.task.config.obs
        self.render_mode = render_mode
        self.sim = BatchedAirspace(self.config, n_airspaces=1)
        self.possible_agents = [agent_name(k) for k in range(max_agents(self.config))]
        self._possible = frozenset(self.possible_agents)
        low, high = self.obs.bounds(self.config.airspace)
        self._obs_space = spaces.Box(low, high, (self.obs.dim,), np.float32)
        self._act_space = spaces.Discrete(N_ACTIONS)
        # PettingZoo's dict convention (skrl and others read these): one shared space per agent
        self.observation_spaces = dict.fromkeys(self.possible_agents, self._obs_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, self._act_space)
        own_lo, own_hi = own_feature_bounds(self.config.airspace)
        n_rows = len(self.possible_agents)
        self.state_space = spaces.Box(
            np.tile(np.concatenate([own_lo, np.zeros(2, np.float32)]), n_rows),
            np.tile(np.concatenate([own_hi, np.ones(2, np.float32)]), n_rows),
            (n_rows * len(STATE_FEATURES),), np.float32)
        self.agents: list[str] = []
        self._slot: dict[str, int] = {}
        self._started = False
        self._renderer = None

    # ------------------------------------------------------------------ spaces
    def _check_possible(self, agent: str) -> None:
        if agent not in self._possible:
            raise ValueError(f"unknown agent {agent!r}: agents are named {AGENT_PREFIX}<k> with "
                             f"0 <= k < {len(self.possible_agents)}")

    def observation_space(self, agent: str) -> spaces.Box:
        """The (shared) observation space: ``Box(low, high, (obs.dim,), float32)`` with the
        finite bounds ``obs.bounds(airspace)``."""
        self._check_possible(agent)
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Discrete:
        """The (shared) action space: ``Discrete(7)``."""
        self._check_possible(agent)
        return self._act_space

    # ------------------------------------------------------------------ clock
    @property
    def sim_step(self) -> int:
        """Decision steps simulated in this episode (including skipped empty ones)."""
        return int(self.sim.step_count[0])

    @property
    def time_s(self) -> float:
        """Simulated time since reset, in seconds."""
        return self.sim_step * self.config.airspace.decision_dt_s

    @property
    def aircraft_slots(self) -> dict[str, int]:
        """``{agent: slot}``: the core slot (index into ``env.sim``'s ``[1, M]`` arrays) of each
        live agent, in ``env.agents`` order; a copy (empty once the episode is over)."""
        return dict(self._slot)

    # ------------------------------------------------------------------ helpers
    def _live_slots(self) -> dict[str, int]:
        # Truncated aircraft stay present in the core (their last state bootstraps), but the
        # episode is over for them: no live agents once the airspace is done.
        if self.sim.done[0]:
            return {}
        slots = np.flatnonzero(self.sim.present[0])
        ids = self.sim.agent_id[0, slots]
        order = np.argsort(ids, kind="stable")
        return {agent_name(ids[i]): int(slots[i]) for i in order}

    def _observe(self, departed: np.ndarray | None = None) -> np.ndarray:
        """``[M, obs_dim]`` observations of airspace 0; ``departed`` ``[1, M]``: just-departed
        slots, observed in their final own state (``ObsSpec.compute``)."""
        return self.task.observe(self.sim, departed)[0]

    def _info(self, slot: int, mask_row: np.ndarray) -> dict[str, Any]:
        sim = self.sim
        info: dict[str, Any] = {"action_mask": mask_row}
        for key in _FLOAT_INFO:
            info[key] = float(getattr(sim, key)[0, slot])
        info["controllable"] = bool(sim.controllable[0, slot])
        info["pair_id"] = int(sim.pair_id[0, slot])
        return info

    def _mask_row(self, slot: int) -> np.ndarray:
        if self.sim.present[0, slot] and self.sim.controllable[0, slot]:
            return _ALL_ACTIONS.copy()
        return _ONLY_NO_ACTION.copy()

    def _skip_empty(self) -> dict[str, int]:
        """Advance through steps in which the sector is empty but traffic is still due; returns
        the slots of the aircraft that entered at the end (empty if the episode ended)."""
        sim = self.sim
        spawned: dict[str, int] = {}
        while not sim.done[0] and not sim.present[0].any():
            res = sim.step(np.zeros((1, sim.n_slots), np.int64))
            for slot in np.flatnonzero(res.spawned[0]):
                spawned[agent_name(sim.agent_id[0, slot])] = int(slot)
        return spawned

    def _check_cap(self) -> None:
        n_total = self.sim.queues[0].table.shape[0]
        if n_total > len(self.possible_agents):
            raise RuntimeError(f"the traffic holds {n_total} aircraft, more than the "
                               f"possible_agents cap {len(self.possible_agents)}; "
                               "max_agents() no longer matches marl_atc.sim.traffic")

    def _unknown_agent(self, agent: Any) -> ValueError:
        if agent in self._possible:
            agent_id = int(agent[len(AGENT_PREFIX):])
            why = ("it already left the airspace" if agent_id < int(self.sim.n_spawned[0])
                   else "it has not entered yet")
        else:
            why = "no such agent" + did_you_mean(agent, self.agents)
        return not_live_error(agent, why)

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode; ``seed`` re-seeds the simulator (and the task's observation noise),
        ``options`` is ignored."""
        self.sim.reset(seed=seed)
        if seed is not None:
            self.task.seed(1, seed=seed)
        self._check_cap()
        self._skip_empty()
        self.task.sync(self.sim)
        self._started = True
        self._slot = self._live_slots()
        self.agents = list(self._slot)
        obs_all = self._observe()
        obs = {a: obs_all[s] for a, s in self._slot.items()}
        infos = {a: self._info(s, self._mask_row(s)) for a, s in self._slot.items()}
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def step(self, actions: dict[str, Any]):
        """Advance one decision step; see "Actions" in the module docstring for what is
        accepted.  Returns ``(observations, rewards, terminations, truncations, infos)``."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if actions is None:
            actions = {}
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}}, got "
                             f"{type(actions).__name__}")
        sim = self.sim
        slot_actions = np.zeros((1, sim.n_slots), np.int64)
        for agent, value in actions.items():
            if agent not in self._slot:
                raise self._unknown_agent(agent)
            slot_actions[0, self._slot[agent]] = parse_action(agent, value)
        if not self.agents:  # the episode is over: nothing to step
            return {}, {}, {}, {}, {}

        before = self._slot
        self.task.begin_step(sim)
        res: StepResult = sim.step(slot_actions)
        reward = self.task.rewards(sim, res)
        spawned = {agent_name(sim.agent_id[0, s]): int(s)
                   for s in np.flatnonzero(res.spawned[0])}
        gone = res.terminated[0]
        obs_all = self._observe(departed=res.terminated)

        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for agent, s in before.items():
            obs[agent] = obs_all[s]
            rewards[agent] = float(reward[0, s])
            terms[agent] = bool(gone[s])
            truncs[agent] = bool(res.truncated[0, s])
            infos[agent] = self._info(s, self._mask_row(s))
        # Final observations are taken before skipping, which may hand freed slots to newcomers.
        late = self._skip_empty()
        if late:
            self.task.sync(sim)
            obs_all = self._observe()
            spawned.update(late)
        for agent, s in spawned.items():
            obs[agent] = obs_all[s]
            rewards[agent] = 0.0
            terms[agent] = False
            truncs[agent] = False
            infos[agent] = self._info(s, self._mask_row(s))

        self._slot = self._live_slots()
        self.agents = list(self._slot)
        expected = {a for a in before if not (terms[a] or truncs[a])} | set(spawned)
        if set(self.agents) != expected:
            raise RuntimeError(f"simulator bookkeeping mismatch: present {sorted(self.agents)} "
                               f"vs expected {sorted(expected)}")
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        """Global state, ``[len(possible_agents) · 11]`` float32 (see the module docstring)."""
        out = np.zeros((len(self.possible_agents), len(STATE_FEATURES)), np.float32)
        if self._slot:
            sim = self.sim
            slots = np.array(list(self._slot.values()), np.int64)
            rows = sim.agent_id[0, slots]
            out[rows, :len(OWN_FEATURES)] = own_features(sim, self.config.airspace)[0, slots]
            out[rows, len(OWN_FEATURES)] = 1.0
            out[rows, len(OWN_FEATURES) + 1] = sim.controllable[0, slots]
        return out.reshape(-1)

    # ------------------------------------------------------------------ rendering
    def _frame(self):
        # From the simulator, not the live agents: the aircraft truncated at the step limit
        # stay drawn, and the frame carries the core's LoS pairs, predicted conflicts and the
        # actions given (render.frame_from_sim).
        from .render import frame_from_sim

        return frame_from_sim(self.sim, 0)

    def render(self) -> np.ndarray | None:
        """``rgb_array``: an ``H×W×3`` uint8 frame; ``human``: draw the window, return None."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass "
                                  "render_mode='rgb_array' or 'human' to parallel_env()")
            return None
        if not self._started:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            from .render import AirspaceRenderer

            self._renderer = AirspaceRenderer(self.config.airspace, self.render_mode,
                                              fps=self.metadata["render_fps"])
        return self._renderer.draw(self._frame())

    def close(self) -> None:
        """Close the render window / figure (the simulator holds no other resources)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
