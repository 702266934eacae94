# Root configuration shared by every stage (`gpmpc collect|train|evaluate|tabulate|bench ...`).
# Override any knob on the command line, e.g. `gpmpc evaluate experiment=planar2_test controller=gp_mpc seed=3`.
# Groups mirror the code: robot/ trajectory/ controller/ gp/ sim/ experiment/.
defaults:
  - gpmpc_schema            # types of the settings below (gpmpc/config_schema.py): a wrong type or key fails at once
  - robot: planar2          # robot model (true + prior parameters, limits)
  - trajectory: trefoil     # task-space reference curve
  - controller: linear_mpc  # controller used by `collect` and `evaluate`
  - gp: svgp                # GP method used by `train` and by controller=gp_mpc
  - sim: erk4               # simulator back end
  - tabulate: default       # which experiments/controllers `tabulate` gathers
  - bench: solver           # what `gpmpc bench` measures
  - cv: default             # what `gpmpc cv` cross-validates (methods compared, M~ sweep, folds)
  - aggregate: default      # what `gpmpc aggregate` reads (a sweep folder or a glob of logs) and groups by
  - study: default          # what `gpmpc study` reads: the generalisation study's systems, controllers, seeds
  - tuning: planar2         # controller weights/horizon of the scenario (set by the experiment file)
  - experiment: planar2_train  # global override file selecting the scenario
  - override hydra/help: gpmpc      # `gpmpc <stage> --help`: what the stage does, its groups (conf/hydra/help/)
  - override hydra/job_logging: stdout  # log to the console only: no <stage>.log files in the working directory
  - _self_

# Seed of every stochastic step (measurement noise, GP minibatches and inducing-point init).
seed: 0

paths:
  data_dir: data        # collected datasets and trained GPs: <data_dir>/<experiment>/...
  results_dir: results  # closed-loop logs, tables, figures, benchmarks
  # Suffix appended to every file stem a stage reads and writes (collect log, GP artifact, evaluation log), so
  # that sweeps over other knobs do not overwrite each other; use the same variant through a whole chain, e.g.
  # `gpmpc collect -m seed=0,1 'paths.variant=_s\${seed}'`, then train/evaluate with the same sweep.
  variant: ""

collect:
  # Std of seeded white noise added to the MPC's acceleration command while collecting [rad/s^2] (0 = thesis).
  # Closed-loop data without it make u a function of the disturbance it compensates (u ~ qdd_ref - d), so a GP
  # learns the spurious d ~ -u and GP-MPC believes its input has no effect; a small dither identifies dd/du.
  excitation_std: 1.0

# Settings of every experiment that differ from the thesis' printed values (gathered into results/tables.md by
# `gpmpc tabulate`; each config group lists its own beside the value: field, file, thesis, reason).
deviations:
  - field: collect.excitation_std
    file: conf/config.yaml
    thesis: "no excitation: the collecting linear MPC's own input (§6.1.1)"
    reason: "without it the collected u is a function of the state it compensates and the GP cannot learn how the disturbance depends on u, which GP-MPC differentiates: on planar2_train the trained GP's dd/du is off by a median 18x the true one's norm (||error||_F 6.4 vs ||dd/du||_F 0.32) without, 1.5 % with 1 rad/s^2 (`python tools/measure_excitation.py`, true Jacobian from the simulated arm; no evaluation run)"

# A collect log whose recorded provenance (stage, experiment, robot, sampling time, joints, variant) is not what the
# reading stage (train, cv, train eval_on=, bench gp) expects is refused, and so is a GP artifact that controller=gp_mpc
# loads whose recorded training experiment, method or variant is not experiment.gp_source's, gp.method or the expected
# one; true uses it anyway, with a warning.
allow_foreign_inputs: false

# `gpmpc train` only: name of another experiment (e.g. planar2_test) whose collect log is used to report the trained
# GP's per-output held-out RMSE (stored in the artifact metadata and results/<experiment>/gp_<method>_eval_<other>.csv)
# and to draw the predicted-vs-true disturbance figure (Fig. 6.13) to results/figures/. null: no held-out evaluation.
eval_on: null

# `gpmpc train` only: train on the collect logs of these path variants of the experiment, their samples appended in
# this order, instead of on this run's own collect log (null). E.g. the GP of several random excitation
# trajectories (issue 21): `gpmpc collect -m experiment=ur10e_joint trajectory=random_ur10e_fourier
# trajectory.seed=100,101,102 'paths.variant=_x${trajectory.seed}'`, then `gpmpc train experiment=ur10e_joint
# 'train_collect_variants=["",_x100,_x101,_x102]' paths.variant=_multi` ("" = the default collect run).
train_collect_variants: null

# A collect or evaluate run whose share of failed QP steps (the step kept the shifted previous plan) exceeds this is
# still logged, but the stage exits with code 3 naming the share (`make` stops there); 1.0 accepts every run.
max_qp_failure_share: 0.05

# Print a progress line every this fraction of a closed-loop run (0 disables).
progress_every: 0.25

hydra:
  run:
    dir: .              # stages write to deterministic paths under paths.*, not to a Hydra run folder
  sweep:
    # One folder per sweep (time-stamped; name one with hydra.sweep.dir=results/multirun/<name>), holding Hydra's
    # multirun.yaml and index.jsonl: one record per job start and end (overrides, status, wall time, output), read
    # by `gpmpc aggregate`.
    dir: ${paths.results_dir}/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  callbacks:
    sweep_index:
      _target_: gpmpc.stages.sweep_index.SweepIndex
  output_subdir: null   # do not dump .hydra/ folders
  job:
    chdir: false
  job_logging:
    root:
      level: WARNING
    loggers:
      gpmpc.ocp.build_cache:  # one line before and after every compile of generated code (what, how long)
        level: INFO
    handlers:
      console:
        stream: ext://sys.stderr  # messages beside the progress lines, stdout left to --cfg and tables
  hydra_logging:
    root:
      level: WARNING
