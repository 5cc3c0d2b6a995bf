"""The BlueSky side of the plugin: the ``MARLATC`` conflict-resolution method and stack command.

Imported by the plugin file BlueSky loads (:mod:`.marlatc`, ``PLUGIN LOAD MARLATC``) once
BlueSky is initialised; :func:`register` defines

* ``RESO MARLATC``: the resolution method (a subclass of BlueSky's ``ConflictResolution``).
  Every decision step (5 s of simulated time, checked at BlueSky's ASAS interval) it copies
  the traffic arrays into a :class:`~.mirror.TrafficView`, lets the selected policy decide
  (:class:`~.mirror.PolicyMirror`) and writes the outcome into BlueSky's resolution arrays
  (``active``, ``trk``, ``tas``, ``alt``, ``vs``), which BlueSky's pilot logic follows for the
  aircraft the policy holds.  It needs no conflict detection (``ASAS ON`` or not): the policy
  sees all traffic in its domain, as in the project's simulator.
* ``MARLATC [POLICY name-or-checkpoint | CENTER lat,lon | CENTER AUTO | RESTART]``: chooses the
  policy (any name of ``marl_atc.baselines.make_policy`` or a checkpoint path, relative paths
  also from the repository root; default ``mvp``), the sector centre, or forgets the traffic;
  without arguments it reports the state.  Bad input (an unknown policy, a missing checkpoint)
  is answered in BlueSky's stack echo and changes nothing.

The translation itself (state in, commands out) lives in :mod:`.mirror`, which does not import
BlueSky and is unit-tested on its own.
"""

# No ``from __future__ import annotations``: BlueSky reads the stack command's annotations as
# objects (``str``: one argument, case kept).
import traceback

import bluesky as bs
import numpy as np
from bluesky import stack
from bluesky.traffic.asas import ConflictResolution

from marl_atc.evaluation.bluesky_export import GeoReference

from .mirror import DEFAULT_POLICY, PolicyMirror, TrafficView, load_policy

__all__ = ["MARLATC", "register", "traffic_view"]


class _Control:
    """The plugin's settings and its one mirror (BlueSky runs one simulation per process)."""

    def __init__(self) -> None:
        self.source = DEFAULT_POLICY
        self.centre: GeoReference | None = None
        self.mirror: PolicyMirror | None = None

    def get_mirror(self) -> PolicyMirror:
        """The mirror of the selected policy (the default one is built on first use)."""
        if self.mirror is None:
            self.mirror = PolicyMirror(load_policy(self.source), self.centre, name=self.source)
        return self.mirror

    def restart(self) -> None:
        """Forget the traffic (a simulation reset, a new centre)."""
        if self.mirror is not None:
            self.mirror.fixed_centre = self.centre
            self.mirror.restart()


_CONTROL = _Control()


def traffic_view(traf) -> TrafficView:
    """BlueSky's traffic (``bs.traf``) as a :class:`~.mirror.TrafficView` (copies): the state
    and the autopilot's targets (``ap.alt``, ``ap.tas``, ``ap.trk``, ``ap.vs``)."""
    ap = traf.ap
    return TrafficView(ids=list(traf.id), lat_deg=np.array(traf.lat), lon_deg=np.array(traf.lon),
                       alt_m=np.array(traf.alt), hdg_deg=np.array(traf.hdg),
                       tas_mps=np.array(traf.tas), vs_mps=np.array(traf.vs),
                       goal_alt_m=np.array(ap.alt), goal_tas_mps=np.array(ap.tas),
                       goal_hdg_deg=np.array(ap.trk), goal_vs_mps=np.array(ap.vs))


class MARLATC(ConflictResolution):
    """A marl_atc policy as BlueSky conflict resolution (module docstring)."""

    def update(self, conf, ownship, intruder):
        """At each decision step: the policy's commands for the aircraft it holds; every other
        aircraft follows its autopilot.  A failure switches the method off with an echo."""
        if ownship.ntraf == 0:
            return
        try:
            mirror = _CONTROL.get_mirror()
            now_s = float(bs.sim.simt)
            if not mirror.due(now_s):
                return
            out = mirror.decide(traffic_view(ownship), now_s, np.array(self.resooffac, bool))
        except Exception as err:          # a policy failure must not stop the simulation
            traceback.print_exc()
            self.active[:] = False
            ConflictResolution.select()
            stack.echo(f"MARLATC failed and was switched off (RESO OFF): {err}")
            return
        self.active[:] = out.active
        self.trk[:] = out.trk_deg
        self.tas[:] = out.tas_mps
        self.alt[:] = out.alt_m
        self.vs[:] = out.vs_mps

    def resumenav(self, conf, ownship, intruder):
        """Nothing: the policy itself releases the aircraft it no longer holds."""

    def reset(self):
        """A simulation reset: also forget the mirrored traffic."""
        super().reset()
        _CONTROL.restart()


def _policy(source: str) -> tuple[bool, str]:
    if not source:
        return False, "MARLATC POLICY needs a policy name (e.g. mvp) or a checkpoint path"
    try:
        policy = load_policy(source)
    except (ValueError, FileNotFoundError, ImportError, OSError) as err:
        return False, f"MARLATC POLICY {source}: {err}"
    _CONTROL.source = source
    _CONTROL.mirror = PolicyMirror(policy, _CONTROL.centre, name=source)
    return True, f"MARLATC policy set to {source} ({getattr(policy, 'name', '?')})"


def _centre(args: tuple[str, ...]) -> tuple[bool, str]:
    if len(args) == 1 and args[0].upper() == "AUTO":
        _CONTROL.centre = None
    else:
        try:
            lat, lon = (float(a) for a in args)
            _CONTROL.centre = GeoReference(lat, lon)
        except ValueError as err:
            return False, f"MARLATC CENTER lat,lon (or AUTO): {err}"
    _CONTROL.restart()
    where = "auto (mean position of the traffic)" if _CONTROL.centre is None else \
        f"{_CONTROL.centre.lat_deg},{_CONTROL.centre.lon_deg}"
    return True, f"MARLATC sector centre: {where}"


def marlatc(what: str = "", *args):
    """MARLATC [POLICY name-or-checkpoint | CENTER lat,lon | CENTER AUTO | RESTART]

    The marl_atc policy flown by RESO MARLATC (default mvp), its sector centre, or a restart
    of its traffic picture; without arguments, its state."""
    what = what.upper()
    if not what:
        selected = ConflictResolution.selected().__name__.upper()
        mirror = _CONTROL.mirror
        text = mirror.status() if mirror is not None else \
            f"MARLATC policy {_CONTROL.source} (not started)"
        return True, f"{text}; RESO is {'OFF' if selected == 'CONFLICTRESOLUTION' else selected}"
    if what == "POLICY":
        return _policy(args[0] if args else "")
    if what in ("CENTER", "CENTRE"):
        return _centre(args)
    if what == "RESTART":
        _CONTROL.restart()
        return True, "MARLATC traffic picture restarted"
    return False, f"MARLATC: unknown option {what!r} (POLICY, CENTER or RESTART)"


def register() -> None:
    """Make ``RESO MARLATC`` and the ``MARLATC`` command known to BlueSky (the class is defined
    at import; the command is added here, once)."""
    stack.command(marlatc, name="MARLATC")
