# Controller tuning of the planar-arm experiments (thesis Table 6.4; NMPC §6.2 conventions). Every controller config
# (conf/controller/*.yaml) takes its weights from this node, so one experiment file selects one tuning for all.
horizon: 24                 # N
q_weight: [100.0, 100.0]    # Q block for joint angles (Q = blkdiag(100 I, 10 I))
qd_weight: [10.0, 10.0]     # Q block for joint velocities
r_weight: [1.0, 1.0]        # R on the acceleration input (linear MPC, GP-MPC)
jerk_weight: null           # S on the input rate (u_i - u_{i-1}) / t_s (§5.1.2); null = no jerk cost
epsilon: 0.0456             # GP-MPC constraint-violation probability of each two-sided bound (2 sigma)
soft_state: null            # hard state bounds
nmpc:
  r_qdd_weight: [1.0, 1.0]        # R_u on the forward-dynamics acceleration (= R of linear_mpc)
  r_tau_weight: [1.0e-6, 1.0e-6]  # R_tau on the torque (small: it also penalises the gravity-holding torque)
  # |tau| bound [N m]; not in the thesis for the planar arm (Table 6.7 is the UR10e): above the prior gravity
  # load (~112 / 31 N m) plus 8 rad/s^2 acceleration
  tau_max: [250.0, 100.0]
  terminal_scale: 20.0            # P = 20 Q (thesis §6.2 NMPC)
