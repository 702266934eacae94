# @package _global_
# Generalisation study (issue 21; `make study`, `gpmpc study`): experiment space_joint with a seeded random held-out
# reference (conf/trajectory/random_space_fourier.yaml; the robot starts on it at rest) instead of the thesis' one.
# GP-MPC uses the GP trained on space_joint's single training trajectory, as the thesis did (the thesis-style
# baseline). Runs are keyed by the reference seed, e.g.
#   gpmpc evaluate experiment=study_space_joint controller=gp_mpc trajectory.seed=3 'paths.variant=_r${trajectory.seed}'
defaults:
  - space_joint           # everything else as the training experiment: robot, limits, sim, tuning, gp
  - override /trajectory: random_space_fourier
  - _self_

experiment:
  name: study_space_joint
  duration: 5.0  # T [s] of every study run (500 samples at 10 ms): short, so that `make study` fits its budget
  collect_duration: null  # not collected: GP-MPC uses the GP of gp_source
  gp_source: space_joint  # GP-MPC uses the GP trained on this experiment's collected data ...
  gp_variant: ""  # ... of its default run (data/space_joint/gp_<method>.npz) for every reference seed
