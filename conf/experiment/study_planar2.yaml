# @package _global_
# Generalisation study (issue 21; `make study`, `gpmpc study`): experiment planar2_train with a seeded random held-out
# reference (conf/trajectory/random_planar.yaml; the robot starts on it at rest) instead of the thesis' one.
# GP-MPC uses the GP trained on planar2_train's single training trajectory, as the thesis did (the thesis-style
# baseline). Runs are keyed by the reference seed, e.g.
#   gpmpc evaluate experiment=study_planar2 controller=gp_mpc trajectory.seed=3 'paths.variant=_r${trajectory.seed}'
defaults:
  - planar2_train           # everything else as the training experiment: robot, limits, sim, tuning, gp
  - override /trajectory: random_planar
  - _self_

experiment:
  name: study_planar2
  duration: 8.0  # T [s] of every study run (800 samples at 10 ms): short, so that `make study` fits its budget
  collect_duration: null  # not collected: GP-MPC uses the GP of gp_source
  gp_source: planar2_train  # GP-MPC uses the GP trained on this experiment's collected data ...
  gp_variant: ""  # ... of its default run (data/planar2_train/gp_<method>.npz) for every reference seed
