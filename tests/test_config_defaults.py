"""One home per default: no YAML file under ``conf/`` restates a value its schema already has.

The dataclass schemas (``TrainConfig``, ``EvalConfig``, registered with Hydra's ConfigStore) hold
every default; a YAML file states only what it changes.  A value counts as restated when it
equals the one the key would have without it - the schema default, overlaid with the files the
file extends (its own ``defaults`` list) - unless a file merged before it may set the key to
something else, in which case the value pins the key on purpose:

* ``conf/train.yaml`` lists ``_self_`` last, so any group option may come before it;
* a variant (``conf/variant``, package ``_global_``) comes after the ``model``, ``training``,
  ``reward``, ``traffic`` and ``logger`` groups, whichever option is chosen (``dagger_k0``'s
  ``training.n_airspaces: 16`` undoes ``training=grid``'s 8, say);
* the other groups write disjoint packages, so only the schema and their parents come first.

The research rounds' variants (``experiments/variant``, on the search path after ``conf/``) are
checked the same way, as files of the ``variant`` group.  Interpolations (``${density}``) are not
values and are skipped.  ``conf/hydra/`` configures Hydra's own launchers, which have no schema of
ours.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest
from omegaconf import OmegaConf

from marl_atc.evaluation.config import EvalConfig
from marl_atc.training.config import TrainConfig

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
#: The config tree on the search path after ``conf/`` (``hydra.searchpath`` of train.yaml).
EXPERIMENTS = ROOT / "experiments"
#: Groups of ``conf/train.yaml`` merged before a variant (their packages: see ``_package``).
BEFORE_VARIANT = ("model", "training", "reward", "traffic", "logger")
GROUPS = (*BEFORE_VARIANT, "variant")


def _schema(cls: type) -> dict[str, Any]:
    return OmegaConf.to_container(OmegaConf.structured(cls), resolve=False)


def _roots(conf: Path) -> tuple[Path, ...]:
    """The config trees searched for a group's files, in Hydra's order: ``conf`` and, where it
    exists, the ``experiments`` folder beside it."""
    experiments = conf.parent / "experiments"
    return (conf, experiments) if experiments.is_dir() else (conf,)


def _package(path: Path, conf: Path) -> tuple[str, ...]:
    """Where a file's keys land in the composed config: its ``# @package`` header, else its
    group (``model/gat.yaml`` -> ``model``); top-level files and ``_global_`` -> ``()``."""
    root = next(r for r in _roots(conf) if path.is_relative_to(r))
    rel = path.relative_to(root)
    for line in path.read_text().splitlines():
        if line.startswith("# @package"):
            name = line.split(maxsplit=2)[2].strip()
            return () if name == "_global_" else tuple(name.split("."))
    return tuple(rel.parts[:-1])


def _body(path: Path) -> dict[str, Any]:
    """The file's keys without its ``defaults`` list."""
    data = OmegaConf.to_container(OmegaConf.load(path), resolve=False) or {}
    data.pop("defaults", None)
    return data


def _parents(path: Path, conf: Path) -> list[Path]:
    """The files of the same group that ``path`` extends (plain names in its defaults list,
    looked up in ``conf`` first, then in ``experiments``; a top-level file's list names the
    schema and groups instead)."""
    if path.parent == conf:
        return []
    data = OmegaConf.to_container(OmegaConf.load(path), resolve=False) or {}
    group = path.parent.name
    return [next(p for r in _roots(conf) if (p := r / group / f"{entry}.yaml").is_file())
            for entry in data.get("defaults", []) if isinstance(entry, str) and entry != "_self_"]


def _place(package: tuple[str, ...], body: dict[str, Any]) -> dict[str, Any]:
    for key in reversed(package):
        body = {key: body}
    return body


