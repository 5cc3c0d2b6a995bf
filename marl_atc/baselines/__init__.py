"""Controllers for the batched airspace: the :class:`Policy` protocol, the baselines (no action,
random, nominal, MVP) and trained actors (``LearnedPolicy``); ``make_policy`` builds any of them
by name or checkpoint path."""

from .base import Policy, per_airspace_rngs
from .learned import GroupedPolicy, LearnedPolicy, policy_inputs
from .mvp import MVPConfig, MVPPolicy
from .registry import BASELINES, load_learned_policy, make_policy
from .simple import NOMINAL_ORDER, NominalPolicy, NoopPolicy, RandomPolicy, nominal_actions

__all__ = ["BASELINES", "NOMINAL_ORDER", "GroupedPolicy", "LearnedPolicy", "MVPConfig",
           "MVPPolicy", "NominalPolicy", "NoopPolicy", "Policy", "RandomPolicy",
           "load_learned_policy", "make_policy", "nominal_actions", "per_airspace_rngs",
           "policy_inputs"]
