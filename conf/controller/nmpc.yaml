# NMPC with the prior forward dynamics (C.4) and torque input, eq. (5.6); ERK4 over t_s; SQP-RTI (Algorithm 2).
# Its input is the joint TORQUE: the closed loop applies it directly (no inverse dynamics (5.1)), so /control/u
# logs torques [N m] for this controller.
name: nmpc
needs_gp: false
needs_model: true    # the constructor gets the robot's prior dynamics object (prior_model=...)
mpc:
  _target_: gpmpc.control.nmpc.NMPC
  ts: ${sim.control_period}   # sampling time t_s [s]
  horizon: ${tuning.horizon}   # N (conf/tuning/<experiment>.yaml)
  # How the weights enter the OCP (conf/tuning/): acados = every stage term (tracking, input, jerk, slack
  # penalties) x t_s and the terminal x 1, as acados' default cost scaling in the thesis' solver; as_written =
  # every weight as written. The thesis experiments use acados (their weights were tuned in acados).
  cost_convention: ${tuning.cost_convention}
  rk4_steps: 1                # ERK4 sub-steps per t_s
  q_weight: ${tuning.q_weight}    # Q block for joint angles (conf/tuning/)
  qd_weight: ${tuning.qd_weight}  # Q block for joint velocities
  r_qdd_weight: ${tuning.nmpc.r_qdd_weight}   # R_u on the forward-dynamics acceleration
  r_tau_weight: ${tuning.nmpc.r_tau_weight}   # R_tau on the torque
  tau_max: ${tuning.nmpc.tau_max}             # |tau| bound [N m]
  terminal_scale: ${tuning.nmpc.terminal_scale}  # P = terminal_scale Q
  # QP back end: riccati (default; our generated Riccati interior-point solver, gpmpc/ocp/qp/riccati.py, options as
  # in gp_mpc.yaml) | hpipm (HPIPM's C API, native soft constraints) | hpipm_casadi (through CasADi's conic interface,
  # slacks as extra stage inputs) | osqp. UR10e NMPC median per step: riccati 0.79 ms vs hpipm 1.22 ms (gpmpc bench
  # solver, same run); earlier: hpipm 1.0 ms vs hpipm_casadi 1.4 ms QP per step
  qp_solver: riccati
  hpipm:
    inf: 1.0e4                # hpipm_casadi only (hpipm masks infinite bounds out)
    # mode speed + warm_start 2 (the shifted plan and the previous solve's slacks and multipliers): riccati needs 3
    # instead of 5 IPM iterations per step on a held-out UR10e reference (study_ur10e_joint, trajectory.seed=999, 4 s;
    # feedback median 0.28 vs 0.42 ms) and the same 3 on planar2 (study_planar2, seed 999). Before: speed_abs +
    # warm_start 1, which for HPIPM gave 4 vs 6 iterations on planar2 with an identical closed-loop tracking cost;
    # with HPIPM warm_start 2 saves iterations on the UR10e (QP 0.97 -> 0.62 ms) but costs on planar2
    # (0.11 -> 0.16 ms). speed_abs with warm_start 2 is refused (it would return the guess unchanged).
    hpipm: {mode: speed, warm_start: 2, iter_max: 100, res_g_max: 1.0e-5, res_b_max: 1.0e-5, res_d_max: 1.0e-5, res_m_max: 1.0e-5,
            mu0: 1.0, t_min: 1.0, tau: 0.995, sigma: 0.1, flags: [-O3, -march=native], split: blocks}  # riccati only
  jerk_weight: null           # input-rate cost on the torque (not used by the thesis' NMPC)
  # Task-space pose-error cost (5.14/5.15) replacing the joint tracking, with the prior kinematics; null = joint
  # space. {pose_weight: (6,), terminal_scale: P = scale Q}, set by conf/tuning/ur10e_task.yaml.
  task_space: ${oc.select:tuning.task_space,null}
  soft_qdd: ${oc.select:tuning.nmpc.soft_qdd,null}  # null: qdd not bounded; {l1, l2}: soft |qdd| <= qdd_max (5.6e)
  soft_state: ${oc.select:tuning.nmpc.soft_state,null}  # null: hard q/qd bounds (HPIPM soft state bounds cost ~2.7 ms/step on the UR10e)
  codegen:
    enabled: true             # generated C linearisation: 0.68 vs 0.99 ms per step; ~12 s gcc once, then cached
    cache_dir: null           # null: per-user (~/.cache/gpmpc/codegen), owner-only; libraries verified (gpmpc/ocp/build_cache.py)
    compiler: gcc             # a C compiler by name or path: gcc, cc or clang (optionally versioned)
    # optimisation/target/warning/macro flags only (-O*, -march=, -m*, -f*, -W*, -D*, -g, -std=). -march=native: this
    # CPU's vector and FMA instructions (the cache key holds what it resolves to, so a shared cache never loads another
    # CPU's build); measured (gpmpc bench solver, 2 cores) against [-O2]: NMPC UR10e 0.622 -> 0.513 ms per step,
    # space3 0.334 -> 0.276 ms, planar2 and GP-MPC unchanged
    flags: [-O2, -march=native]
    # stages whose N inlined copies exceed this many SX instructions are looped over (one copy in the C file):
    # space manipulator NMPC gcc 142 s -> 6 s and 1.28 -> 0.92 ms per step (gpmpc bench solver, measured)
    inline_limit: 20000
    # a looped stage of more SX operations than this is generated as a chain of smaller C functions (the same
    # operations, the same results): UR10e NMPC cold compile 32.7 -> 17.8 s at -O2, its stage call ~13 us slower
    # (measured); null: never split
    split_instructions: 30000
    # a generated C function of more lines than this is compiled as a translation unit of its own, all units at once
    # on the CPUs the process may use (gpmpc/ocp/c_units.py; the same operations, the closed loop bit-identical):
    # UR10e NMPC cold compile (gpmpc bench solver setup_s, 2 cores, same session) 23.3 -> 16.4 s; null: one unit
    unit_lines: 5000
  qp:                         # OSQP settings
    eps_abs: 1.0e-5
    eps_rel: 1.0e-5
    max_iter: 4000
    rho: 0.5
    polish: false
    warm_starting: true
    adaptive_rho: true
