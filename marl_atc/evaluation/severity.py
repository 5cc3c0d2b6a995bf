"""Severity of losses of separation: the minimum separation each one reached.

**A loss of separation (LoS) event** is what the core counts (``n_conflicts``, ``los_events``;
:mod:`marl_atc.sim.pairs`): a pair of aircraft inside each other's C2 (horizontal distance
< ``c2_radius_m`` and |dz| < ``c2_half_height_m``) at a decision instant and not at the one
before (or just entered the airspace).  It lasts until the first decision instant at which the
pair is out of C2 again or one of the two has left the airspace.

**Its severity** is the closest the pair came while inside C2, over the flown track between the
decision instant before the onset and the one that ends the event, sampled every 0.1 s
(:mod:`.flown_track`; the decision instants themselves are the core's states):

* ``min_sep_m``: the smallest horizontal distance (m) at a sample inside C2;
* ``min_sep_norm``: the smallest normalised separation ``max(d_h / R_C2, |dz| / H_C2)`` at a
  sample inside C2 (below 1; 0 would be a collision course hit dead centre).  It is the
  reward's nearest-C2 norm, and it is small only when the pair is close both horizontally and
  vertically, which a horizontal distance alone is not (a pair passing 550 m above another has
  ``min_sep_m`` near 0 and ``min_sep_norm`` near 0.92).

Events still open when the run ends have ``end_s`` NaN and the minimum reached until then.
:class:`SeverityLog` keeps them while a run is flown (:mod:`.separation`).
"""

from __future__ import annotations

import numpy as np

from marl_atc.sim.config import AirspaceConfig

__all__ = ["LOS_SEVERITY_DTYPE", "SeverityLog", "inside_c2", "separation_norm"]

#: One LoS event: the pair (``agent_id``, i's slot below j's), the decision instant it began,
#: the decision instant it ended (NaN: still open at the end of the run) and its severity.
LOS_SEVERITY_DTYPE = np.dtype([("agent_i", np.int64), ("agent_j", np.int64),
                               ("onset_s", np.float64), ("end_s", np.float64),
                               ("min_sep_m", np.float64), ("min_sep_norm", np.float64)])


def separation_norm(hd_m: np.ndarray, dz_abs_m: np.ndarray, air: AirspaceConfig) -> np.ndarray:
    """``max(d_h / R_C2, |dz| / H_C2)`` of horizontal distances ``hd_m`` and absolute altitude
    differences ``dz_abs_m`` (same shape)."""
    return np.maximum(hd_m / air.c2_radius_m, dz_abs_m / air.c2_half_height_m)


def inside_c2(hd_m: np.ndarray, dz_abs_m: np.ndarray, air: AirspaceConfig) -> np.ndarray:
    """Whether each pair geometry is inside C2, by the core's test (``d_h < R`` and
    ``|dz| < H``, so a decision instant's verdict is the core's)."""
    return (hd_m < air.c2_radius_m) & (dz_abs_m < air.c2_half_height_m)


#: An open event: its slot pair (``b``, ``i < j``) and what :data:`LOS_SEVERITY_DTYPE` records.
_OPEN_DTYPE = np.dtype([("b", np.int64), ("i", np.int64), ("j", np.int64),
                        *((name, LOS_SEVERITY_DTYPE[name]) for name in LOS_SEVERITY_DTYPE.names)])


class SeverityLog:
    """The LoS events of ``n_airspaces`` airspaces with their running minima (module
    docstring).  The open events (one at most per slot pair, i < j) are kept as a short
    array, in the order they began: rows of :meth:`pairs`, which :meth:`fold` and
    :meth:`close` address."""

    def __init__(self, n_airspaces: int, air: AirspaceConfig) -> None:
        self.air = air
        self._open = np.zeros(0, _OPEN_DTYPE)
        self._events: list[list[np.ndarray]] = [[] for _ in range(n_airspaces)]

    def pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(b, i, j)`` ``[E]``: the slot pairs of the open events, by row."""
        return self._open["b"], self._open["i"], self._open["j"]

    def open(self, b: np.ndarray, i: np.ndarray, j: np.ndarray, ids_i: np.ndarray,
             ids_j: np.ndarray, onset_s: np.ndarray, hd_m: np.ndarray,
             dz_abs_m: np.ndarray) -> None:
        """New events of the slot pairs ``(b, i, j)`` ``[K]`` (aircraft ``ids_i``, ``ids_j``),
        beginning at ``onset_s`` ``[K]`` with the geometry ``hd_m``, ``dz_abs_m`` ``[K]`` of
        that instant (inside C2: the core said so); appended as the last rows."""
        new = np.zeros(np.size(b), _OPEN_DTYPE)
        new["b"], new["i"], new["j"] = b, i, j
        new["agent_i"], new["agent_j"], new["onset_s"] = ids_i, ids_j, onset_s
        new["end_s"] = np.nan
        new["min_sep_m"] = hd_m
        new["min_sep_norm"] = separation_norm(np.asarray(hd_m, float), np.asarray(dz_abs_m, float),
                                              self.air)
        self._open = np.concatenate([self._open, new])

    def minima(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(min_sep_m, min_sep_norm)`` ``[K]`` so far of the open events ``rows``."""
        return self._open["min_sep_m"][rows], self._open["min_sep_norm"][rows]

    def fold(self, rows: np.ndarray, hd_m: np.ndarray, dz_abs_m: np.ndarray) -> None:
        """Fold the samples ``hd_m``, ``dz_abs_m`` ``[K, T]`` of the open events ``rows``
        ``[K]`` into their minima (samples outside C2 do not count)."""
        if np.size(rows) == 0:
            return
        inside = inside_c2(hd_m, dz_abs_m, self.air)
        step_m = np.where(inside, hd_m, np.inf).min(axis=1)
        step_norm = np.where(inside, separation_norm(hd_m, dz_abs_m, self.air), np.inf).min(axis=1)
        ev = self._open
        ev["min_sep_m"][rows] = np.minimum(ev["min_sep_m"][rows], step_m)
        ev["min_sep_norm"][rows] = np.minimum(ev["min_sep_norm"][rows], step_norm)

    def close(self, rows: np.ndarray, end_s: np.ndarray) -> None:
        """End the open events ``rows`` ``[K]`` at the decision instants ``end_s`` ``[K]``."""
        rows = np.asarray(rows, np.int64)
        if rows.size == 0:
            return
        done = self._open[rows]
        done["end_s"] = end_s
        for bb in np.unique(done["b"]):
            self._events[int(bb)].append(_record(done[done["b"] == bb]))
        keep = np.ones(self._open.size, bool)
        keep[rows] = False
        self._open = self._open[keep]

    def events(self, b: int) -> np.ndarray:
        """``LOS_SEVERITY_DTYPE`` array of airspace ``b``'s events so far (the open ones with
        ``end_s`` NaN), by onset, then ``agent_i``, ``agent_j``."""
        still = _record(self._open[self._open["b"] == b])
        ev = np.concatenate([*self._events[b], still])
        return ev[np.lexsort((ev["agent_j"], ev["agent_i"], ev["onset_s"]))]


def _record(rows: np.ndarray) -> np.ndarray:
    """The ``LOS_SEVERITY_DTYPE`` fields of open-event rows."""
    out = np.zeros(rows.size, LOS_SEVERITY_DTYPE)
    for name in LOS_SEVERITY_DTYPE.names:
        out[name] = rows[name]
    return out
