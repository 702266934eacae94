# NMPC with the prior forward dynamics (C.4) and torque input, eq. (5.6); ERK4 over t_s; SQP-RTI (Algorithm 2).
# Its input is the joint TORQUE: the closed loop applies it directly (no inverse dynamics (5.1)), so /control/u
# logs torques [N m] for this controller.
name: nmpc
needs_gp: false
mpc:
  _target_: gpmpc.control.nmpc.NMPC
  ts: ${sim.control_period}   # sampling time t_s [s]
  horizon: 24                 # N
  prior_model: ${robot.prior_model}  # the model the NMPC plans with (never the true model)
  rk4_steps: 1                # ERK4 sub-steps per t_s
  q_weight: [100.0, 100.0]    # Q as in linear_mpc
  qd_weight: [10.0, 10.0]
  r_qdd_weight: [1.0, 1.0]    # R_u on the forward-dynamics acceleration (= R of linear_mpc)
  r_tau_weight: [1.0e-6, 1.0e-6]  # R_tau on the torque (small: it also penalises the gravity-holding torque)
  tau_max: [250.0, 100.0]     # |tau| bound [N m]; not in the thesis for the planar arm (Table 6.7 is the UR10e):
                              # above the prior gravity load (~112 / 31 N m) plus 8 rad/s^2 acceleration
  terminal_scale: 20.0        # P = 20 Q (thesis §6.2 NMPC)
  qp_solver: hpipm            # osqp | hpipm; hpipm: 0.99 vs 1.76 ms median per step (gpmpc bench solver)
  hpipm:
    inf: 1.0e4
    hpipm: {mode: speed, iter_max: 100, res_g_max: 1.0e-8, res_b_max: 1.0e-8, res_d_max: 1.0e-8, res_m_max: 1.0e-8}
  soft_state: null            # null: hard state bounds; {l1: 1.0e3, l2: 10.0}: soft (5.16-5.17), osqp only
  codegen:
    enabled: true             # generated C linearisation: 0.68 vs 0.99 ms per step; ~12 s gcc once, then cached
    cache_dir: .cache/gpmpc/codegen
    compiler: gcc
    flags: [-O2]
  qp:                         # OSQP settings
    eps_abs: 1.0e-5
    eps_rel: 1.0e-5
    max_iter: 4000
    rho: 0.5
    polish: false
    warm_starting: true
    adaptive_rho: true
