"""Controllers for the batched airspace: the :class:`Policy` protocol, the baselines (no action,
random, nominal, MVP), trained actors (``LearnedPolicy``) and the hybrid of any policy with the
MVP safety filter (``HybridPolicy``); ``make_policy`` builds any of them by name or checkpoint
path."""

from .base import Policy, per_airspace_rngs
from .hybrid import HybridPolicy, hybrid_method_name
from .learned import GroupedPolicy, LearnedPolicy, policy_inputs
from .mvp import MVPConfig, MVPPolicy
from .mvp_hold import MVPHoldPolicy
from .planner import PlannerConfig, PlannerPolicy
from .registry import BASELINES, load_learned_policy, make_planner, make_policy
from .simple import NOMINAL_ORDER, NominalPolicy, NoopPolicy, RandomPolicy, nominal_actions

__all__ = ["BASELINES", "NOMINAL_ORDER", "GroupedPolicy", "HybridPolicy", "LearnedPolicy",
           "MVPConfig", "MVPHoldPolicy", "MVPPolicy", "NominalPolicy", "NoopPolicy",
           "PlannerConfig", "PlannerPolicy", "Policy", "RandomPolicy", "hybrid_method_name",
           "load_learned_policy", "make_planner", "make_policy", "nominal_actions",
           "per_airspace_rngs", "policy_inputs"]
