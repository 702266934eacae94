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
  horizon: ${tuning.horizon}
  # How the weights enter the OCP (conf/tuning/): acados = every stage term (tracking, input, jerk, slack
  # penalties) x t_s and the terminal x 1, as acados' default cost scaling in the thesis' solver; as_written =
  # every weight as written. The thesis experiments use acados (their weights were tuned in acados).
  cost_convention: ${tuning.cost_convention}
  q_weight: ${tuning.q_weight}    # Q block for joint angles (conf/tuning/)
  qd_weight: ${tuning.qd_weight}  # Q block for joint velocities
  r_weight: ${tuning.r_weight}    # R on the acceleration input
  terminal: riccati
  epsilon: ${tuning.epsilon}      # constraint-violation probability of each two-sided bound
  tighten: true               # apply the chance-constraint tightening (4.51) on q and qd
  include_process_noise: true # add the GP noise variance Sigma_w to the propagated covariance
  # Largest share of each state box's half-width the tightening may take: a GP with a huge variance narrows the box
  # to (1 - margin_cap) of its width instead of a point; a QP infeasible with the margins is then solved once more
  # without them for that step (status solved_untightened in /solver/stats) instead of replaying a stale plan.
  margin_cap: 0.9
  # Variance gate of the GP's mean correction (issue 21): null = off (the GP's mean as it is). {power: p >= 1,
  # floor: f in [0, 1)} plans with d_j = w_j mu_j, w_j = clip((1 - sigma_j^2/sigma_f,j^2)/(1 - f), 0, 1)^p per output
  # (sigma_j^2 the latent variance at z = [q, qd, u], sigma_f,j^2 the prior signal variance): 1 on well-explained
  # data (relative variance <= f), 0 where the GP extrapolates. The tightening keeps the GP's variance
  # (gpmpc/control/variance_gate.py). e.g. controller.mpc.variance_gate='{power: 2, floor: 0.05}'
  variance_gate: null
  # Online update (issue 21): null = off. {size: W, stride: s} keeps the last W measured residuals of the planning
  # GP (one every s control periods, y = pinv(B_d)(x_k+1 - A x_k - B u_k) - mu(z_k), 4.33) and adds their GP
  # posterior mean, with the trained GP's own kernel and noise, to the OCP's mean dynamics; recomputed after every new
  # point (inside the reported preparation time), the dictionary enters the OCP as stage parameters
  # (gpmpc/control/online_gp.py). The tightening keeps the trained GP's variance. Task space: after the pose rows.
  # e.g. controller.mpc.online='{size: 20, stride: 1}'
  online: null
  # QP back end: riccati (default; our interior-point method on a Riccati recursion generated for the OCP's sizes,
  # gpmpc/ocp/qp/riccati.py) | hpipm (HPIPM's C API on the OCP stage structure, native soft constraints;
  # gpmpc/ocp/qp/hpipm_native.py) | hpipm_casadi (HPIPM through CasADi's conic interface) | osqp. riccati vs hpipm,
  # UR10e GP-MPC median per step: 0.85 vs 1.31 ms (gpmpc bench solver, same run). hpipm vs osqp per step: planar2
  # 0.49 vs 0.52 ms, UR10e 4.5 vs 5.9 ms before warm_start 2 (OSQP refactorises its KKT matrix whenever the
  # linearisation changes). Without a C compiler riccati and hpipm fall back to hpipm_casadi (with a warning).
  qp_solver: riccati
  hpipm:                      # interior-point settings, used by riccati, hpipm and hpipm_casadi
    inf: 1.0e4                # hpipm_casadi only: infinite bounds are replaced by +-inf (hpipm masks them out)
    # warm_start 2: primal guess = the shifted plan plus the previous solve's multipliers (hpipm only; hpipm_casadi
    # uses 1). Median IPM iterations on the UR10e 7 -> 3 (QP 2.24 -> 1.00 ms), same closed loop to 2e-11 (gpmpc bench
    # solver). A warm_start 2 solve that is not converged after warm_iter_max iterations is repeated from the primal
    # guess alone. mode speed checks the residuals (speed_abs with warm_start 2 is refused: it returns the guess).
    # riccati reads the same keys (ric_alg: 0 or -1 only) plus its own, with defaults in gpmpc/ocp/qp/riccati.py
    # (DEFAULT_RICCATI_SETTINGS): mu0, t_min (cold start t * lam and smallest slack), tau (fraction to the boundary,
    # -> 1 as the complementarity falls), sigma (centring without pred_corr), flags (its compiler flags,
    # default [-O3, -march=native]: this CPU's vector unit; the build cache is keyed by the CPU it was built for),
    # split: states and inputs that no stage matrix couples (e.g. the joints of linear_mpc's feedback-linearised arm;
    # GP-MPC and NMPC couple every joint: one block; gpmpc/ocp/qp/riccati_blocks.py) get: blocks (default) one small
    # Riccati recursion each inside the one interior-point method, the same iterates as without (bit-identical without
    # FMA); qps, where the QP's matrices are constant (joint-space linear MPC), one QP each with its own iterations and
    # its own tolerances (stricter than the whole QP's, so the closed loop differs at the tolerance; faster tail,
    # riccati_split.py); none the full recursion.
    # res_*_max 1e-5: the thesis' "KKT tolerance 1e-5" (§6.1; acados' qp_tol sets all four). Before: 1e-8. On held-out
    # references (trajectory.seed=999, 4 s; study_ur10e_joint and study_planar2, GP-MPC and NMPC) 1e-5 changed no
    # RMSE by more than 6e-5 relative and cut the UR10e feedback median from 0.41 to 0.33 ms (GP-MPC), 0.31 to 0.22 ms
    # (NMPC). The same values in linear_mpc.yaml and nmpc.yaml.
    hpipm: {mode: speed, warm_start: 2, warm_iter_max: 20, iter_max: 100, res_g_max: 1.0e-5, res_b_max: 1.0e-5, res_d_max: 1.0e-5, res_m_max: 1.0e-5,
            mu0: 1.0, t_min: 1.0, tau: 0.995, sigma: 0.1, flags: [-O3, -march=native], split: blocks}  # riccati only
  jerk_weight: ${tuning.jerk_weight}  # S of the jerk cost ||(u_i - u_{i-1})/t_s||_S^2 by input-rate augmentation (§5.1.2); null = none
  # Task-space pose-error cost (5.14/5.15) replacing the joint tracking, with the prior kinematics; null = joint
  # space. {pose_weight: (6,), terminal_scale: P = scale Q}, set by conf/tuning/ur10e_task.yaml.
  task_space: ${oc.select:tuning.task_space,null}
  soft_state: ${tuning.soft_state}  # null: hard state bounds; {l1, l2}: soft q/qd bounds, slack penalties (5.16-5.17)
  codegen:                    # C code generation of the linearisation (gpmpc/ocp/codegen.py)
    # true: gcc shared library loaded with casadi.external (cached by a hash of the OCP, GP included: each newly
    # trained GP compiles once); false: CasADi VM. Measured (gpmpc bench solver, 2 cores): UR10e VFE M~ = 40
    # 1.70 vs 4.43 ms per step (cold compile 9.3 s).
    enabled: true
    cache_dir: null           # null: per-user (~/.cache/gpmpc/codegen), owner-only; libraries verified (gpmpc/ocp/build_cache.py)
    compiler: gcc             # a C compiler by name or path: gcc, cc or clang (optionally versioned)
    # optimisation/target/warning/macro flags only (-O*, -march=, -m*, -f*, -W*, -D*, -g, -std=). -march=native: this
    # CPU's vector and FMA instructions (the cache key holds what it resolves to, so a shared cache never loads another
    # CPU's build); measured (gpmpc bench solver, 2 cores) against [-O2]: NMPC UR10e 0.622 -> 0.513 ms per step,
    # space3 0.334 -> 0.276 ms, planar2 and GP-MPC unchanged
    flags: [-O2, -march=native]
    inline_limit: 20000       # stages above this many inlined instructions are looped over in the C (gcc time)
    split_instructions: 30000 # a looped stage above this many operations is generated as a chain of smaller C functions (null: never split)
    unit_lines: 5000          # a generated C function above this many lines is its own translation unit, compiled in parallel (null: one unit)
  qp:                         # OSQP settings, as for linear_mpc
    eps_abs: 1.0e-5
    eps_rel: 1.0e-5
    max_iter: 4000
    rho: 0.5                  # initial ADMM step; fewer iterations than OSQP's 0.1 here (gpmpc bench solver)
    polish: false
    warm_starting: true
    adaptive_rho: true
