# @package _global_
# UR10e joint-space tracking of the Fourier trajectory (thesis §6.2.1, Tables 6.9-6.11) in PyBullet, torque control,
# true model = ROS-Industrial UR10e with viscous joint damping, prior = last link mass/inertia doubled (Table 6.8).
# The collected linear-MPC run trains the GP (VFE, M~ = 40) that GP-MPC uses on the same trajectory.
defaults:
  - override /robot: ur10e
  - override /trajectory: ur10e_fourier
  - override /sim: pybullet
  - override /tuning: ur10e_joint
  - override /gp: vfe     # the thesis switched to VFE here: SVGP oscillated away from the training data (§6.2.1.2)

sim:
  control_period: 0.01    # t_s = 10 ms (Table 6.10); PyBullet steps at sim.dt = 5 ms

robot:
  limits:                 # controller limits of Table 6.10 (tighter than the hardware limits of Table 6.7)
    q_max: [6.283185307179586, 6.283185307179586, 6.283185307179586, 6.283185307179586, 6.283185307179586,
            6.283185307179586]          # 2 pi [rad]
    qd_max: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]       # [rad/s]
    qdd_max: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]  # [rad/s^2]

gp:
  num_inducing: 40        # M~ = 40 (§6.2.1.2)
  # Two fits (k-means and a seeded random subset of inducing inputs), per output the higher VFE bound: a single
  # k-means start stopped in a poorer local optimum on outputs 5-6 (ur10e_joint, seed 0: GP-MPC RMSE_pred 3.97e-3
  # with one start, 2.01e-3 with two; measured with the earlier, noisier bound evaluation). Doubles the training time.
  restarts: 2

experiment:
  name: ur10e_joint
  duration: 40.0          # T [s]: 4000 samples at t_s = 10 ms
  collect_duration: null  # `gpmpc collect` runs this long instead of duration (null = duration) [s]
  q0_deg: [100.0, -150.0, -50.0, -70.0, -70.0, 90.0]  # q0 (Table 6.10), also the centre of the Fourier trajectory
  qd0: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  gp_source: ur10e_joint  # GP-MPC uses the GP trained on this experiment's collected data
