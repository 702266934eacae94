# Controller tuning of the space-manipulator task-space experiment (thesis Table D.3, Appendix D.2): position-only
# tracking of the Lissajous curve (D.1) in the inertial frame, base pose held constant over the horizon (5.46).
horizon: 20                          # N
q_weight: [0.0, 0.0, 0.0]            # no joint-space tracking: the position error is the cost
qd_weight: [0.0, 0.0, 0.0]
r_weight: [1.0, 1.0, 1.0]            # R = I_3
jerk_weight: [0.1, 0.1, 0.1]         # S = 1e-1 I_3 (GP-MPC)
linear_mpc_jerk_weight: [0.1, 0.1, 0.1]  # as space_joint: the thesis used S for the linear MPC too (§6.4.1)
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
