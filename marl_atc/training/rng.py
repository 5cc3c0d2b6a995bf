"""A training run's own torch random stream, kept apart from the caller's.

Torch draws (weight init, TorchRL's action sampling, PPO minibatches, imitation minibatches)
come from torch's default generator, which TorchRL's samplers offer no way to replace.  A
:class:`TorchStream` is seeded once; inside :meth:`TorchStream.active` the default generators
(CPU and every CUDA device) run on it, and on leaving, the stream is saved and the caller's
state put back (``torch.random.fork_rng``).  So a run's draws do not depend on what the caller
drew before, runs in one process do not disturb each other, and the stream's state is a
checkpoint entry (``{"torch": ByteTensor, "cuda": [...]}``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import torch

__all__ = ["TorchStream"]


def _devices() -> list[int]:
    return list(range(torch.cuda.device_count())) if torch.cuda.is_available() else []


def _current() -> dict[str, Any]:
    state: dict[str, Any] = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _apply(state: dict[str, Any]) -> None:
    # Checkpoints of early versions also hold numpy/python states: nothing draws from those.
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


class TorchStream:
    """The torch random stream of one run, seeded with ``seed``."""

    def __init__(self, seed: int) -> None:
        with torch.random.fork_rng(devices=_devices()):
            torch.manual_seed(seed)
            self._saved = _current()
        self._depth = 0

    @contextlib.contextmanager
    def active(self) -> Iterator[None]:
        """Within the block, torch's default generators draw from this stream."""
        if self._depth:                     # already active: nothing to switch
            yield
            return
        with torch.random.fork_rng(devices=_devices()):
            _apply(self._saved)
            self._depth += 1
            try:
                yield
            finally:
                self._depth -= 1
                self._saved = _current()

    def state(self) -> dict[str, Any]:
        """The stream's state now (for a checkpoint)."""
        return _current() if self._depth else dict(self._saved)

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue the stream from ``state`` (:meth:`state` of a checkpoint)."""
        if self._depth:
            _apply(state)
        else:
            self._saved = {k: v for k, v in state.items() if k in ("torch", "cuda")}
