# Controller tuning of the space-manipulator task-space experiment (thesis Table D.3, Appendix D.2): position-only
# tracking of the Lissajous curve (D.1) in the inertial frame, base pose held constant over the horizon (5.46).
horizon: 20                          # N
q_weight: [0.0, 0.0, 0.0]            # no joint-space tracking: the position error is the cost
qd_weight: [0.0, 0.0, 0.0]
r_weight: [1.0, 1.0, 1.0]            # R = I_3
# No jerk cost. Table D.3's S = 1e-1 I_3 (with our ||(u_i - u_{i-1}) / t_s||_S^2) drives both feedback-linearised
# loops into a growing ~0.5 Hz q2/q3 oscillation: linear MPC RMSE_p 3.8e-2 m with it, 5.0e-3 m without (seed 0,
# measured); with S = 1e-3 I_3 GP-MPC still reaches only 1.3e-2 m against 5.2e-3 m without.
jerk_weight: null
linear_mpc_jerk_weight: null
epsilon: 0.0456
task_space:
  pose_weight: [1.0e3, 1.0e3, 1.0e3, 0.0, 0.0, 0.0]  # Q = 1e3 I_3 on position; orientation unweighted (position only)
  terminal_scale: 20.0                               # P = 20 Q (Table D.3)
soft_state: {l1: 1.0e3, l2: 1.0e4}
nmpc:
  r_qdd_weight: [1.0e-2, 1.0e-2, 1.0e-2]  # R_NMPC = blkdiag(1e-2 I_3 (qdd), ...
  r_tau_weight: [1.0e-3, 1.0e-3, 1.0e-3]  # ... 1e-3 I_3 (tau))
  tau_max: [10.0, 10.0, 10.0]             # Table 6.18 [N m]
  terminal_scale: 20.0
  soft_qdd: {l1: 1.0e2, l2: 1.0e3}
