# Feedback-linearisation linear MPC, eq. (5.5) (Table 6.4). Torque from the prior inverse dynamics (5.1).
name: linear_mpc
needs_gp: false
mpc:
  _target_: gpmpc.control.linear_mpc.LinearMPC
  ts: ${sim.control_period}   # sampling time t_s [s]
  horizon: ${tuning.horizon}   # N (conf/tuning/<experiment>.yaml)
  # How the weights enter the OCP (conf/tuning/): acados = every stage term (tracking, input, jerk, slack
  # penalties) x t_s and the terminal x 1, as acados' default cost scaling in the thesis' solver; as_written =
  # every weight as written. The thesis experiments use acados (their weights were tuned in acados).
  cost_convention: ${tuning.cost_convention}
  q_weight: ${tuning.q_weight}    # Q block for joint angles (conf/tuning/)
  qd_weight: ${tuning.qd_weight}  # Q block for joint velocities
  r_weight: ${tuning.r_weight}    # R on the acceleration input
  terminal: riccati           # terminal weight P from the discrete Riccati equation (3.7)
  # QP back end: riccati (default; our interior-point method on a Riccati recursion generated for the OCP's sizes,
  # gpmpc/ocp/qp/riccati.py) | hpipm (HPIPM's C API, the QP solver of the thesis' acados set-up) | osqp (ADMM, see
  # qp:) | hpipm_casadi (CasADi conic). riccati and hpipm solve the same QP to the same tolerances; riccati runs one
  # Riccati recursion per joint (hpipm.split: blocks; qps: one QP per joint, see gp_mpc.yaml). UR10e linear MPC with
  # its bounds active (make bench, one run, 2 cores): median / p99 0.163 / 0.409 ms (split: blocks), 0.151 / 0.242
  # ms (qps), HPIPM 0.554 / 4.17 ms. In joint space
  # unconstrained_first solves the QP exactly without a solver call whenever no bound is active, whichever back end
  # is chosen. In task space the pose-error Hessian changes every step: OSQP refactorises its KKT matrix each time
  # (ur10e_task: 2.27 ms per step over the first 300, p99 of the run ~100 ms) where HPIPM with warm_start 2 took
  # 1.05 ms, 2 iterations (measured with gpmpc bench solver).
  qp_solver: riccati
  hpipm:                      # interior-point settings of riccati, hpipm, hpipm_casadi (gp_mpc.yaml explains them)
    inf: 1.0e4                # infinite bounds are replaced by +-inf (keep it above every finite bound)
    hpipm: {mode: speed, warm_start: 2, warm_iter_max: 20, iter_max: 100, res_g_max: 1.0e-5, res_b_max: 1.0e-5, res_d_max: 1.0e-5, res_m_max: 1.0e-5,
            mu0: 1.0, t_min: 1.0, tau: 0.995, sigma: 0.1, flags: [-O3, -march=native], split: blocks}  # riccati only
  jerk_weight: ${oc.select:tuning.linear_mpc_jerk_weight,null}  # jerk cost S (input-rate augmentation, §5.1.2); the thesis used it for GP-MPC only, except on the space manipulator (conf/tuning/space_*.yaml)
  # Task-space pose-error cost (5.14/5.15) replacing the joint tracking, with the prior kinematics; null = joint
  # space. {pose_weight: (6,), terminal_scale: P = scale Q}, set by conf/tuning/ur10e_task.yaml.
  task_space: ${oc.select:tuning.task_space,null}
  soft_state: ${tuning.soft_state}  # null: hard state bounds; {l1, l2}: soft q/qd bounds, slack penalties (5.16-5.17)
  codegen:                    # C code generation of the linearisation (gpmpc/ocp/codegen.py)
    enabled: false            # true: gcc shared library loaded with casadi.external; false: CasADi VM
    cache_dir: null           # null: per-user (~/.cache/gpmpc/codegen), owner-only; libraries verified (gpmpc/ocp/build_cache.py)
    compiler: gcc             # a C compiler by name or path: gcc, cc or clang (optionally versioned)
    # optimisation/target/warning/macro flags only (-O*, -march=, -m*, -f*, -W*, -D*, -g, -std=). -march=native: this
    # CPU's vector and FMA instructions (the cache key holds what it resolves to, so a shared cache never loads another
    # CPU's build); measured (gpmpc bench solver, 2 cores) against [-O2]: NMPC UR10e 0.622 -> 0.513 ms per step,
    # space3 0.334 -> 0.276 ms, planar2 and GP-MPC unchanged
    flags: [-O2, -march=native]
  # Solve the equality-constrained QP (one sparse LU solve of a KKT system factorised once) and skip the QP solver
  # when its minimiser violates no bound: exact (it is then the QP solution). Joint space only (task space changes
  # the Hessian each step, where it is ignored).
  unconstrained_first: true
  qp:                         # OSQP settings (names of osqp 1.x; see gpmpc/ocp/qp/osqp_.py for defaults)
    eps_abs: 1.0e-5           # thesis: KKT tolerance 1e-5
    eps_rel: 1.0e-5
    max_iter: 4000
    rho: 0.5                  # initial ADMM step; fewer iterations than OSQP's 0.1 here (gpmpc bench solver)
    polish: false
    warm_starting: true
    adaptive_rho: true
