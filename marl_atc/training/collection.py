"""The state of data collection between two batches, as checkpoint data, and back.

A run stopped after update ``k`` and resumed equals one that never stopped only if update
``k + 1`` collects the same batch: from the same simulator state mid-episode (aircraft, traffic
queues, each airspace's numpy generator: :meth:`AirspaceGraphEnv.snapshot`), and with the same
TorchRL collector state - its carrier (the tensordict of the step the next batch starts from,
the last actions included) and its frame, iteration and trajectory counters.

Only the in-process ``sync`` backend has this state at hand; the Ray backend's envs live in its
workers, so :func:`collection_state` gives ``None`` there and a resumed Ray run starts fresh
episodes.  The collector's carrier has no public accessor in TorchRL (0.15, pinned): it is read
and written here only.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from marl_atc.rl import AirspaceGraphEnv

__all__ = ["collection_state", "restore_collection"]

#: TorchRL collector ``state_dict`` entries not stored: the policy's weights are the
#: checkpoint's actor, and the env has no TorchRL-side state (no transforms).
_NOT_STORED = ("policy_state_dict", "env_state_dict")


def collection_state(collector, env) -> dict[str, Any] | None:
    """What collection needs to continue exactly (tensors and plain containers only), or
    ``None`` when ``env`` is not the env the collector steps in this process (Ray backend)."""
    if not isinstance(env, AirspaceGraphEnv) or getattr(collector, "env", None) is not env:
        return None
    carrier = collector._carrier
    return {
        "collector": {k: v for k, v in collector.state_dict().items() if k not in _NOT_STORED},
        "carrier": [[_key_path(key), value.clone()]
                    for key, value in carrier.items(include_nested=True, leaves_only=True)],
        "env": _tree_map(env.snapshot(), np.ndarray, _to_tensor),
    }


def restore_collection(collector, env: AirspaceGraphEnv, state: dict[str, Any]) -> None:
    """Continue collection from :func:`collection_state` ``state``: ``collector`` was just
    built on ``env`` (same config, same ``B``); its next batch is the one that followed."""
    env.restore(_tree_map(state["env"], torch.Tensor, _to_array))
    collector.load_state_dict(state["collector"], strict=False)
    carrier = collector._carrier
    for key, value in state["carrier"]:
        carrier.set(tuple(key), value.to(carrier.device) if carrier.device else value)


def _key_path(key: str | tuple[str, ...]) -> list[str]:
    return [key] if isinstance(key, str) else list(key)


def _to_tensor(array: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(array.copy(order="K"))


def _to_array(tensor: torch.Tensor) -> np.ndarray:
    return tensor.cpu().numpy().copy(order="K")


def _tree_map(tree: Any, leaf_type: type, fn) -> Any:
    """``tree`` with every ``leaf_type`` leaf replaced by ``fn(leaf)`` (dicts and lists
    rebuilt, everything else kept)."""
    if isinstance(tree, leaf_type):
        return fn(tree)
    if isinstance(tree, dict):
        return {k: _tree_map(v, leaf_type, fn) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_tree_map(v, leaf_type, fn) for v in tree]
    return tree
