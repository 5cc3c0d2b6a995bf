# Evaluation job (schema: marl_atc.evaluation.config.EvalConfig, registered as `evaluate_schema`).
#   python eval/evaluate.py                                            # noop, nominal, mvp; 1x, 1.5x
#   python eval/evaluate.py sweep_dir=multirun/paper-grid out_dir=results/grid
#   python eval/evaluate.py duration_s=1800 seeds=[0,1] out_dir=/tmp/quick overwrite=true
#   python eval/evaluate.py world.command_delay_steps=2 out_dir=results/latency2   # a world option
# Every key is typed by the schema: a misspelt key or a wrong type fails at compose time.
defaults:
  - evaluate_schema
  - override hydra/job_logging: stdout
  - _self_

# Every value is the schema's default; the keys are described in hydra.help below
# (`python eval/evaluate.py --help`).

# Nothing is written outside out_dir: no Hydra output folder, log to stdout only.
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
  # --help shows this job's keys only.  Hydra's default help would list every group of conf/,
  # which this file shares with training (model, training, variant, ...): groups that the
  # evaluation schema then rejects (model=gcn fails).
  help:
    app_name: eval/evaluate.py
    template: |
      Evaluate baselines and trained checkpoints on the 24-hour day (paper §VI, docs/model.md §8).
      Results: out_dir/{runs.csv, summary.csv, summary.md, metrics.md, los_severity.csv,
      timing.json, plots/}.

        python eval/evaluate.py baselines=[noop,nominal,mvp] densities=[1.0,1.5]
        python eval/evaluate.py sweep_dir=multirun/paper-grid out_dir=results/grid
        python eval/evaluate.py checkpoints=[runs/a/final.pt,runs/b/final.pt] baselines=[]
        python eval/evaluate.py duration_s=1800 seeds=[0,1] out_dir=/tmp/quick overwrite=true

      == Keys (key=value; a misspelt key or a wrong type fails at compose time) ==
        sweep_dir        every final.pt below it; grouped by stored method (layer-variant) and density
        checkpoints      explicit checkpoint paths (grouped the same way)
        baselines        names of marl_atc.baselines.registry.BASELINES: noop, random, nominal, mvp,
                         mvp_inside, mvp_goalhold_inside, planner (look-ahead search), ...
        densities        traffic densities (1.0 = 1300 flights/day)
        seeds            evaluation seeds: identical traffic for every method at a seed
        duration_s       by default the 24-hour day (17 280 decision steps)
        sample           learned actors: argmax (false) or sample the masked softmax
        out_dir          where the results go
        overwrite        false: refuse to write into an out_dir that already holds results
        learned_density  checkpoint: each checkpoint at its stored density; all: every density
        hybrid           also fly each learned method behind the MVP safety filter
                         ("<method>+MVP filter (hybrid)")
        traffic_preset   spec: 650 pairs/day at 1x; paper_count: 442 (paper's mean count)
        dep_twin         DEP's no-resolution reference: noop (docs/model.md) or nominal (no avoidance)
        device, num_threads, progress, plots
        plot_hour        traffic picture of hour [plot_hour, plot_hour + 1) of the first seed
                         (clamped to the day)
        mvp.*            the MVP resolver (and the hybrid's filter): lookahead_s, margin,
                         headon_miss_m, mode (both | horizontal | vertical), tie_break,
                         inside_only (mvp_inside)
        planner.*        the planner baseline: horizon_s, base, macro_steps, max_aircraft, rounds,
                         check_every, w_los, w_crash, w_goal, w_bad_exit, w_maneuver, seed
        world.*          the world the day flies in (default: ideal): command_delay_steps
                         (command latency, steps), noncompliant_fraction (aircraft ignoring
                         every command), wind_* (docs/design.md, "World options")

      == Config (the defaults, with any overrides given) ==
      $CONFIG
      Exit status 2 on an input error (missing or corrupt checkpoint, out_dir already holding
      results), with nothing written.  Hydra's own options: --hydra-help.
