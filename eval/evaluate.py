"""Evaluate baselines and trained checkpoints on the 24-hour day (paper §VI, docs/model.md §8).

    python eval/evaluate.py baselines=[noop,nominal,mvp] densities=[1.0,1.5]
    python eval/evaluate.py sweep_dir=multirun/paper-grid baselines=[noop,mvp] out_dir=results/grid
    python eval/evaluate.py checkpoints=[runs/a/final.pt,runs/b/final.pt] baselines=[]
    python eval/evaluate.py duration_s=1800 seeds=[0,1] out_dir=/tmp/quick overwrite=true

Every key is typed by ``marl_atc.evaluation.config.EvalConfig`` (``evaluate_schema``): a
misspelt key or a wrong type fails at compose time.  Results: out_dir/{runs.csv, summary.csv,
summary.md, metrics.md, los_severity.csv, timing.json, plots/}.  Exit status 2 on an input
error (missing or corrupt checkpoint, out_dir already holding results), with nothing written.
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from marl_atc.evaluation.config import EvalConfig, register_configs
from marl_atc.evaluation.runner import EvalError, run_evaluation

register_configs()

CONF_DIR = str(Path(__file__).resolve().parent.parent / "conf")


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="evaluate")
def main(cfg: DictConfig) -> None:
    eval_cfg: EvalConfig = OmegaConf.to_object(cfg)
    try:
        run_evaluation(eval_cfg)
    except EvalError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
