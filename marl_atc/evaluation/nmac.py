"""Near mid-air collisions (NMAC): entries of aircraft pairs into the NMAC volume.

**The volume** is the standard one of airborne collision avoidance (ACAS/TCAS safety studies,
EUROCONTROL and FAA): horizontal separation below 500 ft (:data:`NMAC_RADIUS_M` = 152.4 m)
*and* vertical separation below 100 ft (:data:`NMAC_HALF_HEIGHT_M` = 30.48 m), a flat
cylinder around each aircraft.  It is not the simulator's crash volume
(``AirspaceConfig.crash_distance_m``: a 3-D distance below 100 m, a sphere): the cylinder
reaches further horizontally (152.4 m against 100 m) and less far vertically (30.48 m against
100 m), so a pass 120 m apart at one altitude is an NMAC but no crash, and a crash with 50 m of
vertical separation is no NMAC.  The crashes are counted on their own (``crashes``).

**An NMAC event** is one entry of a pair into the volume: the pair is inside during a 0.1 s
segment of the flown relative track (:mod:`.flown_track`; the relative motion within a segment
is taken as straight, as the crash check does) and was not during the segment before, or an
aircraft enters the airspace inside another's volume.  A pair that stays inside over several
steps counts once; leaving and entering again counts again.  :class:`NmacLog` keeps them;
``nmac_per_h`` (:mod:`.metrics`) is their number per simulated hour.
"""

from __future__ import annotations

import numpy as np

from marl_atc.sim.config import AirspaceConfig

__all__ = ["NMAC_EVENT_DTYPE", "NMAC_HALF_HEIGHT_M", "NMAC_RADIUS_M", "NmacLog", "inside_nmac",
           "nmac_reach_inside_c2", "segments_enter"]

#: Horizontal radius of the NMAC volume: 500 ft.
NMAC_RADIUS_M = 500 * 0.3048
#: Vertical half-height of the NMAC volume: 100 ft.
NMAC_HALF_HEIGHT_M = 100 * 0.3048

#: One NMAC event: the pair (``agent_id``, i's slot below j's) and the instant it entered.
NMAC_EVENT_DTYPE = np.dtype([("agent_i", np.int64), ("agent_j", np.int64),
                             ("time_s", np.float64)])


def inside_nmac(rel_m: np.ndarray, radius_m: float = NMAC_RADIUS_M,
                half_height_m: float = NMAC_HALF_HEIGHT_M) -> np.ndarray:
    """``[...]`` bool: the relative positions ``rel_m`` ``[..., 3]`` (x, y, z; m) lie strictly
    inside the volume (horizontal distance < radius and |dz| < half-height)."""
    rel_m = np.asarray(rel_m, float)
    return (np.hypot(rel_m[..., 0], rel_m[..., 1]) < radius_m) & \
        (np.abs(rel_m[..., 2]) < half_height_m)


