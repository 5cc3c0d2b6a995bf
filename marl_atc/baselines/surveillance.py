"""Surveillance noise for every controller of an evaluation (``EvalConfig.surveillance``).

The observation option (``ObsSpec.noise_pos_m`` ...; :mod:`marl_atc.sim.observation`,
"Surveillance noise") makes a *learned* policy see its intruders as an ADS-B-like picture: each
present aircraft broadcasts one erroneous state per step, seen alike by every receiver, and each
(observer, intruder) pair misses the broadcast with probability ``dropout``; the own state stays
exact.  For a robustness table to compare like with like, the rules must see the same picture.
:func:`with_surveillance` gives one setting to any policy of the evaluation:

* **learned** (:class:`~.learned.LearnedPolicy`, and the members of a
  :class:`~.learned.GroupedPolicy`): its observation settings with these noise fields (the ones
  it was trained with, if any, are replaced, by zeros too: without ``surveillance.*`` a policy
  trained under noise observes the truth, as every other controller does);
* **MVP and every hold rule** (:class:`~.mvp.MVPPolicy` and subclasses): each aircraft's
  conflict detection and resolution read the picture, its own state exact and the intruder's
  broadcast (:func:`~.mvp.detect_conflicts` with ``picture``), and the hold rules read the
  observed picture's summaries (:func:`~marl_atc.sim.observation.summary_features`), exactly as
  a student with ``obs.summary`` observes them.  MVP's release of a resolved pair still reads
  the simulator's own loss-of-separation flag (a pair inside C2 is one the pilots report);
* **the hybrid** (:class:`~.hybrid.HybridPolicy`): its learned policy and its MVP filter alike;
* **nominal, no action, random**: unchanged, they never look at another aircraft;
* **the planner**: refused (``ValueError``): its look-ahead flies copies of the true airspace,
  and a planner over a noisy picture is a different method.

Every controller draws its picture from the run's observation-noise stream
(:func:`~.base.obs_noise_rngs`: ``SeedSequence([seed, POLICY_STREAM, 3])``), never from the
simulator's, so the traffic of a day is the same under every setting; the metrics read the
truth.
"""

# No ``from __future__ import annotations``: OmegaConf reads these annotations at runtime.
import dataclasses
from dataclasses import dataclass

from marl_atc.sim.obs_spec import ObsSpec
from marl_atc.sim.observation import SurveillanceNoise

from .hybrid import HybridPolicy
from .learned import GroupedPolicy, LearnedPolicy
from .mvp import MVPPolicy
from .planner import PlannerPolicy
from .simple import NominalPolicy, NoopPolicy, RandomPolicy

__all__ = ["SurveillanceConfig", "with_surveillance"]

#: Controllers that never read another aircraft's state: surveillance changes nothing for them.
_BLIND = (NoopPolicy, NominalPolicy, RandomPolicy)


@dataclass
class SurveillanceConfig:
    """What every controller sees of the other aircraft (module docstring); all 0 = the truth.

    Attributes:
        noise_pos_m: σ of each horizontal position component (east, north) of a broadcast, m.
        noise_alt_m: σ of a broadcast altitude, m.
        noise_vel_mps: σ of each velocity component (east, north, up) of a broadcast, m/s.
        dropout: probability that an aircraft misses an intruder's broadcast this step,
            independently per (observer, intruder) pair, in [0, 1].
    """

    noise_pos_m: float = 0.0
    noise_alt_m: float = 0.0
    noise_vel_mps: float = 0.0
    dropout: float = 0.0

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field (the observation's own rules)."""
        try:
            ObsSpec(**dataclasses.asdict(self))
        except ValueError as err:
            raise ValueError(str(err).replace("obs.", "surveillance.", 1)) from None

    @property
    def noise(self) -> SurveillanceNoise:
        """The settings as the observation's :class:`SurveillanceNoise`."""
        return SurveillanceNoise(self.noise_pos_m, self.noise_alt_m, self.noise_vel_mps,
                                 self.dropout)

    @property
    def exact(self) -> bool:
        """True when every controller sees the truth (all fields 0)."""
        return not any(self.noise)


def with_surveillance(policy, surveillance: SurveillanceConfig):
    """``policy`` (changed in place, and returned) seeing the others through ``surveillance``
    (module docstring).  A setting of all zeros is the truth for every controller: a learned
    policy trained under surveillance noise (``obs.noise_*`` in its checkpoint) then observes
    exactly, so the ideal column of a robustness table is the same world for every row.

    Raises ``ValueError`` for the planner and ``TypeError`` for a policy class it does not
    know (rather than let it read the truth unnoticed), both only for a noisy setting."""
    surveillance.validate()
    if isinstance(policy, GroupedPolicy):
        for member in policy.policies:
            with_surveillance(member, surveillance)
    elif isinstance(policy, HybridPolicy):
        with_surveillance(policy.policy, surveillance)
        with_surveillance(policy.mvp, surveillance)
    elif isinstance(policy, LearnedPolicy):
        noise = dataclasses.asdict(surveillance)
        policy.obs = dataclasses.replace(policy.obs, **noise)
    elif isinstance(policy, MVPPolicy):
        policy.surveillance = None if surveillance.exact else surveillance.noise
    elif surveillance.exact:
        pass
    elif isinstance(policy, PlannerPolicy):
        raise ValueError("surveillance noise is not defined for the planner: its look-ahead "
                         "flies copies of the true airspace; evaluate it without surveillance.*")
    elif not isinstance(policy, _BLIND):
        raise TypeError(f"with_surveillance does not know how {type(policy).__name__} observes "
                        "the other aircraft")
    return policy
