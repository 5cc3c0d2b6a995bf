# Evaluation job (schema: marl_atc.evaluation.config.EvalConfig, registered as `evaluate_schema`).
#   python eval/evaluate.py                                            # noop, nominal, mvp; 1x, 1.5x
#   python eval/evaluate.py sweep_dir=multirun/paper-grid out_dir=results/grid
#   python eval/evaluate.py duration_s=1800 seeds=[0,1] out_dir=/tmp/quick overwrite=true
# Every key is typed by the schema: a misspelt key or a wrong type fails at compose time.
defaults:
  - evaluate_schema
  - override hydra/job_logging: stdout
  - _self_

# Every value is the schema's default (`python eval/evaluate.py --cfg job` shows them); the keys:
#   sweep_dir        every final.pt below it; grouped by stored method (layer-variant) and density
#   checkpoints      explicit checkpoint paths (grouped the same way)
#   baselines        any of noop, random, nominal, mvp
#   densities
#   seeds            evaluation seeds: identical traffic for every method at a seed
#   duration_s       by default the 24-hour day (17 280 decision steps)
#   sample           learned actors: argmax (false) or sample the masked softmax
#   out_dir
#   overwrite        false: refuse to write into an out_dir that already holds results
#   learned_density  checkpoint: each checkpoint at its stored density; all: every density
#   hybrid           also fly each learned method behind the MVP safety filter ("<method>+MVP filter (hybrid)")
#   traffic_preset   spec: 650 pairs/day at 1x; paper_count: 442 (paper's mean count)
#   dep_twin         DEP's no-resolution reference: noop (docs/model.md) or nominal (no avoidance)
#   device, num_threads, progress, plots
#   plot_hour        traffic picture of hour [plot_hour, plot_hour + 1) of the first seed (clamped to the day)
#   mvp.*            the MVP resolver (and the hybrid's filter): lookahead_s, margin, headon_miss_m,
#                    mode (both | horizontal | vertical), tie_break, inside_only (mvp_inside)

# Nothing is written outside out_dir: no Hydra output folder, log to stdout only.
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
