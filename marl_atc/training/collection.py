"""Data collection of a training run: TorchRL's collector, built once, and its state between two
batches as checkpoint data.

A run stopped after update ``k`` and resumed equals one that never stopped only if update
``k + 1`` collects the same batch: from the same simulator state mid-episode (aircraft, traffic
queues, each airspace's numpy generator: :meth:`AirspaceGraphEnv.snapshot`), and with the same
TorchRL collector state - its carrier (the tensordict of the step the next batch starts from,
the last actions and the trajectory ids included), its frame, iteration and progress counters
and its trajectory-id pool (the next id to hand out).

Only the in-process ``sync`` backend has this state at hand; the Ray backend's envs live in its
workers, so :meth:`Collection.state_dict` gives ``None`` there and a resumed Ray run starts fresh
episodes.

TorchRL (0.15.0, the version installed and pinned in ``pyproject.toml``) has no public accessor
for the collector's carrier: :func:`carrier` reads the private ``Collector._carrier``, the one
private attribute used here, and
``tests/test_reliability.py::test_torchrl_collector_keeps_its_private_carrier`` fails if an
upgrade drops it.  The trajectory-id pool goes through the public ``state_dict`` /
``load_state_dict``; that the latter starts new trajectories is allowed for
(:func:`_pool_for_load`) and checked: a restore that does not read back as stored raises.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
import torchrl
from tensordict import TensorDictBase

from marl_atc.rl import AirspaceGraphEnv

__all__ = ["TORCHRL_PINNED", "Collection", "carrier", "collection_state", "restore_collection"]

#: The TorchRL version whose collector internals :func:`carrier` and :func:`restore_collection`
#: rely on.
TORCHRL_PINNED = "0.15.0"

#: TorchRL collector ``state_dict`` entries not stored: the policy's weights are the
#: checkpoint's actor, and the env has no TorchRL-side state (no transforms).
_NOT_STORED = ("policy_state_dict", "env_state_dict")
_TRAJ_POOL = "traj_pool"


class Collection:
    """The run's data collection: the TorchRL collector over the training env (built once, by
    :meth:`start`), the ``[B, T]`` batches it yields, and its state for a checkpoint.

    Args:
        make_collector: ``(env_maker, policy, reuse_batch=False) -> collector``, the job's
            :func:`~marl_atc.training.builders.build_collector` (its config bound).
        in_process: the ``sync`` backend (``training.collector_backend``): the collector steps
            ``env`` in this process; else Ray workers build their own with ``env_maker``.
        env: the batched training env; the ``sync`` collector steps it, the ``ray`` backend
            closes it and its workers build their own with ``env_maker``.
        env_maker: builds an env like ``env``.
        policy: the TorchRL policy the collector samples actions from.
    """

    def __init__(self, make_collector: Callable[..., Any], in_process: bool, env,
                 env_maker: Callable[[], Any], policy) -> None:
        self.make_collector, self.in_process = make_collector, in_process
        self.env, self.env_maker, self.policy = env, env_maker, policy
        self.collector = None
        self._batches = None

    def start(self) -> None:
        """Build the collector unless it exists.  TorchRL probes the policy as it builds one,
        drawing actions from torch's default generator: the caller decides when that happens."""
        if self.collector is not None:
            return
        if self.in_process:
            # Each batch is consumed within its update: the collector need not copy it.
            self.collector = self.make_collector(lambda: self.env, self.policy, reuse_batch=True)
        else:
            self.env.close()
            self.collector = self.make_collector(self.env_maker, self.policy)

    def next_batch(self) -> TensorDictBase:
        """The next ``[B, T]`` batch (built on the collector's buffer, which the batch after
        overwrites); starts the collector if needed."""
        self.start()
        if self._batches is None:
            self._batches = iter(self.collector)
        batch = next(self._batches)
        if batch.ndim > 2:  # Ray's sync collector may stack workers: [k, B, T]
            batch = batch.flatten(0, -2)
        return batch

    def sync_policy(self) -> None:
        """Hand the updated policy weights to the collector (a no-op in process)."""
        self.collector.update_policy_weights_()

    def state_dict(self) -> dict[str, Any] | None:
        """What collection needs to continue exactly (:func:`collection_state`), or ``None``:
        no collector yet (its first batch is still to come from fresh episodes), or the Ray
        backend."""
        if self.collector is None or not self.in_process:
            return None
        return collection_state(self.collector, self.env)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Start the collector and continue from :meth:`state_dict` ``state`` (of a run with the
        same simulator and batch settings, in process)."""
        self.start()
        restore_collection(self.collector, self.env, state)

    def close(self) -> None:
        """Shut the collector down (or close the env if it was never built)."""
        if self.collector is not None:
            self.collector.shutdown()
        else:
            self.env.close()


def carrier(collector) -> TensorDictBase:
    """The collector's carrier: the tensordict ``[B]`` the next step starts from.  Private in
    TorchRL (pinned: :data:`TORCHRL_PINNED`), hence this one accessor, which fails clearly."""
    try:
        return collector._carrier
    except AttributeError:
        raise RuntimeError(f"torchrl {torchrl.__version__}: {type(collector).__name__} has no "
                           f"_carrier (marl_atc.training.collection is pinned to torchrl "
                           f"{TORCHRL_PINNED}): resuming mid-episode needs a new accessor"
                           ) from None


def collection_state(collector, env: AirspaceGraphEnv) -> dict[str, Any]:
    """The state of an in-process ``collector`` stepping ``env``, as tensors and plain
    containers: ``{"collector": its state_dict (trajectory-id pool included, policy and env
    entries left out), "carrier": [[key path, tensor], ...], "env": env snapshot}``."""
    return {
        "collector": {k: v for k, v in collector.state_dict().items() if k not in _NOT_STORED},
        "carrier": [[_key_path(key), value.clone()] for key, value
                    in carrier(collector).items(include_nested=True, leaves_only=True)],
        "env": _tree_map(env.snapshot(), np.ndarray, _to_tensor),
    }


def restore_collection(collector, env: AirspaceGraphEnv, state: dict[str, Any]) -> None:
    """Continue collection from :func:`collection_state` ``state``: ``collector`` was just
    built on ``env`` (same config, same ``B``); its next batch is the one that followed.

    Raises:
        RuntimeError: the collector's state does not read back as stored (a TorchRL version
            other than :data:`TORCHRL_PINNED` restoring it otherwise).
    """
    env.restore(_tree_map(state["env"], torch.Tensor, _to_array))
    stored = state["collector"]
    collector.load_state_dict(_pool_for_load(stored, env.batch_size.numel()), strict=False)
    _refill(carrier(collector), state["carrier"])
    restored = collector.state_dict().get(_TRAJ_POOL)
    if not _same_pool(restored, stored.get(_TRAJ_POOL)):
        raise RuntimeError(f"torchrl {torchrl.__version__}: the collector's trajectory-id pool "
                           f"reads back as {restored}, not the stored {stored.get(_TRAJ_POOL)} "
                           f"(marl_atc.training.collection is pinned to torchrl {TORCHRL_PINNED})")


def _refill(td: TensorDictBase, entries: list[list]) -> None:
    """Make ``td`` hold exactly ``entries`` (``[key path, tensor]``, as stored), in their order,
    so that the carrier reads back as stored.  Its nested tensordicts stay the same objects,
    with their own batch sizes (``[B, M]`` for the aircraft group, which a nested key set on
    ``td`` would create as ``[B]``)."""
    nested = {tuple(_key_path(key)): value for key, value in td.items(include_nested=True)
              if isinstance(value, TensorDictBase)}
    for level in (td, *nested.values()):
        for key in list(level.keys()):
            del level[key]
    for path, value in entries:
        for depth in range(1, len(path)):
            prefix = tuple(path[:depth])
            if prefix in nested and prefix not in td.keys(include_nested=True):
                td.set(prefix, nested[prefix])
        td.set(tuple(path), value.to(td.device) if td.device else value)


def _pool_for_load(stored: dict[str, Any], n_envs: int) -> dict[str, Any]:
    """``stored`` with its trajectory-id pool set back by ``n_envs``.  TorchRL's
    ``load_state_dict`` starts every env on a new trajectory, taking ``n_envs`` ids from the
    loaded pool; the stored carrier then puts the stored ids back, so the pool must be loaded
    that much lower to end where the stopped run left it."""
    if _TRAJ_POOL not in stored:
        return stored
    pool = {k: v - n_envs for k, v in stored[_TRAJ_POOL].items()}
    return {**stored, _TRAJ_POOL: pool}


def _same_pool(a: dict[str, torch.Tensor] | None, b: dict[str, torch.Tensor] | None) -> bool:
    if a is None or b is None:
        return a is b
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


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
