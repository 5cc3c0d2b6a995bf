"""Point-mass flight dynamics of docs/model.md §1, integrated in closed form over one decision step.

The reference simulator integrates at 0.1 s: speed jumps to its command, heading turns the
shortest way at ≤ 1.5 °/s, altitude moves at a flight-path angle ≤ 7.5° (vertical rate
≤ v·sin 7.5°, speed is the 3-D magnitude), and position advances by the mean of old and new
velocity.  Within a step the heading rate and vertical rate are piecewise constant with at most
one switch each, so the horizontal path is at most three circular arcs/straights whose
displacements have a closed form.  This replaces 50 ticks by a handful of array operations and
matches the literal 0.1 s integrator to well under a metre per step (``tests/test_dynamics.py``).

That is the *air* track.  Under the world's wind (``WorldConfig``: a uniform field plus a
Gauss-Markov gust per airspace, constant within a step) the ground track adds ``w·t``
(:func:`blow`, applied by :func:`~marl_atc.sim.command.fly`; the gust process:
:func:`gust_stationary`, :func:`advance_gusts`).

Under the world's response option (``WorldConfig.response_*``) speed, climb and turn reach their
commands at limited rates; that flight has a closed form of its own (:class:`ResponseMotion`,
:func:`plan_response`, :func:`response_position_at`, :func:`response_fly_step`), and without the
option none of it runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .config import AirspaceConfig
from .geometry import wrap_deg_180, wrap_deg_360

if TYPE_CHECKING:
    from .config import WorldConfig

#: The discrete actions of docs/model.md §2, by index.
ACTION_NAMES = ("no_action", "climb", "descend", "speed_up", "slow_down", "turn_left",
                "turn_right")
#: Size of the discrete action set: the one definition (the models' output width reads it).
N_ACTIONS = len(ACTION_NAMES)


def apply_actions(actions: np.ndarray, alt_cmd_m: np.ndarray, speed_cmd_mps: np.ndarray,
                  heading_cmd_deg: np.ndarray, cfg: AirspaceConfig
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Move commanded targets one grid step per action (docs/model.md §2), clamped to the envelope.

    ``actions``: int ``[...]`` in 0–6 (callers pass 0 for aircraft whose action is ignored).
    Returns the new ``(alt_cmd_m, speed_cmd_mps, heading_cmd_deg)``, each ``[...]``.
    """
    actions = np.asarray(actions)
    if actions.dtype.kind not in "iu" or actions.ndim == 0:
        alt = alt_cmd_m + cfg.alt_step_m * ((actions == 1).astype(float) - (actions == 2))
        spd = speed_cmd_mps + cfg.speed_step_mps * ((actions == 3).astype(float) - (actions == 4))
        hdg = heading_cmd_deg + cfg.heading_step_deg * ((actions == 6).astype(float)
                                                        - (actions == 5))
        return (np.clip(alt, cfg.alt_min_m, cfg.alt_max_m),
                np.clip(spd, cfg.speed_min_mps, cfg.speed_max_mps),
                wrap_deg_360(hdg))
    # Integer actions: look the command changes up in per-action tables (the same products
    # step·(±1 or 0) as above, so the same numbers); values outside 0–6 change nothing.
    if actions.size and (actions.min() < 0 or actions.max() >= N_ACTIONS):
        actions = np.where((actions >= 0) & (actions < N_ACTIONS), actions, 0)
    return apply_valid_actions(actions, alt_cmd_m, speed_cmd_mps, heading_cmd_deg, cfg)


