# GP-MPC, eq. (5.9): mean dynamics with the GP disturbance, covariance propagated along the shifted previous
# solution (4.42-4.44), chance constraints tightened with (4.51); solved by SQP-RTI (Algorithm 2).
name: gp_mpc
needs_gp: true
# Refuse GPs whose prediction sums over more points than this (an exact GP on N = 1000 samples would put a
# ~10^6-node expression into the OCP: minutes to build, gigabytes of memory).
max_gp_support: 200
mpc:
  _target_: gpmpc.control.gp_mpc.GPMPC
  ts: ${sim.control_period}
  horizon: 24
  q_weight: [100.0, 100.0]
  qd_weight: [10.0, 10.0]
  r_weight: [1.0, 1.0]
  terminal: riccati
  epsilon: 0.0456             # constraint-violation probability of the two-sided bounds (2 sigma)
  tighten: true               # apply the chance-constraint tightening (4.51) on q and qd
  include_process_noise: true # add the GP noise variance Sigma_w to the propagated covariance
  qp_solver: osqp             # QP back end: osqp (default) | hpipm (CasADi conic, OCP stage structure)
  hpipm:                      # HPIPM settings, used when qp_solver: hpipm (see gpmpc/ocp/qp/hpipm_.py)
    inf: 1.0e4                # infinite bounds are replaced by +-inf (keep it above every finite bound)
    hpipm: {mode: speed, iter_max: 100, res_g_max: 1.0e-8, res_b_max: 1.0e-8, res_d_max: 1.0e-8, res_m_max: 1.0e-8}
  soft_state: null            # null: hard state bounds; {l1: 1.0e3, l2: 10.0}: soft (5.16-5.17), osqp only
  codegen:                    # C code generation of the linearisation (gpmpc/ocp/codegen.py)
    enabled: false            # true: gcc -O2 shared library loaded with casadi.external; false: CasADi VM
    cache_dir: .cache/gpmpc/codegen  # libraries keyed by a hash of the function + compiler flags
    compiler: gcc
    flags: [-O2]
  qp:                         # OSQP settings, as for linear_mpc
    eps_abs: 1.0e-5
    eps_rel: 1.0e-5
    max_iter: 4000
    rho: 0.5                  # initial ADMM step; fewer iterations than OSQP's 0.1 here (gpmpc bench solver)
    polish: false
    warm_starting: true
    adaptive_rho: true
