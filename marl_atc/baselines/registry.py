"""``make_policy``: a baseline by name, a trained actor from a checkpoint path, or either behind
the MVP safety filter (``"hybrid:<name or path>"``, :mod:`.hybrid`)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

from .checkpoint import load_actor, obs_spec_from_config
from .hybrid import HybridPolicy
from .learned import LearnedPolicy
from .mvp import MVPConfig, MVPPolicy
from .mvp_hold import MVPHoldPolicy
from .planner import PlannerConfig, PlannerPolicy
from .simple import NominalPolicy, NoopPolicy, RandomPolicy

__all__ = ["BASELINES", "HYBRID_PREFIX", "PAPER_VARIANT", "learned_method_name",
           "load_learned_policy", "make_planner", "make_policy", "variant_suffix"]

#: ``make_policy("hybrid:<name or checkpoint>")``: that policy behind the MVP safety filter.
HYBRID_PREFIX = "hybrid:"

#: ``TrainConfig.variant`` of the paper-faithful model; methods of other variants carry their
#: name ("GAT-cpa_dagger").
PAPER_VARIANT = "paper"


def variant_suffix(config: dict[str, Any]) -> str:
    """``"-<variant>"`` for a stored training config of a variant, ``""`` for the paper's."""
    variant = config.get("variant") or PAPER_VARIANT
    return "" if variant == PAPER_VARIANT else f"-{variant}"


def learned_method_name(config: dict[str, Any]) -> str:
    """Result-table name of a checkpoint from its stored training config: the upper-cased
    graph layer, suffixed with ``-<variant>`` unless it is the paper-faithful one."""
    layer = str((config.get("model") or {}).get("layer", "learned")).upper()
    return layer + variant_suffix(config)


def _inside(mvp: MVPConfig | None) -> MVPConfig:
    # a copy: the caller's settings (e.g. the evaluation's mvp block) stay as they are
    return dataclasses.replace(mvp if mvp is not None else MVPConfig(), inside_only=True)


#: ``MVPConfig.detect_buffer_z_m`` of the ``*_vbuf`` rules: two altitude steps, chosen on the
#: validation days (docs/variants.md round 15).
VBUF_Z_M = 200.0


def _vbuf(mvp: MVPConfig | None) -> MVPConfig:
    return dataclasses.replace(mvp if mvp is not None else MVPConfig(),
                               detect_buffer_z_m=VBUF_Z_M)


#: Baseline name → factory(**options).
BASELINES = {
    "noop": lambda **kw: NoopPolicy(),
    "random": lambda **kw: RandomPolicy(),
    "nominal": lambda **kw: NominalPolicy(),
    "mvp": lambda mvp=None, **kw: MVPPolicy(mvp),
    # Memoryless MVP (rule-based; hold from the present geometry, baselines/mvp_hold.py).
    "mvp_hold": lambda mvp=None, **kw: MVPHoldPolicy(mvp, 1.5),
    "mvp_hold_f2": lambda mvp=None, **kw: MVPHoldPolicy(mvp, 2.0),
    "mvp_goalhold": lambda mvp=None, **kw: MVPHoldPolicy(mvp, 1.5, "goal"),
    "mvp_goalhold_f1": lambda mvp=None, **kw: MVPHoldPolicy(mvp, 1.0, "goal"),
    "mvp_goalhold_f2": lambda mvp=None, **kw: MVPHoldPolicy(mvp, 2.0, "goal"),
    "mvp_goalhold_exit": lambda mvp=None, **kw: MVPHoldPolicy(mvp, 1.5, "goal_exit"),
    # ...and MVP / the memoryless MVP resolving only conflicts that begin inside the sector
    # (MVPConfig.inside_only)
    "mvp_inside": lambda mvp=None, **kw: MVPPolicy(_inside(mvp)),
    "mvp_goalhold_inside": lambda mvp=None, **kw: MVPHoldPolicy(_inside(mvp), 1.5, "goal"),
    # ...detecting conflicts with a vertical buffer (MVPConfig.detect_buffer_z_m): on the 100 m
    # altitude grid a pair exactly H_C2 apart is no conflict for the C2 box, yet one altitude
    # step from a loss of separation (docs/model.md §9)
    "mvp_vbuf": lambda mvp=None, **kw: MVPPolicy(_vbuf(mvp)),
    "mvp_goalhold_inside_vbuf": lambda mvp=None, **kw: MVPHoldPolicy(_inside(_vbuf(mvp)), 1.5,
                                                                     "goal"),
    # The look-ahead planner over a base rule (baselines/planner.py): a search teacher, far
    # costlier than a policy, reported in rows of its own.
    "planner": lambda mvp=None, planner=None, **kw: make_planner(planner, mvp),
}


def make_planner(config: PlannerConfig | None = None, mvp: MVPConfig | None = None,
                 base=None) -> PlannerPolicy:
    """The planner of ``config`` over its ``base`` (a policy object, else ``config.base``: a
    baseline name, or a checkpoint path for a learned base, flown greedily)."""
    config = config if config is not None else PlannerConfig()
    if base is None:
        if config.base == "planner" or str(config.base).startswith(HYBRID_PREFIX):
            raise ValueError(f"planner.base must be a rule or a checkpoint, got {config.base!r}")
        base = make_policy(config.base, mvp=mvp)
    return PlannerPolicy(config, base)


def load_learned_policy(path: str | os.PathLike, sample: bool = False, device: str = "cpu",
                        tag: int = 0, name: str | None = None
                        ) -> tuple[LearnedPolicy, dict[str, Any]]:
    """Load a checkpoint's actor as a :class:`LearnedPolicy` observing what it was trained on
    (:func:`~.checkpoint.obs_spec_from_config`); returns ``(policy, config)``.

    The method name defaults to :func:`learned_method_name` (``"GAT"``, ``"GCN-cpa_dagger"``).
    Raises ``FileNotFoundError`` / ``ValueError`` (from :func:`~.checkpoint.load_actor`) for a
    missing or corrupt checkpoint.
    """
    net, config = load_actor(path, device=device)
    return LearnedPolicy(net, obs_spec_from_config(config), sample=sample,
                         name=name or learned_method_name(config), device=device, tag=tag), config


def make_policy(name_or_checkpoint: str | os.PathLike, *, sample: bool = False,
                device: str = "cpu", mvp: MVPConfig | None = None, tag: int = 0,
                planner: PlannerConfig | None = None):
    """A policy by baseline name (``BASELINES``) or from a checkpoint file.

    Anything that is not a baseline name is treated as a checkpoint path when it ends in
    ``.pt`` or names an existing file; otherwise ``ValueError`` lists the valid names.
    ``"hybrid:<name or checkpoint>"`` wraps that policy in the MVP safety filter
    (:class:`~.hybrid.HybridPolicy`, named ``"<name>+MVP filter (hybrid)"``).  ``planner``:
    the settings of the ``"planner"`` baseline (:mod:`.planner`).
    """
    key = str(name_or_checkpoint)
    if key.startswith(HYBRID_PREFIX):
        inner = make_policy(key[len(HYBRID_PREFIX):], sample=sample, device=device, mvp=mvp,
                            tag=tag)
        return HybridPolicy(inner, mvp)
    if key in BASELINES:
        return BASELINES[key](mvp=mvp, planner=planner)
    if key.endswith(".pt") or Path(key).is_file():
        return load_learned_policy(key, sample=sample, device=device, tag=tag)[0]
    raise ValueError(f"unknown policy {key!r}: valid baselines are {sorted(BASELINES)}, or give "
                     f"the path of a checkpoint (.pt), optionally prefixed {HYBRID_PREFIX!r}")
