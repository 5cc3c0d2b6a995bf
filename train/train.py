"""Command-line entry point: ``python train/train.py [overrides]`` (config ``conf/train.yaml``).

Hydra composes and type-checks the config against the ``marl_atc.training.config`` schemas; the
result is converted to a plain, validated ``TrainConfig`` dataclass (keys appended with ``+key=``
that the schema lacks are rejected) and handed to :func:`marl_atc.training.train`, so the library
never depends on Hydra.  The job's output directory is the run directory.

An invalid config, or a run directory already holding ``last.pt`` without ``resume=true``, ends
with one line ``error: ...`` and exit status 2, leaving no run directory behind (checked before
Hydra creates it: :mod:`marl_atc.training.cli`).
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from marl_atc.training.config import register_configs

register_configs()


@hydra.main(config_path="../conf", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    """Train one configuration; returns the last mean episode return (for sweepers)."""
    from marl_atc.training import train
    from marl_atc.training.cli import check_or_exit

    summary = train(check_or_exit(cfg))
    return summary["last_metrics"].get("episode_return_per_aircraft")


if __name__ == "__main__":
    main()
