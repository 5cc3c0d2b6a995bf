"""The policy side of the BlueSky plugin: BlueSky's traffic in, resolution commands out.

Nothing here imports BlueSky.  The plugin (:mod:`.reso`) copies BlueSky's traffic arrays into
a :class:`TrafficView` every decision step (5 s) and hands it to :meth:`PolicyMirror.decide`,
which returns a :class:`ResolutionOutput`: per aircraft, whether the policy holds it and the
track / true airspeed / altitude / vertical speed it is to fly.  BlueSky's autopilot flies
every aircraft the policy does not hold.

The mirror.  As in BlueSky in the loop (:mod:`marl_atc.evaluation.bluesky_loop`), the project's
own simulation core runs as a mirror of BlueSky: a one-airspace
:class:`~marl_atc.sim.core.BatchedAirspace` whose every decision step is "flown" by reading
BlueSky's state back (the external-flight hook, :mod:`marl_atc.sim.external`), so that any
policy acts on it unchanged (``policy.act(sim)``) and the conflict geometry, the
uncontrollable rule and every observation feature are the project's.  One decision step:

1. **Flight.**  The mirror steps with the actions of the previous decision; the flown state
   of each aircraft is BlueSky's now (position through :class:`GeoReference` around the sector
   centre, altitude, heading, TAS, vertical speed).  An aircraft that BlueSky deleted, or that
   left the policy's domain, is placed outside the sector so that the core's own exit rule
   removes it.
2. **Traffic.**  Aircraft that entered the domain (a new ``CRE``, or flying into the sector)
   are queued at the mirror's next step and so spawned at the end of it, at their BlueSky
   state.
3. **Goal.**  Every aircraft's desired state (the policy's goal: heading, altitude, speed at
   exit) is its BlueSky autopilot's current target (``ap.trk``, ``ap.alt``, ``ap.tas``), clipped
   to the envelope.  A user's scenario has no desired exit state; the autopilot's target is
   what the user (``HDG``/``ALT``/``SPD``, a route) asked the aircraft to fly, and for an
   aircraft only created (``CRE``) it is its creation heading, altitude and speed (choice).
4. **Commands.**  Aircraft the policy does not hold have their mirror commands reset to the
   goal (the autopilot flies exactly that).  The policy acts; each action moves the heading,
   altitude or speed command by one grid step (``dynamics.apply_valid_actions``, the core's
   numbers: ±5°, ±100 m, ±5 m/s, clamped to the envelope).  An aircraft is **held** while its
   commands are off its goal by more than the goal tolerances (2.5°, 50 m, 2.5 m/s): the
   policy moved it away and has not brought it back; BlueSky then flies the commands as the
   resolution (``cr.trk``, ``cr.tas`` as true airspeed, ``cr.alt``, and ``cr.vs`` = the
   project's climb rate, speed · sin 7.5°, which BlueSky's performance model limits).  Once
   the policy has steered the commands back to the goal, the aircraft is released to its
   autopilot.

The policy's domain (choice): the aircraft inside the sector (the project's 150 km circle
around the centre, ``MARLATC CENTER`` or by default the mean position of the traffic at the
first decision) and inside the flight envelope the policies were trained in (6 000–10 000 m,
215–250 m/s TAS).  Others fly on under their autopilot and are not seen by the policy.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marl_atc.evaluation.bluesky_export import GeoReference
from marl_atc.sim.config import AirspaceConfig, SimConfig, TrafficConfig
from marl_atc.sim.core import BatchedAirspace
from marl_atc.sim.dynamics import apply_valid_actions
from marl_atc.sim.external import FlownStep
from marl_atc.sim.geometry import wrap_deg_180
from marl_atc.sim.spawn import sync_queue
from marl_atc.sim.traffic import SPAWN_FIELDS, SpawnQueue

__all__ = ["DEFAULT_POLICY", "REPO_ROOT", "PolicyMirror", "ResolutionOutput", "TrafficView",
           "auto_centre", "climb_rate_mps", "clip_goal", "in_domain", "load_policy",
           "mirror_config", "off_goal", "resolve_policy_source"]

#: The policy flown when the user names none.
DEFAULT_POLICY = "mvp"
#: The repository root (relative checkpoint paths are also looked up there).
REPO_ROOT = Path(__file__).resolve().parents[2]
#: Slack of the envelope test: an aircraft held at the envelope's edge stays in the domain.
_ALT_SLACK_M = 1.0
_SPEED_SLACK_MPS = 0.5
#: A mirror step "flies" at most this much longer than the decision step before the mirror
#: restarts (BlueSky paused, RESO switched away and back, a jump of the clock).
_MAX_GAP_FACTOR = 1.5
_COL = {name: k for k, name in enumerate(SPAWN_FIELDS)}


@dataclass
class TrafficView:
    """BlueSky's traffic at one instant, one entry per BlueSky aircraft, ``[N]`` each (SI units,
    degrees): ``ids`` its callsigns; the state (``lat_deg``, ``lon_deg``, ``alt_m``,
    ``hdg_deg``, ``tas_mps``, ``vs_mps``) and the autopilot's targets (``goal_alt_m``,
    ``goal_tas_mps``, ``goal_hdg_deg``, ``goal_vs_mps``)."""

    ids: list[str]
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    hdg_deg: np.ndarray
    tas_mps: np.ndarray
    vs_mps: np.ndarray
    goal_alt_m: np.ndarray
    goal_tas_mps: np.ndarray
    goal_hdg_deg: np.ndarray
    goal_vs_mps: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.ids)
        for name in ("lat_deg", "lon_deg", "alt_m", "hdg_deg", "tas_mps", "vs_mps", "goal_alt_m",
                     "goal_tas_mps", "goal_hdg_deg", "goal_vs_mps"):
            value = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if value.shape != (n,):
                raise ValueError(f"TrafficView.{name} must have {n} entries, got {value.shape}")
            setattr(self, name, value)


@dataclass
class ResolutionOutput:
    """What the policy commands, one entry per aircraft of the :class:`TrafficView`, ``[N]``
    each: ``active`` whether the policy holds it (BlueSky's ``cr.active``), and the track
    (deg), true airspeed (m/s), altitude (m) and vertical speed (m/s) to fly while held (the
    autopilot's targets where not held); ``mirrored``: the aircraft the policy sees."""

    active: np.ndarray
    trk_deg: np.ndarray
    tas_mps: np.ndarray
    alt_m: np.ndarray
    vs_mps: np.ndarray
    mirrored: np.ndarray


# --------------------------------------------------------------------------- translation
def in_domain(x_m, y_m, alt_m, tas_mps, air: AirspaceConfig) -> np.ndarray:
    """``[N]`` bool: inside the sector circle (horizontal distance from the centre ≤ radius,
    the complement of the core's exit test) and inside the altitude and speed envelope."""
    x, y = np.asarray(x_m, float), np.asarray(y_m, float)
    z, v = np.asarray(alt_m, float), np.asarray(tas_mps, float)
    return ((np.hypot(x, y) <= air.radius_m)
            & (z >= air.alt_min_m - _ALT_SLACK_M) & (z <= air.alt_max_m + _ALT_SLACK_M)
            & (v >= air.speed_min_mps - _SPEED_SLACK_MPS)
            & (v <= air.speed_max_mps + _SPEED_SLACK_MPS))


def clip_goal(alt_m, tas_mps, hdg_deg, air: AirspaceConfig
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The autopilot's targets as the policy's goal: altitude and speed clipped to the envelope,
    heading in [0, 360)."""
    return (np.clip(np.asarray(alt_m, float), air.alt_min_m, air.alt_max_m),
            np.clip(np.asarray(tas_mps, float), air.speed_min_mps, air.speed_max_mps),
            np.mod(np.asarray(hdg_deg, float), 360.0))


def off_goal(alt_cmd_m, spd_cmd_mps, hdg_cmd_deg, goal_alt_m, goal_tas_mps, goal_hdg_deg,
             air: AirspaceConfig) -> np.ndarray:
    """``[N]`` bool: a command differs from its goal by more than the core's goal tolerance
    (altitude, speed, wrapped heading), i.e. the policy holds the aircraft."""
    d_alt = np.abs(np.asarray(alt_cmd_m, float) - goal_alt_m)
    d_spd = np.abs(np.asarray(spd_cmd_mps, float) - goal_tas_mps)
    d_hdg = np.abs(wrap_deg_180(np.asarray(hdg_cmd_deg, float) - goal_hdg_deg))
    return ((d_alt >= air.goal_alt_tol_m) | (d_spd >= air.goal_speed_tol_mps)
            | (d_hdg >= air.goal_heading_tol_deg))


def climb_rate_mps(tas_mps, air: AirspaceConfig) -> np.ndarray:
    """The project's climb/descent rate, ``speed · sin(max flight-path angle)`` (≈ 30 m/s at
    230 m/s): the vertical speed asked of BlueSky for a held altitude change."""
    return np.asarray(tas_mps, float) * math.sin(math.radians(air.max_flight_path_angle_deg))


def auto_centre(lat_deg, lon_deg) -> GeoReference:
    """The default sector centre: the mean latitude and the circular mean longitude of the
    aircraft (so a sector across the antimeridian stays whole)."""
    lat = np.asarray(lat_deg, float)
    lon = np.radians(np.asarray(lon_deg, float))
    if lat.size == 0:
        raise ValueError("auto_centre needs at least one aircraft")
    mean_lon = math.degrees(math.atan2(np.sin(lon).mean(), np.cos(lon).mean()))
    return GeoReference(float(np.clip(lat.mean(), -80.0, 80.0)), mean_lon)


def resolve_policy_source(source: str) -> str:
    """A baseline name as given; a checkpoint path as given when it exists, else relative to
    the repository root when it exists there (so ``results/...`` works from any directory)."""
    from marl_atc.baselines import BASELINES

    source = str(source).strip()
    if source in BASELINES or source.startswith("hybrid:"):
        return source
    if not Path(source).exists() and not Path(source).is_absolute() \
            and (REPO_ROOT / source).exists():
        return str(REPO_ROOT / source)
    return source


def load_policy(source: str):
    """The marl_atc policy ``source`` names (a baseline name such as ``mvp`` or
    ``mvp_goalhold_inside``, a checkpoint ``.pt``, ``hybrid:<either>``; ``make_policy``).

    Raises ``ValueError`` (unknown name, corrupt checkpoint), ``FileNotFoundError`` (missing
    checkpoint) or ``ImportError``."""
    from marl_atc.baselines import make_policy

    key = resolve_policy_source(source)
    if key.endswith(".pt") and not os.path.exists(key):
        raise FileNotFoundError(f"checkpoint not found: {source}")
    return make_policy(key)


def mirror_config() -> SimConfig:
    """The mirror's config: the evaluation's airspace (sector, envelope, separation volumes,
    decision step), no traffic of its own (aircraft are queued from BlueSky), no step limit
    that a session reaches (about 30 years of 5 s steps)."""
    return SimConfig(traffic=TrafficConfig(mode="poisson", density=0.0, duration_s=1e9))


# --------------------------------------------------------------------------- the mirror
class _ReadBack:
    """The external flight of one mirror step: BlueSky has already flown it; the end state of
    each mirrored aircraft is its entry of the view (an :class:`~marl_atc.sim.external.
    ExternalFlight`)."""

    def __init__(self, index_of: dict[int, int], x_m, y_m, view: TrafficView, far_m: float):
        self.index_of, self.x_m, self.y_m, self.view, self.far_m = index_of, x_m, y_m, view, far_m

    def fly(self, sim, actions: np.ndarray, acting: np.ndarray) -> FlownStep:
        """The mirror's ``[1, M]`` end state: BlueSky's for the aircraft still in the domain,
        a point outside the sector (so the core's exit rule removes it) for the others."""
        out = {name: np.zeros(acting.shape) for name in ("x_m", "y_m", "z_m", "heading_deg",
                                                          "speed_mps", "vz_mps")}
        v = self.view
        for slot in np.flatnonzero(acting[0]):
            k = self.index_of.get(int(sim.agent_id[0, slot]))
            if k is None:             # deleted in BlueSky or out of the domain: exits here
                out["x_m"][0, slot] = self.far_m
                out["z_m"][0, slot] = sim.z_m[0, slot]
                out["heading_deg"][0, slot] = sim.heading_deg[0, slot]
                out["speed_mps"][0, slot] = sim.speed_mps[0, slot]
                continue
            for name, value in (("x_m", self.x_m[k]), ("y_m", self.y_m[k]), ("z_m", v.alt_m[k]),
                                ("heading_deg", v.hdg_deg[k]), ("speed_mps", v.tas_mps[k]),
                                ("vz_mps", v.vs_mps[k])):
                out[name][0, slot] = value
        return FlownStep(**out)


class PolicyMirror:
    """One marl_atc policy controlling BlueSky's traffic through a mirror of the project's
    core (module docstring).

    ``policy``: any marl_atc policy (``policy.act(sim)``); ``centre``: the sector centre (None:
    :func:`auto_centre` of the traffic at the first decision that has any); ``name``: how the
    plugin reports it.  Call :meth:`decide` once per decision step (5 s of BlueSky time) with
    BlueSky's clock; a gap of more than 1.5 steps restarts the mirror.
    """

    def __init__(self, policy, centre: GeoReference | None = None, name: str = "",
                 config: SimConfig | None = None):
        self.policy = policy
        self.name = name or getattr(policy, "name", "policy")
        self.fixed_centre = centre
        self.config = config if config is not None else mirror_config()
        self.air = self.config.airspace
        self.restart()

    @property
    def decision_dt_s(self) -> float:
        """The decision step (5 s)."""
        return self.air.decision_dt_s

    def restart(self) -> None:
        """Forget the traffic: the next :meth:`decide` starts a fresh mirror (and, without a
        fixed centre, picks the centre again)."""
        self.centre = self.fixed_centre
        self.sim: BatchedAirspace | None = None
        self.last_t_s: float | None = None
        self._id_of: dict[str, int] = {}                 # callsign -> mirror agent id
        self._speed_cmd_mps: dict[int, float] = {}       # mirror agent id -> TAS command
        self._held: dict[int, bool] = {}                 # mirror agent id -> held last step
        self._actions: np.ndarray | None = None          # [1, M] the last decision's actions

    def _fresh_sim(self) -> BatchedAirspace:
        sim = BatchedAirspace(self.config, 1)
        sim.reset(seeds=[0])
        self.policy.reset(sim, [0])
        self._id_of, self._speed_cmd_mps, self._held = {}, {}, {}
        self._actions = None
        return sim

    def due(self, now_s: float) -> bool:
        """Whether a decision is due at BlueSky time ``now_s`` (one decision step after the
        last, within a millisecond; always for the first)."""
        return self.last_t_s is None or now_s >= self.last_t_s + self.decision_dt_s - 1e-3

    def decide(self, view: TrafficView, now_s: float,
               resooff: np.ndarray | None = None) -> ResolutionOutput:
        """One decision step at BlueSky time ``now_s`` (module docstring, steps 1–4).
        ``resooff``: ``[N]`` bool, aircraft the policy may see but never command (BlueSky's
        ``RESOOFF``)."""
        n = len(view.ids)
        gap = None if self.last_t_s is None else now_s - self.last_t_s
        if gap is not None and not (0.0 < gap <= _MAX_GAP_FACTOR * self.decision_dt_s):
            self.restart()
        self.last_t_s = float(now_s)
        if self.centre is None:
            if n == 0:
                return _idle(view)
            self.centre = auto_centre(view.lat_deg, view.lon_deg)
        if self.sim is None or self.sim.done[0]:
            self.sim = self._fresh_sim()
        air = self.air
        x, y = self.centre.to_xy(view.lat_deg, view.lon_deg)
        ok = in_domain(x, y, view.alt_m, view.tas_mps, air)
        goal_alt, goal_tas, goal_hdg = clip_goal(view.goal_alt_m, view.goal_tas_mps,
                                                 view.goal_hdg_deg, air)
        self._step(view, x, y, ok, goal_alt, goal_tas, goal_hdg)
        return self._act(view, goal_alt, goal_tas, goal_hdg, resooff)

    # ------------------------------------------------------------------ steps 1-2
    def _step(self, view: TrafficView, x, y, ok, goal_alt, goal_tas, goal_hdg) -> None:
        """Fly the mirror's step from BlueSky's state, queueing the newcomers."""
        sim = self.sim
        dt = self.decision_dt_s
        index = {a: k for k, a in enumerate(view.ids)}
        # drop callsigns whose aircraft left the mirror at an earlier step
        alive = set(sim.agent_id[0, sim.present[0]].tolist())
        self._id_of = {c: a for c, a in self._id_of.items() if a in alive}
        new = [k for k in np.flatnonzero(ok) if view.ids[k] not in self._id_of]
        first = int(sim.n_spawned[0])
        rows = np.zeros((len(new), len(SPAWN_FIELDS)))
        if new:
            new = np.asarray(new)
            rows[:, _COL["t_s"]] = (int(sim.step_count[0]) + 1) * dt
            for col, value in (("x_m", x), ("y_m", y), ("z_m", view.alt_m),
                               ("heading_deg", view.hdg_deg), ("speed_mps", view.tas_mps),
                               ("desired_alt_m", goal_alt), ("desired_speed_mps", goal_tas),
                               ("desired_heading_deg", goal_hdg)):
                rows[:, _COL[col]] = np.asarray(value)[new]
            # each aircraft is its own "pair" (the id only groups the metrics' pairs)
            rows[:, _COL["pair"]] = first + np.arange(len(new))
            for j, k in enumerate(new):
                self._id_of[view.ids[k]] = first + j
        sim.state.queues[0] = SpawnQueue(rows)
        sync_queue(sim.state, 0, dt)
        flown = {a: index[c] for c, a in self._id_of.items() if c in index and ok[index[c]]}
        actions = self._actions if self._actions is not None and \
            self._actions.shape == (1, sim.n_slots) else np.zeros((1, sim.n_slots), np.int64)
        far = 10.0 * self.air.radius_m
        sim.step(actions, flight=_ReadBack(flown, x, y, view, far))
        if sim.n_spawned[0] != first + len(new):
            raise RuntimeError("the mirror did not spawn every queued aircraft")

    # ------------------------------------------------------------------ steps 3-4
    def _act(self, view: TrafficView, goal_alt, goal_tas, goal_hdg,
             resooff: np.ndarray | None) -> ResolutionOutput:
        """Goals in, the policy's actions, the commands out."""
        sim, air = self.sim, self.air
        out = _idle(view)
        slots = np.flatnonzero(sim.present[0])
        if slots.size == 0:
            self._actions = np.zeros((1, sim.n_slots), np.int64)
            return out
        index = {a: k for k, a in enumerate(view.ids)}
        agent = {a: c for c, a in self._id_of.items()}
        ids = sim.agent_id[0, slots]
        k = np.array([index[agent[int(a)]] for a in ids], np.int64)
        st = sim.state
        st.desired_alt_m[0, slots] = goal_alt[k]
        st.desired_speed_mps[0, slots] = goal_tas[k]
        st.desired_heading_deg[0, slots] = goal_hdg[k]
        held = np.array([self._held.get(int(a), False) for a in ids])
        spd_cmd = np.array([self._speed_cmd_mps.get(int(a), np.nan) for a in ids])
        # released aircraft fly their autopilot: their commands are its targets
        free = ~held
        st.alt_cmd_m[0, slots[free]] = goal_alt[k[free]]
        st.heading_cmd_deg[0, slots[free]] = goal_hdg[k[free]]
        spd_cmd[free] = goal_tas[k[free]]
        actions = np.asarray(self.policy.act(sim, None), np.int64).copy()
        actions[~sim.controllable] = 0           # the core ignores them: so does the output
        if resooff is not None:
            actions[0, slots[np.asarray(resooff, bool)[k]]] = 0
        alt, spd, hdg = apply_valid_actions(actions[0, slots], sim.alt_cmd_m[0, slots], spd_cmd,
                                            sim.heading_cmd_deg[0, slots], air)
        hold = off_goal(alt, spd, hdg, goal_alt[k], goal_tas[k], goal_hdg[k], air)
        self._actions = actions
        self._speed_cmd_mps = {int(a): float(s) for a, s in zip(ids, spd, strict=True)}
        self._held = {int(a): bool(h) for a, h in zip(ids, hold, strict=True)}
        out.mirrored[k] = True
        out.active[k] = hold
        out.trk_deg[k[hold]] = hdg[hold]
        out.tas_mps[k[hold]] = spd[hold]
        out.alt_m[k[hold]] = alt[hold]
        out.vs_mps[k[hold]] = climb_rate_mps(view.tas_mps[k[hold]], air)
        return out

    def status(self) -> str:
        """One line: the policy, the centre, the aircraft mirrored and held."""
        centre = "auto" if self.centre is None else \
            f"{self.centre.lat_deg:.4f},{self.centre.lon_deg:.4f}"
        n = 0 if self.sim is None else int(self.sim.present[0].sum())
        held = sum(self._held.values())
        return (f"MARLATC policy {self.name}, sector centre {centre} (radius "
                f"{self.air.radius_m / 1000:.0f} km), {n} aircraft mirrored, {held} held")


def _idle(view: TrafficView) -> ResolutionOutput:
    """Nobody held: every entry is the autopilot's target."""
    n = len(view.ids)
    return ResolutionOutput(np.zeros(n, bool), view.goal_hdg_deg.copy(), view.goal_tas_mps.copy(),
                            view.goal_alt_m.copy(), view.goal_vs_mps.copy(), np.zeros(n, bool))