def _interval_linear(a: np.ndarray, d: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Open interval of τ where ``|a + τ·d| < h`` (``(+inf, −inf)`` when empty)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-h - a) / d, (h - a) / d
    still = d == 0
    inside = np.abs(a) < h
    lo = np.where(still, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    hi = np.where(still, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return lo, hi


def _interval_disc(ax: np.ndarray, ay: np.ndarray, dx: np.ndarray, dy: np.ndarray, r: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Open interval of τ where ``|(ax, ay) + τ·(dx, dy)| < r`` (``(+inf, −inf)`` when
    empty): the roots of ``A·τ² + 2·B·τ + C = 0``."""
    a2 = dx * dx + dy * dy
    b = ax * dx + ay * dy
    c = ax * ax + ay * ay - r * r
    disc = b * b - a2 * c
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt(np.maximum(disc, 0.0))
        t1, t2 = (-b - root) / a2, (-b + root) / a2
    still = a2 == 0
    lo = np.where(still, np.where(c < 0, -np.inf, np.inf), np.where(disc > 0, t1, np.inf))
    hi = np.where(still, np.where(c < 0, np.inf, -np.inf), np.where(disc > 0, t2, -np.inf))
    return lo, hi


def segments_enter(rel_m: np.ndarray, radius_m: float = NMAC_RADIUS_M,
                   half_height_m: float = NMAC_HALF_HEIGHT_M) -> tuple[np.ndarray, np.ndarray]:
    """Which straight segments between consecutive samples of relative tracks touch the
    volume's interior, and where.

    Args:
        rel_m: ``[K, T, 3]`` relative positions (m) of K pairs at T instants.

    Returns:
        ``(hit, tau)``, each ``[K, T − 1]``: whether the segment from sample t to t + 1
        passes strictly inside, and the segment fraction in [0, 1] where it first is (NaN
        where not).  Exact for the straight segment (a quadratic and a linear inequality).
    """
    rel_m = np.asarray(rel_m, float)
    if rel_m.ndim != 3 or rel_m.shape[2] != 3:
        raise ValueError(f"segments_enter needs [K, T, 3] relative positions, got shape "
                         f"{rel_m.shape}")
    a = rel_m[:, :-1]
    d = rel_m[:, 1:] - a
    zlo, zhi = _interval_linear(a[..., 2], d[..., 2], half_height_m)
    hlo, hhi = _interval_disc(a[..., 0], a[..., 1], d[..., 0], d[..., 1], radius_m)
    lo = np.maximum(np.maximum(zlo, hlo), 0.0)
    hi = np.minimum(np.minimum(zhi, hhi), 1.0)
    hit = lo < hi
    return hit, np.where(hit, lo, np.nan)


def nmac_reach_inside_c2(air: AirspaceConfig) -> bool:
    """Whether every pair that can touch the NMAC volume within a step is inside C2 at the
    step's start (horizontally 152.4 m + 2·v_max·dt < R_C2, vertically 30.48 m +
    2·v_max·sin(fpa)·dt < H_C2): true for the docs/model.md airspace (2.65 km and 357 m
    against 10 km and 600 m), so the C2 pairs are the only candidates to look at."""
    dt, v = air.decision_dt_s, air.speed_max_mps
    vz = v * np.sin(np.radians(air.max_flight_path_angle_deg))
    return bool(NMAC_RADIUS_M + 2 * v * dt < air.c2_radius_m
                and NMAC_HALF_HEIGHT_M + 2 * vz * dt < air.c2_half_height_m)


class NmacLog:
    """The NMAC events of ``n_airspaces`` airspaces, as they happen (module docstring).

    Per update, :meth:`flown` takes the relative tracks of the pairs that may have touched the
    volume during the step, :meth:`arrived` the pairs of aircraft that just entered the
    airspace, then :meth:`commit` ends the update.  The slot pairs inside the volume at the end
    of the previous update are kept (a short list) to tell an entry from a stay.
    """

    def __init__(self, n_airspaces: int) -> None:
        self._inside = np.zeros((3, 0), np.int64)         # (b, i, j) of the previous update
        self._next: list[np.ndarray] = []
        self._events: list[list[np.ndarray]] = [[] for _ in range(n_airspaces)]

    def _was_inside(self, b: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        if self._inside.shape[1] == 0:
            return np.zeros(b.size, bool)
        m = int(max(self._inside[1:].max(initial=0), i.max(initial=0), j.max(initial=0))) + 1
        keys = (self._inside[0] * m + self._inside[1]) * m + self._inside[2]
        return np.isin((b * m + i) * m + j, keys)

    def _note(self, b: np.ndarray, ids_i: np.ndarray, ids_j: np.ndarray,
              time_s: np.ndarray) -> None:
        ev = np.zeros(b.size, NMAC_EVENT_DTYPE)
        ev["agent_i"], ev["agent_j"], ev["time_s"] = ids_i, ids_j, time_s
        for bb in np.unique(b):
            self._events[int(bb)].append(ev[b == bb])

    def flown(self, b: np.ndarray, i: np.ndarray, j: np.ndarray, ids_i: np.ndarray,
              ids_j: np.ndarray, rel_m: np.ndarray, t0_s: np.ndarray, times_s: np.ndarray,
              stay: np.ndarray) -> None:
        """The slot pairs ``(b, i, j)`` ``[K]`` (aircraft ``ids_i``, ``ids_j``) flew the
        relative track ``rel_m`` ``[K, T, 3]`` at the instants ``t0_s [K, None] + times_s
        [T]``; ``stay`` ``[K]``: both are still present after it (only those can be inside
        at the next update)."""
        if b.size == 0:
            return
        hit, tau = segments_enter(rel_m)
        before = np.concatenate([self._was_inside(b, i, j)[:, None], hit[:, :-1]], axis=1)
        enter = hit & ~before
        if enter.any():
            k, s = np.nonzero(enter)
            t = t0_s[k] + times_s[s] + tau[k, s] * (times_s[s + 1] - times_s[s])
            self._note(b[k], ids_i[k], ids_j[k], t)
        last = hit[:, -1] & stay
        self._next.append(np.stack([b[last], i[last], j[last]]))

    def arrived(self, b: np.ndarray, i: np.ndarray, j: np.ndarray, ids_i: np.ndarray,
                ids_j: np.ndarray, rel_m: np.ndarray, now_s: np.ndarray) -> None:
        """Pairs ``(b, i, j)`` ``[K]`` with an aircraft that just entered the airspace, at
        relative positions ``rel_m`` ``[K, 3]``: those inside the volume enter it now."""
        if b.size == 0:
            return
        ins = inside_nmac(rel_m)
        if ins.any():
            self._note(b[ins], ids_i[ins], ids_j[ins], now_s[ins])
            self._next.append(np.stack([b[ins], i[ins], j[ins]]))

    def commit(self) -> None:
        """End the update: the pairs found inside now are those of this update."""
        self._inside = np.concatenate([np.zeros((3, 0), np.int64), *self._next], axis=1)
        self._next = []

    def events(self, b: int) -> np.ndarray:
        """``NMAC_EVENT_DTYPE`` array of airspace ``b``'s NMAC events, by time."""
        parts = self._events[b]
        ev = np.concatenate(parts) if parts else np.zeros(0, NMAC_EVENT_DTYPE)
        return ev[np.lexsort((ev["agent_j"], ev["agent_i"], ev["time_s"]))]