_ALT_SIGN = np.array([0.0, 1.0, -1.0, 0.0, 0.0, 0.0, 0.0])
_SPD_SIGN = np.array([0.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0])
_HDG_SIGN = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1.0])
_TABLES: dict[tuple[float, float, float], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def apply_valid_actions(actions: np.ndarray, alt_cmd_m: np.ndarray, speed_cmd_mps: np.ndarray,
                        heading_cmd_deg: np.ndarray, cfg: AirspaceConfig
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`apply_actions` for integer actions already known to lie in 0–6 (no checks)."""
    key = (cfg.alt_step_m, cfg.speed_step_mps, cfg.heading_step_deg)
    tables = _TABLES.get(key)
    if tables is None:
        tables = _TABLES[key] = (cfg.alt_step_m * _ALT_SIGN, cfg.speed_step_mps * _SPD_SIGN,
                                 cfg.heading_step_deg * _HDG_SIGN)
    alt = alt_cmd_m + tables[0][actions]
    spd = speed_cmd_mps + tables[1][actions]
    hdg = heading_cmd_deg + tables[2][actions]
    return (np.minimum(np.maximum(alt, cfg.alt_min_m), cfg.alt_max_m),
            np.minimum(np.maximum(spd, cfg.speed_min_mps), cfg.speed_max_mps),
            wrap_deg_360(hdg))


@dataclass
class StepMotion:
    """Per-aircraft motion over one step, enough to evaluate the position at any time in it.

    All arrays ``[...]`` (the aircraft's batch shape).
    """

    turn_dir: np.ndarray        # -1, 0 or +1 (clockwise positive)
    turn_time_s: np.ndarray     # time spent turning, ≤ dt
    climb_dir: np.ndarray       # -1, 0 or +1
    climb_time_s: np.ndarray    # time spent climbing/descending, ≤ dt
    speed_mps: np.ndarray       # 3-D speed (already at its command)
    vz_max_mps: np.ndarray      # vertical rate while climbing
    v_horiz_climb_mps: np.ndarray  # horizontal speed while climbing
    heading0_deg: np.ndarray
    x0_m: np.ndarray
    y0_m: np.ndarray
    z0_m: np.ndarray

    @property
    def max_speed_mps(self) -> np.ndarray:
        """The highest speed within the step (what bounds the distance flown): the speed."""
        return self.speed_mps


def plan_step(x_m: np.ndarray, y_m: np.ndarray, z_m: np.ndarray, heading_deg: np.ndarray,
              alt_cmd_m: np.ndarray, speed_cmd_mps: np.ndarray, heading_cmd_deg: np.ndarray,
              cfg: AirspaceConfig) -> StepMotion:
    """Work out the turn and climb phases of one decision step toward the commands."""
    dt = cfg.decision_dt_s
    dh = wrap_deg_180(heading_cmd_deg - heading_deg)
    turn_time = np.minimum(np.abs(dh) / cfg.max_turn_rate_dps, dt)
    sin_g = np.sin(np.deg2rad(cfg.max_flight_path_angle_deg))
    vz_max = speed_cmd_mps * sin_g
    dz = alt_cmd_m - z_m
    climb_time = np.minimum(np.abs(dz) / vz_max, dt)
    return StepMotion(turn_dir=np.sign(dh), turn_time_s=turn_time, climb_dir=np.sign(dz),
                      climb_time_s=climb_time, speed_mps=speed_cmd_mps, vz_max_mps=vz_max,
                      v_horiz_climb_mps=speed_cmd_mps * np.sqrt(1.0 - sin_g * sin_g),
                      heading0_deg=heading_deg, x0_m=x_m, y0_m=y_m, z0_m=z_m)


def _arc(v_mps, duration_s, heading_deg, rate_dps):
    """East/north displacement flying ``duration_s`` at speed ``v`` from ``heading`` turning at
    ``rate`` (deg/s, signed).  Uses the chord form ``L·sinc(Δ/2)`` so straight flight is exact."""
    half = 0.5 * np.deg2rad(rate_dps * duration_s)
    mid = np.deg2rad(heading_deg) + half
    chord = v_mps * duration_s * np.sinc(half / np.pi)
    return chord * np.sin(mid), chord * np.cos(mid)


def position_at(m: StepMotion, t_s: np.ndarray | float, cfg: AirspaceConfig
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Position and heading at time ``t_s`` into the step, along the *air* track (under wind
    the ground position adds the airspace's ``wind·t_s``, :func:`blow`).

    ``t_s`` broadcasts against the motion arrays (e.g. ``[..., 1]`` against ``[..., S]`` motions
    expanded).  Returns ``(x_m, y_m, z_m, heading_deg)``.  A :class:`ResponseMotion` (the
    world's response option) is evaluated by :func:`response_position_at`.
    """
    if type(m) is not StepMotion:
        return response_position_at(m, t_s, cfg)
    rate = m.turn_dir * cfg.max_turn_rate_dps
    t1 = np.minimum(m.turn_time_s, m.climb_time_s)
    t2 = np.maximum(m.turn_time_s, m.climb_time_s)
    x = m.x0_m + 0.0 * t_s
    y = m.y0_m + 0.0 * t_s
    # Three pieces: both phases active, only the longer one, neither.
    for start, end in ((0.0, t1), (t1, t2), (t2, None)):
        mid = 0.5 * (start + end) if end is not None else start + 1.0
        turning = mid < m.turn_time_s if end is not None else False
        climbing = mid < m.climb_time_s if end is not None else False
        seg_end = np.minimum(t_s, end) if end is not None else t_s
        duration = np.maximum(seg_end - start, 0.0)
        v = np.where(climbing, m.v_horiz_climb_mps, m.speed_mps)
        seg_rate = np.where(turning, rate, 0.0)
        h_start = m.heading0_deg + rate * np.minimum(start, m.turn_time_s)
        dx, dy = _arc(v, duration, h_start, seg_rate)
        x = x + dx
        y = y + dy
    z = m.z0_m + m.climb_dir * m.vz_max_mps * np.minimum(t_s, m.climb_time_s)
    heading = wrap_deg_360(m.heading0_deg + rate * np.minimum(t_s, m.turn_time_s))
    return x, y, z, heading


def vertical_rate_at_end(m: StepMotion, cfg: AirspaceConfig) -> np.ndarray:
    """Vertical speed at the end of the step (non-zero only if the climb is unfinished)."""
    return np.where(m.climb_time_s >= cfg.decision_dt_s, m.climb_dir * m.vz_max_mps, 0.0)


_CLIMB: dict[float, tuple[float, float]] = {}


def _climb_constants(cfg: AirspaceConfig) -> tuple[float, float]:
    """``(sin γ_max, cos γ_max)`` exactly as :func:`plan_step` computes them (cached)."""
    c = _CLIMB.get(cfg.max_flight_path_angle_deg)
    if c is None:
        sin_g = np.sin(np.deg2rad(cfg.max_flight_path_angle_deg))
        c = _CLIMB[cfg.max_flight_path_angle_deg] = (sin_g, np.sqrt(1.0 - sin_g * sin_g))
    return c


# Constants as 0-d arrays: a NumPy operation with a 0-d array operand skips the conversion of a
# Python float (≈ 0.3 µs per call on small arrays); the values, hence the results, are the same.
_C0 = np.array(0.0)
_C05 = np.array(0.5)
_C180 = np.array(180.0)
_CM180 = np.array(-180.0)
_C360 = np.array(360.0)
_CPI = np.array(np.pi)
_EPS = np.array(np.finfo(np.float64).eps)
_FLY: dict[tuple[float, float, float], tuple[np.ndarray, ...]] = {}
#: From this many elements on, ``mod360_inplace`` uses two masked shifts instead of ``np.mod``
#: (the same numbers on the range it accepts; ``fmod`` is slow per element).
WRAP_SHIFT_MIN_SIZE = 256


def _fly_constants(cfg: AirspaceConfig) -> tuple[np.ndarray, ...]:
    """``(dt, max_turn_rate, sin γ, cos γ)`` as 0-d arrays (cached per config values)."""
    key = (cfg.decision_dt_s, cfg.max_turn_rate_dps, cfg.max_flight_path_angle_deg)
    c = _FLY.get(key)
    if c is None:
        sin_g, cos_g = _climb_constants(cfg)
        c = _FLY[key] = (np.array(cfg.decision_dt_s), np.array(cfg.max_turn_rate_dps),
                         np.array(sin_g), np.array(cos_g))
    return c


def wrap180_inplace(a: np.ndarray) -> None:
    """``a[...] = wrap_deg_180(a)`` for ``a`` in (−540, 540) (e.g. a difference of two headings
    in [0, 360)), with the same operations."""
    np.add(a, _C180, out=a)
    mod360_inplace(a)
    np.subtract(a, _C180, out=a)
    np.copyto(a, _C180, where=a == _CM180)


def mod360_inplace(a: np.ndarray) -> None:
    """``a[...] = np.mod(a, 360)`` for ``a`` in [−360, 720).

    ``np.mod`` is ``fmod`` (exact) plus 360 where that is negative; on [−360, 720) this is
    ``a + 360`` for ``a < 0`` and ``a − 360`` (exact) for ``a ≥ 360``, which large arrays get
    through two masked shifts."""
    if a.size < WRAP_SHIFT_MIN_SIZE:
        np.mod(a, _C360, out=a)
        return
    np.copyto(a, a + _C360, where=a < _C0)
    np.copyto(a, a - _C360, where=a >= _C360)


def _sinc(x: np.ndarray) -> np.ndarray:
    """``np.sinc`` without its Python overhead (same operations)."""
    y = _CPI * x
    y = np.where(y, y, _EPS)
    return np.sin(y) / y


#: Rows of the stacked phase arrays of :func:`fly_step` (``[2, ...]``): the turn (heading) and
#: the climb (altitude).
TURN, CLIMB = 0, 1
#: Rows of an east/north stack ``[2, ...]``: a position ``(x, y)`` or a heading's unit vector
#: ``(sin h, cos h)``.
EAST, NORTH = 0, 1


def plan_phases(x_m: np.ndarray, y_m: np.ndarray, z_m: np.ndarray, heading_deg: np.ndarray,
                alt_cmd_m: np.ndarray, speed_cmd_mps: np.ndarray, heading_cmd_deg: np.ndarray,
                cfg: AirspaceConfig) -> tuple[StepMotion, np.ndarray]:
    """Stage 1 of :func:`fly_step`: :func:`plan_step` with heading and altitude stacked, so
    each operation runs once on ``[2, ...]`` (the same numbers).

    Returns ``(motion, times)``: the step's :class:`StepMotion` (arrays ``[...]``) and
    ``times`` ``[2, ...]``, the turn and climb durations capped at ``decision_dt_s`` (rows
    ``TURN``, ``CLIMB``; ``motion.turn_time_s`` and ``motion.climb_time_s`` are its rows).
    ``heading_deg`` and ``heading_cmd_deg`` must lie in [0, 360)."""
    dt, max_rate, sin_g, cos_g = _fly_constants(cfg)
    shape = x_m.shape
    gap = np.empty((2,) + shape)                        # [heading gap, altitude gap]
    np.subtract(heading_cmd_deg, heading_deg, out=gap[TURN])
    wrap180_inplace(gap[TURN])
    np.subtract(alt_cmd_m, z_m, out=gap[CLIMB])
    rates = np.empty((2,) + shape)
    rates[TURN] = max_rate
    vz_max = np.multiply(speed_cmd_mps, sin_g, out=rates[CLIMB])
    times = np.abs(gap)
    np.divide(times, rates, out=times)
    np.minimum(times, dt, out=times)
    dirs = np.sign(gap)
    motion = StepMotion(dirs[TURN], times[TURN], dirs[CLIMB], times[CLIMB], speed_cmd_mps,
                        vz_max, speed_cmd_mps * cos_g, heading_deg, x_m, y_m, z_m)
    return motion, times


def _straight_chord(m: StepMotion, t2: np.ndarray) -> np.ndarray:
    """Length flown along the phases' piece ``[0, t2]`` before any sinc factor: at the climb's
    horizontal speed where the aircraft climbs, else at its speed (a new array)."""
    chord = np.where(m.climb_time_s > _C0, m.v_horiz_climb_mps, m.speed_mps)
    chord *= t2
    return chord


def phases_turn_and_climb(m: StepMotion, rt: np.ndarray, t2: np.ndarray, max_rate: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Stage 2, general path: some aircraft both turns and climbs in the step (no single action
    does that), so the phases make two pieces, ``[0, t1]`` and ``[t1, t2]``, each a turn and/or
    a climb (:func:`position_at`'s first two pieces at ``t = dt``).

    ``rt`` ``[...]``: the signed heading change rate·turn_time (deg); ``t2``: the end of the
    longer phase.  Returns ``(xy, unit)``, both ``[2, ...]``: the position at ``t2`` and the
    unit vector ``(sin, cos)`` of the heading after the turn."""
    rate = m.turn_dir * max_rate
    t1 = np.minimum(m.turn_time_s, m.climb_time_s)
    x, y = m.x0_m, m.y0_m
    mid = 0.5 * t1
    v = np.where(mid < m.climb_time_s, m.v_horiz_climb_mps, m.speed_mps)
    seg_rate = np.where(mid < m.turn_time_s, rate, 0.0)
    dx, dy = _arc(v, t1, m.heading0_deg + rate * 0.0, seg_rate)
    x = x + dx
    y = y + dy
    mid = 0.5 * (t1 + t2)
    v = np.where(mid < m.climb_time_s, m.v_horiz_climb_mps, m.speed_mps)
    seg_rate = np.where(mid < m.turn_time_s, rate, 0.0)
    dx, dy = _arc(v, t2 - t1, m.heading0_deg + rate * t1, seg_rate)
    xy = np.stack([x + dx, y + dy])
    unit = np.empty((2,) + m.x0_m.shape)
    ang = np.deg2rad(m.heading0_deg + rt)
    np.sin(ang, out=unit[EAST])
    np.cos(ang, out=unit[NORTH])
    return xy, unit


def phases_straight(m: StepMotion, t2: np.ndarray, xy_m: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Stage 2 when nobody turns: every piece runs straight along the initial heading (the
    middle one's half-angle is 0, sinc(0) = 1, and h0 + 0 = h0), so one sin/cos serves both.

    ``xy_m`` ``[2, ...]``: the start positions.  Returns ``(xy, unit)`` as
    :func:`phases_turn_and_climb`."""
    unit = np.empty((2,) + m.x0_m.shape)
    ang = np.deg2rad(m.heading0_deg)
    np.sin(ang, out=unit[EAST])
    np.cos(ang, out=unit[NORTH])
    return xy_m + _straight_chord(m, t2) * unit, unit


def phases_one_at_a_time(m: StepMotion, rt: np.ndarray, t2: np.ndarray, xy_m: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Stage 2 when no aircraft both turns and climbs (t1 = 0), some turn: the one piece
    ``[0, t2]`` is the turn (t2 = turn time), the climb (straight) or empty, so its rate is
    ``rate`` itself and rate·t2 = ``rt``.  Small arrays take every angle for everybody; large
    ones the initial heading's trigonometry for everybody (a non-turner's pieces run along it)
    and the turn's own angles for the turners only (:data:`WRAP_SHIFT_MIN_SIZE`).

    Returns ``(xy, unit)`` as :func:`phases_turn_and_climb`."""
    chord = _straight_chord(m, t2)
    heading_deg = m.heading0_deg
    unit = np.empty((2,) + m.x0_m.shape)
    if heading_deg.size < WRAP_SHIFT_MIN_SIZE:
        half = _C05 * np.deg2rad(rt)
        mid = np.deg2rad(heading_deg)
        mid += half
        chord *= _sinc(half / _CPI)
        np.sin(mid, out=unit[EAST])
        np.cos(mid, out=unit[NORTH])
        xy = xy_m + chord * unit
        ang = np.deg2rad(heading_deg + rt)
        np.sin(ang, out=unit[EAST])
        np.cos(ang, out=unit[NORTH])
        return xy, unit
    a0 = np.deg2rad(heading_deg)
    np.sin(a0, out=unit[EAST])
    np.cos(a0, out=unit[NORTH])
    k = rt.reshape(-1).nonzero()[0]
    rt_k = rt.reshape(-1)[k]
    h0_k = heading_deg.reshape(-1)[k]
    half = _C05 * np.deg2rad(rt_k)
    mid = a0.reshape(-1)[k] + half
    chord.reshape(-1)[k] *= _sinc(half / _CPI)
    unit_mid = unit.copy()
    flat = unit_mid.reshape(2, -1)
    flat[EAST, k] = np.sin(mid)
    flat[NORTH, k] = np.cos(mid)
    xy = xy_m + chord * unit_mid
    ang = np.deg2rad(h0_k + rt_k)
    flat = unit.reshape(2, -1)
    flat[EAST, k] = np.sin(ang)
    flat[NORTH, k] = np.cos(ang)
    return xy, unit


def fly_phases(m: StepMotion, rt: np.ndarray, t2: np.ndarray, xy_m: np.ndarray,
               max_rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stage 2 of :func:`fly_step`: the horizontal flight through the turn and climb phases,
    up to ``t2`` (the end of the longer one), by the cheapest path that is exact for the
    batch; returns ``(xy, unit)`` ``[2, ...]`` (see :func:`phases_turn_and_climb`)."""
    if np.count_nonzero(np.minimum(m.turn_time_s, m.climb_time_s)):
        return phases_turn_and_climb(m, rt, t2, max_rate)
    if not np.count_nonzero(rt):
        return phases_straight(m, t2, xy_m)
    return phases_one_at_a_time(m, rt, t2, xy_m)


def snap_to_commands(m: StepMotion, times: np.ndarray, rt: np.ndarray, alt_cmd_m: np.ndarray,
                     heading_cmd_deg: np.ndarray, dt: np.ndarray, active: np.ndarray | None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stage 4 of :func:`fly_step`: ``(z1, heading1, vz1)`` at the step's end.  A phase that
    ends inside the step lands exactly on its command (``z1 = alt_cmd``, ``heading1 =
    heading_cmd``, ``vz1 = 0``); an unfinished one (``times >= dt``) is where the climb or
    turn has got to, still climbing at ``vz_max``.  When no aircraft of ``active`` has an
    unfinished phase the commands themselves are returned (and ``vz1`` is the 0-d zero)."""
    unfinished = times >= dt
    if active is not None:
        unfinished &= active
    z1, vz1, h1 = alt_cmd_m, _C0, heading_cmd_deg
    if np.count_nonzero(unfinished):
        if np.count_nonzero(unfinished[CLIMB]):
            late = times[CLIMB] >= dt
            z1 = np.where(late, m.z0_m + m.climb_dir * m.vz_max_mps * m.climb_time_s,
                          alt_cmd_m)
            vz1 = np.where(late, m.climb_dir * m.vz_max_mps, 0.0)
        if np.count_nonzero(unfinished[TURN]):
            h1 = np.where(times[TURN] >= dt, wrap_deg_360(m.heading0_deg + rt), heading_cmd_deg)
    return z1, h1, vz1


def fly_step(x_m: np.ndarray, y_m: np.ndarray, z_m: np.ndarray, heading_deg: np.ndarray,
             alt_cmd_m: np.ndarray, speed_cmd_mps: np.ndarray, heading_cmd_deg: np.ndarray,
             cfg: AirspaceConfig, out: tuple[np.ndarray, ...] | None = None,
             active: np.ndarray | None = None, xy_m: np.ndarray | None = None,
             out_xy: np.ndarray | None = None
             ) -> tuple[StepMotion, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One whole decision step: ``(motion, x1, y1, z1, heading1, vz1)`` at its end.

    Bit-for-bit the same numbers as :func:`plan_step`, then :func:`position_at` at
    ``t = decision_dt_s``, then snapping finished turns/climbs onto their commands
    (``heading1 = heading_cmd`` where the turn ends inside the step, ``z1 = alt_cmd`` where the
    climb does) and :func:`vertical_rate_at_end`; only operations that are exact no-ops at
    ``t = dt`` are left out, so it costs about a third of the array passes.  In the common case
    (no aircraft both turns and climbs: one action changes one command, and every action
    finishes inside its step) the first piece is empty, the second one is a turn or a climb,
    and the third one is straight (``sinc(0) = 1``); when nobody turns, both share one heading.

    The stages: 1. :func:`plan_phases`; 2. :func:`fly_phases` (the turn and climb pieces, by
    one of three paths); 3. the last piece, straight at the commanded speed from the end of
    the phases to ``dt``; 4. :func:`snap_to_commands`.

    ``heading_deg`` and ``heading_cmd_deg`` must lie in [0, 360) (the core's invariant).
    ``out``: optional arrays ``(x1, y1, z1, heading1, vz1)`` to write the results into; without
    one, ``z1`` / ``heading1`` may be ``alt_cmd_m`` / ``heading_cmd_deg`` themselves.
    ``active``: optional bool mask of the aircraft whose results matter (the others' results
    are still computed, but do not steer the choice of code path).  ``xy_m``: optional
    ``[2, ...]`` stack of ``x_m, y_m`` (saves a pass); ``out_xy``: optional ``[2, ...]`` array
    for ``(x1, y1)`` (then ``out[0]``, ``out[1]`` are ignored).
    """
    dt, max_rate, _, _ = _fly_constants(cfg)
    motion, times = plan_phases(x_m, y_m, z_m, heading_deg, alt_cmd_m, speed_cmd_mps,
                                heading_cmd_deg, cfg)
    rt = motion.turn_dir * max_rate * motion.turn_time_s     # the heading change, deg
    t2 = np.maximum(motion.turn_time_s, motion.climb_time_s)
    if xy_m is None:
        xy_m = np.stack([x_m, y_m])
    xy, unit = fly_phases(motion, rt, t2, xy_m, max_rate)
    # 3. the last piece: straight (rate 0, sinc(0) = 1) at the commanded speed
    chord = speed_cmd_mps * (dt - t2)
    xy = np.add(xy, chord * unit, out=xy if out_xy is None else out_xy)
    if out is None:
        out = (None,) * 5
    x1, y1 = _place_xy(xy, out[:2], out_xy)
    results = _place_results(snap_to_commands(motion, times, rt, alt_cmd_m, heading_cmd_deg,
                                              dt, active), out[2:], x_m.shape)
    return (motion, x1, y1, *results)


def _place_xy(xy: np.ndarray, out: tuple[np.ndarray | None, ...], out_xy: np.ndarray | None
              ) -> tuple[np.ndarray, np.ndarray]:
    """``(x1, y1)`` ``[...]`` of :func:`fly_step` from the end positions ``xy`` ``[2, ...]``:
    views of ``xy`` when it already is the caller's ``out_xy`` (or no ``out`` array is
    given), else copied into the caller's ``out = (x1, y1)`` arrays."""
    x1, y1 = xy[EAST], xy[NORTH]
    if out_xy is None:
        if out[0] is not None:
            np.copyto(out[0], x1)
            x1 = out[0]
        if out[1] is not None:
            np.copyto(out[1], y1)
            y1 = out[1]
    return x1, y1


def _place_results(values: tuple[np.ndarray, ...], out: tuple[np.ndarray | None, ...],
                   shape: tuple[int, ...]) -> list[np.ndarray]:
    """``[z1, heading1, vz1]`` of :func:`fly_step` from :func:`snap_to_commands`' ``values``:
    copied into the caller's ``out`` arrays where given, else the values themselves, the 0-d
    zero ``vz1`` of a step without unfinished phases spread to ``shape``, so that every
    result is per aircraft."""
    results = []
    for value, target in zip(values, out, strict=True):
        if target is None:
            if value is _C0:
                value = np.zeros(shape)
            target = value
        else:
            np.copyto(target, value)
        results.append(target)
    return results


# ------------------------------------------------------------------ wind (WorldConfig)
# The closed form above is the *air* track.  The ground track adds the wind's displacement:
# a wind uniform over the sector (the world's ``wind_east_mps``, ``wind_north_mps`` plus the
# airspace's gust, constant within a step), so over a step every aircraft of an airspace is
# displaced by the same ``w·dt`` (at time t into the step by ``w·t``).  Headings and speeds
# stay air-relative (what the aircraft flies and reports).


def wind_on(world: WorldConfig) -> bool:
    """Whether ``world`` blows at all (a uniform component or gusts); without wind the step
    runs no wind code, so it flies bit for bit as the ideal world."""
    return bool(world.wind_east_mps or world.wind_north_mps or world.wind_gust_std_mps > 0)


def wind_mps(world: WorldConfig, gust_mps: np.ndarray) -> np.ndarray:
    """``[B, 2]`` the wind (east, north, m/s) of each airspace: the uniform field plus the
    airspace's gust ``gust_mps`` ``[B, 2]`` (ignored when the world has no gusts)."""
    uniform = np.array([world.wind_east_mps, world.wind_north_mps])
    if world.wind_gust_std_mps > 0:
        return gust_mps + uniform
    return np.broadcast_to(uniform, gust_mps.shape)


def blow(xy_m: np.ndarray, wind: np.ndarray, t_s: float) -> np.ndarray:
    """Add the displacement ``wind·t_s`` of each airspace's wind ``wind`` ``[B, 2]`` to the
    positions ``xy_m`` ``[2, B, M]`` (rows ``EAST``, ``NORTH``), in place; returns ``xy_m``."""
    xy_m += (wind.T * t_s)[:, :, None]
    return xy_m


def gust_stationary(world: WorldConfig, rng: np.random.Generator) -> np.ndarray:
    """``[2]``: a gust drawn from the process's stationary distribution N(0, σ²·I) (two
    standard normals of ``rng``), what an airspace starts its episode with; zeros, and no
    draw, when σ = ``wind_gust_std_mps`` is 0."""
    sigma = world.wind_gust_std_mps
    if not sigma > 0:
        return np.zeros(2)
    return sigma * rng.standard_normal(2)


def advance_gusts(world: WorldConfig, gust_mps: np.ndarray, rngs: list[np.random.Generator],
                  running: np.ndarray, dt_s: float) -> np.ndarray:
    """One decision step of each running airspace's gust (``running`` ``[B]`` bool; a frozen
    airspace's gust stays) in place in ``gust_mps`` ``[B, 2]``: the exact discretisation of
    the first-order Gauss-Markov process of stationary std σ and correlation time τ,
    ``w ← a·w + sqrt(1 − a²)·σ·ξ``, ``a = exp(−dt/τ)``, ``ξ`` two standard normals from the
    airspace's own generator (airspaces in order; nothing is drawn when σ = 0).  Returns
    ``gust_mps``."""
    sigma = world.wind_gust_std_mps
    if not sigma > 0:
        return gust_mps
    ratio = dt_s / world.wind_gust_tau_s
    a = math.exp(-ratio)
    q = sigma * math.sqrt(-math.expm1(-2.0 * ratio))     # σ·sqrt(1 − a²), accurate for τ ≫ dt
    for b in np.flatnonzero(running):
        gust_mps[b] = a * gust_mps[b] + q * rngs[b].standard_normal(2)
    return gust_mps


# ------------------------------------------------------------------ response (WorldConfig)
# Under the world's response option speed, climb and turn reach their commands at limited
# rates: the true airspeed moves toward its command at ≤ a (``response_accel_mps2``), the
# vertical rate is ≤ min(c, v·sin γ_max) (``response_climb_mps``), the turn rate ≤ min(r,
# airspace.max_turn_rate_dps) (``response_turn_dps``).  Each phase runs at its full rate until
# its command is reached (never past it), so within a step the speed, heading and altitude are
# piecewise linear with at most one switch each: at most four pieces, each with a constant
# acceleration, turn rate and vertical rate, whose displacement has a closed form.


def response_on(world: WorldConfig | None) -> bool:
    """Whether ``world`` limits any response rate; without it the step runs the ideal closed
    form (:func:`fly_step`) and no response code, bit for bit as the ideal world."""
    return world is not None and bool(world.response_accel_mps2 > 0
                                      or world.response_climb_mps > 0
                                      or world.response_turn_dps > 0)


def speed_rows(world: WorldConfig | None) -> int:
    """Rows of ``SimState.speed_cmd_mps`` that ``world`` needs: 1 when the acceleration is
    limited (the speed command is then state of its own), else 0."""
    return 1 if world is not None and world.response_accel_mps2 > 0 else 0


def response_turn_rate_dps(cfg: AirspaceConfig, world: WorldConfig) -> float:
    """The turn rate flown under ``world``: ``min(max_turn_rate_dps, response_turn_dps)``
    (the airspace's alone when the latter is 0)."""
    if world.response_turn_dps > 0:
        return min(cfg.max_turn_rate_dps, world.response_turn_dps)
    return cfg.max_turn_rate_dps


@dataclass
class ResponseMotion:
    """Per-aircraft motion over one step under limited response rates (the world's response
    option), enough to evaluate the state at any time in it (:func:`response_position_at`).

    All arrays ``[...]``.  Each phase runs from the step's start at its signed rate for its
    time (≤ dt), then holds: ``speed(t) = speed0 + accel·min(t, speed_time)``, ``heading(t) =
    heading0 + turn_rate·min(t, turn_time)``, ``z(t) = z0 + climb_rate·min(t, climb_time)``;
    the speed is the 3-D magnitude, the horizontal speed ``√(speed² − vz²)``."""

    speed0_mps: np.ndarray      # speed at the step's start (the command when a = ∞)
    accel_mps2: np.ndarray      # signed acceleration while the speed changes
    speed_time_s: np.ndarray    # time spent changing speed, ≤ dt
    turn_rate_dps: np.ndarray   # signed turn rate while turning (clockwise positive)
    turn_time_s: np.ndarray     # time spent turning, ≤ dt
    climb_rate_mps: np.ndarray  # signed vertical rate while climbing/descending
    climb_time_s: np.ndarray    # time spent climbing/descending, ≤ dt
    heading0_deg: np.ndarray
    x0_m: np.ndarray
    y0_m: np.ndarray
    z0_m: np.ndarray

    @property
    def max_speed_mps(self) -> np.ndarray:
        """The highest speed within the step (what bounds the distance flown)."""
        return np.maximum(self.speed0_mps, self.speed0_mps + self.accel_mps2 * self.speed_time_s)


def plan_response(x_m: np.ndarray, y_m: np.ndarray, z_m: np.ndarray, heading_deg: np.ndarray,
                  speed_mps: np.ndarray, alt_cmd_m: np.ndarray, speed_cmd_mps: np.ndarray,
                  heading_cmd_deg: np.ndarray, cfg: AirspaceConfig, world: WorldConfig
                  ) -> ResponseMotion:
    """The phases of one decision step toward the commands under ``world``'s response rates.

    ``speed_mps``: the speed at the step's start (ignored when the acceleration is unlimited:
    the speed then jumps to ``speed_cmd_mps``, as in the ideal world).  The vertical-rate limit
    is constant within the step: ``min(response_climb_mps, sin γ_max · the lowest speed of the
    step)``, the angle's term alone when ``response_climb_mps`` is 0 (the lowest speed, so that
    the flight-path angle stays ≤ γ_max while the speed changes)."""
    dt = cfg.decision_dt_s
    a = world.response_accel_mps2
    zeros = np.zeros(np.shape(x_m))
    with np.errstate(divide="ignore", invalid="ignore"):    # empty slots hold zeros
        if a > 0:
            dv = speed_cmd_mps - speed_mps
            speed_time = np.minimum(np.abs(dv) / a, dt)
            accel = np.sign(dv) * a
            speed0 = speed_mps + zeros
        else:
            speed_time, accel, speed0 = zeros, zeros, speed_cmd_mps + zeros
        speed_end = speed0 + accel * speed_time
        rate = response_turn_rate_dps(cfg, world)
        dh = wrap_deg_180(heading_cmd_deg - heading_deg)
        turn_time = np.minimum(np.abs(dh) / rate, dt)
        vz_max = np.sin(np.deg2rad(cfg.max_flight_path_angle_deg)) * np.minimum(speed0, speed_end)
        if world.response_climb_mps > 0:
            vz_max = np.minimum(vz_max, world.response_climb_mps)
        dz = alt_cmd_m - z_m
        climb_time = np.minimum(np.abs(dz) / vz_max, dt)
    return ResponseMotion(speed0_mps=speed0, accel_mps2=accel, speed_time_s=speed_time,
                          turn_rate_dps=np.sign(dh) * rate, turn_time_s=turn_time,
                          climb_rate_mps=np.sign(dz) * vz_max, climb_time_s=climb_time,
                          heading0_deg=heading_deg + zeros, x0_m=x_m + zeros, y0_m=y_m + zeros,
                          z0_m=z_m + zeros)


def _bend(alpha: np.ndarray) -> np.ndarray:
    """``(sin α − α cos α) / (2α²)`` (its series ``α/6 − α³/60`` near 0): the sideways
    displacement, per unit of speed change × duration, of an arc of half-angle ``α`` flown at
    a linearly changing speed."""
    small = np.abs(alpha) < 1e-3
    a = np.where(small, 1.0, alpha)
    exact = (np.sin(a) - a * np.cos(a)) / (2.0 * a * a)
    return np.where(small, alpha / 6.0 - alpha ** 3 / 60.0, exact)


def response_position_at(m: ResponseMotion, t_s: np.ndarray | float, cfg: AirspaceConfig
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`position_at` for a :class:`ResponseMotion`: position and heading at time ``t_s``
    (≤ ``decision_dt_s``) into the step, along the air track; ``t_s`` broadcasts against the
    motion arrays.

    The step splits at the three phase ends into four pieces, in each of which the speed is
    linear, the turn rate and the vertical rate constant.  A piece of duration T, half-angle
    α = ω·T/2 and mid heading μ displaces by ``v̄·T·sinc(α)·u(μ) + Δv_h·T·k(α)·u'(μ)``: the
    mean horizontal speed along the arc's chord, plus the sideways shift of a speed that
    changes along the arc (:func:`_bend`; u = (sin, cos), u' its derivative).  The horizontal
    speed √(v² − vz²) of a piece that both climbs and changes speed is taken linear between
    its end values (off by < 0.1 m per step at the envelope's speeds)."""
    dt = cfg.decision_dt_s
    bp = np.sort(np.stack(np.broadcast_arrays(m.speed_time_s, m.turn_time_s, m.climb_time_s)),
                 axis=0)
    t = np.asarray(t_s, float)
    x = m.x0_m + 0.0 * t
    y = m.y0_m + 0.0 * t
    starts = (0.0, bp[0], bp[1], bp[2])
    ends = (bp[0], bp[1], bp[2], dt)
    for start, end in zip(starts, ends, strict=True):
        mid = 0.5 * (start + end)
        lo, hi = np.minimum(start, t), np.minimum(end, t)
        duration = hi - lo
        vz = np.where(mid < m.climb_time_s, m.climb_rate_mps, 0.0)
        vz2 = vz * vz
        v_lo = m.speed0_mps + m.accel_mps2 * np.minimum(lo, m.speed_time_s)
        v_hi = m.speed0_mps + m.accel_mps2 * np.minimum(hi, m.speed_time_s)
        vh_lo = np.sqrt(np.maximum(v_lo * v_lo - vz2, 0.0))
        vh_hi = np.sqrt(np.maximum(v_hi * v_hi - vz2, 0.0))
        omega = np.where(mid < m.turn_time_s, m.turn_rate_dps, 0.0)
        h_lo = m.heading0_deg + m.turn_rate_dps * np.minimum(lo, m.turn_time_s)
        half = 0.5 * np.deg2rad(omega * duration)
        mu = np.deg2rad(h_lo) + half
        chord = 0.5 * (vh_lo + vh_hi) * duration * np.sinc(half / np.pi)
        bend = (vh_hi - vh_lo) * duration * _bend(half)
        sin_mu, cos_mu = np.sin(mu), np.cos(mu)
        x = x + chord * sin_mu + bend * cos_mu
        y = y + chord * cos_mu - bend * sin_mu
    z = m.z0_m + m.climb_rate_mps * np.minimum(t, m.climb_time_s)
    heading = wrap_deg_360(m.heading0_deg + m.turn_rate_dps * np.minimum(t, m.turn_time_s))
    return x, y, z, heading


def plan_motion(x_m: np.ndarray, y_m: np.ndarray, z_m: np.ndarray, heading_deg: np.ndarray,
                speed_mps: np.ndarray, alt_cmd_m: np.ndarray, speed_cmd_mps: np.ndarray,
                heading_cmd_deg: np.ndarray, cfg: AirspaceConfig,
                world: WorldConfig | None = None) -> StepMotion | ResponseMotion:
    """The motion the core flies over one step from the state at its start (``speed_mps``: the
    flown speed) toward the step's commands, in ``world``: :func:`plan_response` under the
    response option, else :func:`plan_step` (the ideal flight, which ignores ``speed_mps``).
    For a caller that rebuilds the core's track (sample it with :func:`position_at`); the
    speed command of the step is the deltas applied to ``SimState.speed_cmd_mps[0]`` under an
    acceleration limit, else to ``speed_mps``."""
    if response_on(world):
        return plan_response(x_m, y_m, z_m, heading_deg, speed_mps, alt_cmd_m, speed_cmd_mps,
                             heading_cmd_deg, cfg, world)
    return plan_step(x_m, y_m, z_m, heading_deg, alt_cmd_m, speed_cmd_mps, heading_cmd_deg, cfg)


def response_fly_step(x_m: np.ndarray, y_m: np.ndarray, z_m: np.ndarray,
                      heading_deg: np.ndarray, speed_mps: np.ndarray, alt_cmd_m: np.ndarray,
                      speed_cmd_mps: np.ndarray, heading_cmd_deg: np.ndarray,
                      cfg: AirspaceConfig, world: WorldConfig
                      ) -> tuple[ResponseMotion, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                 np.ndarray, np.ndarray]:
    """One whole decision step under ``world``'s response rates:
    ``(motion, x1, y1, z1, heading1, speed1, vz1)`` at its end (:func:`plan_response`, then
    :func:`response_position_at` at dt).  A phase that ends inside the step lands exactly on
    its command (``z1 = alt_cmd``, ``heading1 = heading_cmd``, ``speed1 = speed_cmd``,
    ``vz1 = 0``); an unfinished one is where its rate has got it, ``vz1`` the climb's rate."""
    dt = cfg.decision_dt_s
    m = plan_response(x_m, y_m, z_m, heading_deg, speed_mps, alt_cmd_m, speed_cmd_mps,
                      heading_cmd_deg, cfg, world)
    x1, y1, _, _ = response_position_at(m, dt, cfg)
    climbing = m.climb_time_s >= dt
    z1 = np.where(climbing, m.z0_m + m.climb_rate_mps * m.climb_time_s, alt_cmd_m)
    vz1 = np.where(climbing, m.climb_rate_mps, 0.0)
    h1 = np.where(m.turn_time_s >= dt,
                  wrap_deg_360(m.heading0_deg + m.turn_rate_dps * m.turn_time_s), heading_cmd_deg)
    v1 = np.where(m.speed_time_s >= dt, m.speed0_mps + m.accel_mps2 * m.speed_time_s,
                  speed_cmd_mps)
    return m, x1, y1, z1, h1, v1, vz1
