# `gpmpc <stage> --help`: one paragraph on the stage, its config groups and how to see every setting.
# (hydra.job.name is the stage: the entry point's module name in pipeline/.)
app_name: gpmpc ${hydra.job.name}

stages:
  collect: >-
    Runs the collecting controller (linear MPC, `controller=linear_mpc`) in closed loop on the experiment's simulated
    robot, with the seeded excitation of collect.excitation_std on its input, and logs states, inputs, references and
    the measured residual (true minus prior dynamics) to <paths.data_dir>/<experiment>/collect<variant>.mcap, the
    training data of `gpmpc train`.
  train: >-
    Fits the residual GP (gp=exact|fitc|vfe|svgp) to the experiment's collect log and writes the artifact
    <paths.data_dir>/<experiment>/gp_<method><variant>.npz (hyperparameters, inducing inputs, posterior, provenance)
    and its training log; eval_on=<experiment> also reports held-out RMSE on another experiment's collect log.
  cv: >-
    K-fold time-block cross-validation on the experiment's collect log: compares GP methods (cv.methods) and sweeps
    the number of inducing points (cv.inducing), writing results/<experiment>/cv_*.csv and the CV figures.
  evaluate: >-
    Runs one controller (controller=linear_mpc|gp_mpc|nmpc) in closed loop on the experiment's reference and logs
    the run (tracking, GP prediction, solver timings, QP status) to
    <paths.results_dir>/<experiment>/<controller><variant>.mcap; exits 3 above max_qp_failure_share.
  tabulate: >-
    Reads the evaluation logs of the experiments in tabulate.experiments and writes results/tables.md and
    results/tables.csv (the thesis' tables with its values beside ours) and the figures in results/figures/; logs
    written with another config are refused unless tabulate.allow_config_mismatch=true.
  aggregate: >-
    Gathers the runs of one sweep folder (aggregate.sweep, written by `gpmpc <stage> -m ...`) or a glob of logs into
    results/aggregate/runs.csv (and .parquet), a grouped summary.csv and failed.csv.
  study: >-
    Generalisation study (issue 21): reads the evaluation logs of every system, controller, variant and reference
    seed of study.* (written by `make study`: GP-MPC with the GP of the training trajectory, linear MPC and NMPC on
    seeded random held-out references) and writes results/study/runs.csv (one row per run, missing runs listed),
    summary.csv (median/IQR RMSE, ratios to linear MPC per reference, win rate, chatter, QP failures, step time)
    and box/CDF figures of the RMSE ratios.
  bench: >-
    Benchmarks: `gpmpc bench solver` times linear MPC, GP-MPC and NMPC per step (results/bench/solver.json);
    `gpmpc bench gp` compares GP training methods by cross-validation (results/bench/gp_training.json).

template: |-
  ${hydra.help.app_name}: ${hydra.help.stages.${hydra.job.name}}

  usage: ${hydra.help.app_name} [key=value ...]        one run
         ${hydra.help.app_name} -m key=a,b [key=...]   a sweep (Hydra multirun; any Hydra sweep syntax, any launcher)

  == Config groups (group=option) ==
  $APP_CONFIG_GROUPS

  Every setting is documented in its file under conf/. Print the composed config with
  `${hydra.help.app_name} [overrides] --cfg job` (one part: add `--package gp`); Hydra's own flags: --hydra-help.
