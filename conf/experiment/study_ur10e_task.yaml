# @package _global_
# Generalisation study (issue 21; `make study`, `gpmpc study`): experiment ur10e_task with a seeded random held-out
# reference (conf/trajectory/random_trefoil3d.yaml; the robot starts on it at rest) instead of the thesis' one.
# GP-MPC uses the GP trained on ur10e_task's single training trajectory, as the thesis did (the thesis-style
# baseline). Runs are keyed by the reference seed, e.g.
#   gpmpc evaluate experiment=study_ur10e_task controller=gp_mpc trajectory.seed=3 'paths.variant=_r${trajectory.seed}'
defaults:
  - ur10e_task           # everything else as the training experiment: robot, limits, sim, tuning, gp
  - override /trajectory: random_trefoil3d
  - _self_

experiment:
  name: study_ur10e_task
  duration: 5.0  # T [s] of every study run (333 samples at 15 ms): short, so that `make study` fits its budget
  collect_duration: null  # not collected: GP-MPC uses the GP of gp_source
  gp_source: ur10e_task  # GP-MPC uses the GP trained on this experiment's collected data ...
  gp_variant: ""  # ... of its default run (data/ur10e_task/gp_<method>.npz) for every reference seed
