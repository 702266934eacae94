# @package _global_
# UR10e task-space tracking of the 3-D trefoil knot with a fixed orientation (thesis §6.2.2, Tables 6.12-6.13) in
# PyBullet; the pose error (5.11-5.14) is the MPC cost. The GP (VFE, M~ = 40) is trained on a longer collected run.
defaults:
  - override /robot: ur10e
  - override /trajectory: trefoil3d
  - override /sim: pybullet
  - override /tuning: ur10e_task
  - override /gp: vfe     # VFE (the thesis used SVGP here; VFE/L-BFGS trains faster and is more accurate, §6.2.1.2)

sim:
  control_period: 0.015   # t_s = 15 ms (Table 6.12); PyBullet steps at sim.dt = 5 ms

robot:
  limits:                 # controller limits of Table 6.12
    q_max: [6.283185307179586, 6.283185307179586, 6.283185307179586, 6.283185307179586, 6.283185307179586,
            6.283185307179586]          # 2 pi [rad]
    qd_max: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]       # [rad/s]
    qdd_max: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]  # [rad/s^2]

gp:
  num_inducing: 40        # M~ = 40 (§6.2.2.2)
  # Two fits (k-means and a seeded random subset of inducing inputs), per output the higher VFE bound: a single
  # k-means start stopped in a poorer local optimum on outputs 5-6 (ur10e_joint, seed 0: GP-MPC RMSE_pred 3.97e-3
  # with one start, 2.01e-3 with two; measured with the earlier, noisier bound evaluation). Doubles the training time.
  restarts: 2

# Task-space linear MPC: the pose-error residual changes its Hessian every step, so OSQP refactorises its KKT
# matrix each time and occasionally needs many ADMM iterations (ur10e_task: 2.27 ms per step over the first 300,
# p99 of the run ~100 ms); HPIPM with warm_start 2: 1.05 ms, 2 iterations (measured). GP-MPC and NMPC use it anyway.
controller:
  mpc:
    qp_solver: hpipm

experiment:
  name: ur10e_task
  duration: 30.0          # T [s] of every evaluation run (2000 samples at 15 ms)
  # `gpmpc collect` runs this long instead, so that the GP training set has the thesis' ~6000 samples (90 s at
  # 15 ms: the trefoil repeats every 8 pi s ~ 25 s, so the longer run revisits the same path). null = duration.
  collect_duration: 90.0
  q0_deg: [80.0, -120.0, -100.0, -50.0, 70.0, 0.0]   # q0 (Table 6.12)
  qd0: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  gp_source: ur10e_task
