"""marl_atc: multi-agent RL for autonomous en-route air traffic control.

``marl_atc.parallel_env(**kwargs)`` builds the PettingZoo environment (see
:mod:`marl_atc.env.airspace` for its documentation card).  The import is lazy so that
``import marl_atc`` stays cheap and pulls in neither PettingZoo nor torch.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

__all__ = ["__version__", "parallel_env"]


def __getattr__(name: str) -> Any:
    if name == "parallel_env":
        from .env import parallel_env

        return parallel_env
    raise AttributeError(f"module 'marl_atc' has no attribute {name!r}")
