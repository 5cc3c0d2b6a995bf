"""What a policy observes: :class:`ObsSpec`, the one home of the observation settings.

An observation is a function of the simulator state *and* of three settings - how many
intruders each aircraft sees, which intruder features, and the straight-line lookahead of the
CPA features.  They belong to the observer (an environment face, a trained actor), not to the
simulation: the core never reads them, and one simulator may be observed several ways at once
(an evaluation batch flies checkpoints with different settings side by side).  So they travel
together as one frozen value: the PettingZoo and TorchRL faces take ``obs=ObsSpec(...)``, a
:class:`~marl_atc.baselines.learned.LearnedPolicy` carries the spec its net was trained on, a
training config has it as ``obs`` (Hydra: ``obs.n_intruders=2``) and a checkpoint stores it as
``config["obs"]`` (``marl_atc.baselines.checkpoint.obs_spec_from_config`` also reads the older
layout).

``ObsSpec.cpa_lookahead_s`` is the observation's horizon only.  ``SimConfig.cpa_lookahead_s`` is
the core's own (the IPR metric's predicted conflicts and the predicted-separation reward terms);
both default to :data:`~marl_atc.sim.config.CPA_LOOKAHEAD_S` (300 s).

Surveillance noise (``noise_pos_m``, ``noise_alt_m``, ``noise_vel_mps``, ``dropout``; all 0 by
default) is part of what a controller sees, so it lives here and not in the simulator: the
intruders' positions and velocities as broadcast with an error (one per intruder per step, seen
alike by every receiver), an intruder missing from an aircraft's observation with probability
``dropout`` (per observer and intruder), and the K intruders chosen on that noisy picture; the
own state stays exact (:mod:`marl_atc.sim.observation`, "Surveillance noise").  A noisy spec
needs a generator to observe (``compute(sim, rng=...)``): a :class:`~marl_atc.task.Task` holds
one per airspace, seeded with the environment (``Task.seed``); a noiseless one never
constructs or draws from one, so the default observation is the truth, bit for bit.

No torch, PettingZoo or Hydra import: everything here is numpy (:mod:`.observation`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .config import CPA_LOOKAHEAD_S, INTRUDER_KINDS, AirspaceConfig
from .observation import (
    OWN_FEATURES,
    RngArg,
    SurveillanceNoise,
    draw_surveillance,
    extra_feature_names,
    intruder_feature_names,
    obs_dim,
    observation_bounds,
    observations,
)

__all__ = ["INTRUDER_KINDS", "ObsSpec"]


@dataclass(frozen=True)
class ObsSpec:
    """The observation settings of one observer (module docstring).

    Attributes:
        n_intruders: K, the intruders appended to each aircraft's 9 own features (0 = the
            paper's bare 8-tuple, normalised).
        intruder_features: the per-intruder feature set, one of ``INTRUDER_KINDS``:
            ``"basic"`` (7 each, K nearest by distance), ``"cpa"`` (10 each, ordered by threat),
            ``"cpa_goal"`` (12 each) or ``"cpa_goal_body"`` (18 each, with body-frame
            geometry); see :mod:`marl_atc.sim.observation`.
        cpa_lookahead_s: horizon of the CPA features' straight-line extrapolation, seconds
            (read by ``"cpa"``, ``"cpa_goal"`` and the summaries).
        summary: append 3 own summaries over all intruders (the smallest goal-CPA closeness,
            the smallest converging horizontal miss, the predicted-intrusion count).
        prev_action: append the one-hot of the action flown at the previous step (memory).
        exit_time: append the 2 times to the sector's boundary flying straight on with the
            current and with the desired velocity (/ ``cpa_lookahead_s``, clipped to [0, 1]).
        command: append the 3 pending-command gaps (altitude, speed and heading command minus
            the state), what a policy needs when commands take several steps (the response
            world option).
        vertical_edge: append the 2 clearances above and below, in altitude steps, to the C2
            box of an intruder horizontally inside R_C2 (pairs exactly H_C2 apart on the 100 m
            grid are one step from a loss of separation).
        noise_pos_m: σ of each horizontal position component (east, north) of every observed
            intruder, m (0 = exact; module docstring).
        noise_alt_m: σ of every observed intruder's altitude, m.
        noise_vel_mps: σ of each velocity component (east, north, up) of every observed
            intruder, m/s.
        dropout: probability that an intruder is missing from an aircraft's observation this
            step, independently per (observer, intruder) pair, in [0, 1].

    Frozen and hashable: equal specs compute equal observations, so a spec is the key under
    which several policies share one computation.  Invalid values raise ``ValueError`` naming
    the field and the value; integral and real numbers are stored as ``int`` / ``float``.
    """

    n_intruders: int = 0
    intruder_features: str = "basic"
    cpa_lookahead_s: float = CPA_LOOKAHEAD_S
    summary: bool = False
    prev_action: bool = False
    exit_time: bool = False
    command: bool = False
    vertical_edge: bool = False
    noise_pos_m: float = 0.0
    noise_alt_m: float = 0.0
    noise_vel_mps: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        for name in _OPT_IN:
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"obs.{name} must be true or false, got "
                                 f"{getattr(self, name)!r}")
            object.__setattr__(self, name, bool(getattr(self, name)))
        k = self.n_intruders
        if isinstance(k, bool) or not isinstance(k, numbers.Integral) or k < 0:
            raise ValueError(f"obs.n_intruders must be an integer >= 0, got {k!r}")
        if not isinstance(self.intruder_features, str) or \
                self.intruder_features not in INTRUDER_KINDS:
            raise ValueError(f"obs.intruder_features must be one of {INTRUDER_KINDS}, got "
                             f"{self.intruder_features!r}")
        t = self.cpa_lookahead_s
        if isinstance(t, bool) or not isinstance(t, numbers.Real) or not (math.isfinite(t)
                                                                          and t > 0):
            raise ValueError(f"obs.cpa_lookahead_s must be a positive number of seconds, got "
                             f"{t!r}")
        # Plain Python numbers, so that equal specs hash equal whatever produced them (numpy
        # scalars, 300 vs 300.0) and a stored checkpoint config holds no numpy objects.
        object.__setattr__(self, "n_intruders", int(k))
        object.__setattr__(self, "cpa_lookahead_s", float(t))
        for name in _NOISE:
            v = getattr(self, name)
            top, what = (1.0, "a probability in [0, 1]") if name == "dropout" else \
                (math.inf, "a finite standard deviation >= 0")
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or \
                    not (math.isfinite(v) and 0.0 <= v <= top):
                raise ValueError(f"obs.{name} must be {what}, got {v!r}")
            object.__setattr__(self, name, float(v))

    # ------------------------------------------------------------------ shape
    @property
    def dim(self) -> int:
        """Length of one aircraft's observation vector: ``9 + F·K`` (+ 3 summaries, + 7 for
        the previous action, + 2 exit times, + 3 pending commands, + 2 vertical clearances)."""
        return obs_dim(self.n_intruders, self.intruder_features, *self._flags)

    @property
    def _flags(self) -> tuple[bool, bool, bool, bool, bool]:
        return self.summary, self.prev_action, self.exit_time, self.command, self.vertical_edge

    @property
    def feature_names(self) -> tuple[str, ...]:
        """One name per observation column: the own features, then ``intruder<k>_<feature>``
        for k = 0 … K−1 (intruder-major, as the vector is laid out)."""
        per = intruder_feature_names(self.intruder_features)
        return OWN_FEATURES + tuple(f"intruder{k}_{name}" for k in range(self.n_intruders)
                                    for name in per) \
            + extra_feature_names(*self._flags)

    def bounds(self, airspace: AirspaceConfig) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` float32 ``[dim]`` bounds every observation lies in, for the geometry
        of ``airspace`` (:func:`marl_atc.sim.observation.observation_bounds`)."""
        return observation_bounds(airspace, self.n_intruders, self.intruder_features,
                                  *self._flags)

    @property
    def noise(self) -> SurveillanceNoise:
        """The surveillance-noise settings (``noise_pos_m``, ``noise_alt_m``, ``noise_vel_mps``,
        ``dropout``) as one value."""
        return SurveillanceNoise(self.noise_pos_m, self.noise_alt_m, self.noise_vel_mps,
                                 self.dropout)

    @property
    def noisy(self) -> bool:
        """Whether the intruders are observed with noise or dropout (any of them > 0) and there
        are intruder features or summaries to carry it, so that observing draws from a
        generator."""
        return any(self.noise) and (self.n_intruders > 0 or self.summary)

    # ------------------------------------------------------------------ values
    def compute(self, sim, departed: np.ndarray | None = None, rng: RngArg | None = None
                ) -> np.ndarray:
        """``[B, M, dim]`` float32 observations of every slot of ``sim`` (a
        :class:`~marl_atc.sim.core.BatchedAirspace`, or an object with the same state
        attributes), zeros in empty slots; geometry from ``sim.config.airspace``.
        ``departed`` (``[B, M]`` bool, optional): just-departed aircraft observed in their
        final state too (:func:`~marl_atc.sim.observation.observations`).

        ``rng``: the observation noise's generator(s) when :attr:`noisy` (required then; one
        ``np.random.Generator`` per airspace, or one for all:
        :func:`~marl_atc.sim.observation.draw_surveillance`); a noiseless spec ignores it and
        draws nothing."""
        picture = None
        if self.noisy:
            if rng is None:
                raise ValueError(f"obs has surveillance noise ({self.noise}): observing it needs "
                                 "a generator, compute(sim, rng=...) (a Task holds one per "
                                 "airspace)")
            picture = draw_surveillance(sim.present, self.noise, rng)
        return observations(sim, sim.config.airspace, self.n_intruders, self.intruder_features,
                            self.cpa_lookahead_s, departed, *self._flags, picture=picture)

    # ------------------------------------------------------------------ plain data
    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (what a checkpoint stores as ``config["obs"]``).  The
        opt-in flags (``summary``, ``prev_action``, ``exit_time``, ``command``,
        ``vertical_edge``) and noise
        settings
        (``noise_pos_m``, ``noise_alt_m``, ``noise_vel_mps``, ``dropout``) appear only when set,
        so a spec without them writes the same dict as before they existed."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name not in _OPT_IN + _NOISE or getattr(self, f.name)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ObsSpec:
        """Inverse of :meth:`to_dict`; missing keys take their defaults, unknown keys raise
        ``ValueError`` naming them."""
        if not isinstance(data, Mapping):
            raise TypeError(f"an observation spec must be a mapping of {_FIELD_NAMES}, got "
                            f"{type(data).__name__}")
        unknown = sorted(set(data) - set(_FIELD_NAMES))
        if unknown:
            raise ValueError(f"unknown observation setting(s) {unknown}: an ObsSpec has "
                             f"{list(_FIELD_NAMES)}")
        return cls(**dict(data))

    @classmethod
    def of(cls, value: ObsSpec | Mapping[str, Any] | None) -> ObsSpec:
        """``value`` as an ``ObsSpec``: itself, ``ObsSpec()`` for None, or :meth:`from_dict`
        of a mapping (the plain-data form that keyword-only channels such as RLlib's
        ``env_config`` or ``pettingzoo.make(..., obs={...})`` carry)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            return cls.from_dict(value)
        raise TypeError(f"obs must be an ObsSpec, a mapping of {list(_FIELD_NAMES)} or None, "
                        f"got {type(value).__name__}")


_FIELD_NAMES = tuple(f.name for f in fields(ObsSpec))
_OPT_IN = ("summary", "prev_action", "exit_time", "command", "vertical_edge")
_NOISE = ("noise_pos_m", "noise_alt_m", "noise_vel_mps", "dropout")