def _merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _content(path: Path, conf: Path) -> dict[str, Any]:
    """What ``path`` sets, its parents' keys included, placed at its package (own keys win)."""
    out: dict[str, Any] = {}
    for parent in _parents(path, conf):
        out = _merge(out, _content(parent, conf))
    return _merge(out, _place(_package(path, conf), _body(path)))


def _leaves(tree: dict[str, Any], prefix: tuple[str, ...] = ()):
    for key, value in tree.items():
        if isinstance(value, dict) and value:
            yield from _leaves(value, (*prefix, key))
        else:
            yield (*prefix, key), value


_MISSING = object()


def _get(tree: dict[str, Any], key: tuple[str, ...]) -> Any:
    for part in key:
        if not isinstance(tree, dict) or part not in tree:
            return _MISSING
        tree = tree[part]
    return tree


def _same(a: Any, b: Any) -> bool:
    """Equal as config values: 86400 is 86400.0, but True is not 1."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return float(a) == float(b)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def config_files(conf: Path = CONF) -> list[Path]:
    """Every YAML file under ``conf`` (and ``experiments``) that maps onto one of our schemas."""
    files = [conf / "train.yaml", conf / "evaluate.yaml"]
    return files + sorted(p for root in _roots(conf) for g in GROUPS
                          for p in (root / g).glob("*.yaml"))


def restated_defaults(path: Path, conf: Path = CONF) -> list[str]:
    """``"key: value"`` for each value of ``path`` that repeats what the key would be without
    it (module docstring)."""
    schema = _schema(EvalConfig if path.name == "evaluate.yaml" else TrainConfig)
    inherited = schema
    for parent in _parents(path, conf):
        inherited = _merge(inherited, _content(parent, conf))
    group = path.parent.name if path.parent != conf else None
    before = list(BEFORE_VARIANT) if group == "variant" else \
        list(GROUPS) if path.name == "train.yaml" else []
    earlier = [_content(p, conf) for g in before for p in sorted((conf / g).glob("*.yaml"))]
    out = []
    for key, value in _leaves(_place(_package(path, conf), _body(path))):
        if isinstance(value, str) and "${" in value:
            continue
        if not _same(_get(inherited, key), value):
            continue
        if any(_get(e, key) is not _MISSING and not _same(_get(e, key), value) for e in earlier):
            continue
        out.append(f"{'.'.join(key)}: {value!r}")
    return out


@pytest.mark.parametrize("path", config_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_yaml_states_only_what_differs_from_its_schema(path):
    restated = restated_defaults(path)
    assert not restated, (f"{path.relative_to(ROOT)} restates schema defaults (drop them; "
                          f"the schema is their one home): {restated}")


def test_a_restated_default_is_caught_and_a_pin_is_not(tmp_path):
    """The check itself: a group file restating its schema default is named, with the key; a
    variant value equal to the default that undoes a training option's value is a pin."""
    conf = tmp_path / "conf"
    shutil.copytree(CONF, conf)
    model = conf / "model" / "wide.yaml"
    model.write_text("layer: gcn\nhead_hidden_dim: 64\n")
    assert restated_defaults(model, conf) == ["model.head_hidden_dim: 64"]
    (conf / "training" / "pin.yaml").write_text("n_airspaces: 8\n")
    variant = conf / "variant" / "pin.yaml"
    variant.write_text("# @package _global_\ntraining:\n  n_airspaces: 16\n  gamma: 0.99\n")
    assert restated_defaults(variant, conf) == ["training.gamma: 0.99"]
    # A research variant extends its parent in experiments/: what the parent sets is inherited.
    shutil.copytree(EXPERIMENTS, tmp_path / "experiments")
    child = tmp_path / "experiments" / "variant" / "child.yaml"
    child.write_text("# @package _global_\ndefaults:\n  - dagger_cpa6\nvariant: child\n"
                     "obs:\n  n_intruders: 6\n  intruder_features: cpa_goal\n")
    assert restated_defaults(child, conf) == ["obs.n_intruders: 6"]
