# `gpmpc bench solver`: closed-loop RTI step timing of every listed controller on one experiment.
# Each controller's full config is composed here, so e.g. `bench.controllers.gp_mpc.mpc.horizon=30` works.
defaults:
  - /controller@controllers.linear_mpc: linear_mpc
  - /controller@controllers.gp_mpc: gp_mpc
  - /controller@controllers.nmpc: nmpc
  # UR10e linear MPC on the HPIPM path with the equality shortcut (unconstrained_first) off, on a reference that
  # activates its bounds (reference_scale below); runs on the systems listed under `systems` only
  - /controller@controllers.linear_mpc_eq_off: linear_mpc
  # the same with one QP per joint (hpipm.split: qps, its own iterations and tolerances per joint; see gp_mpc.yaml)
  - /controller@controllers.linear_mpc_eq_off_qps: linear_mpc
  # the same controllers on HPIPM's C API (the QP solver of the thesis' acados set-up): the baselines of `baselines`
  - /controller@controllers.gp_mpc_hpipm: gp_mpc
  - /controller@controllers.nmpc_hpipm: nmpc
  - /controller@controllers.linear_mpc_eq_off_hpipm: linear_mpc
  - _self_

controllers:
  linear_mpc_eq_off:
    mpc:
      unconstrained_first: false  # no equality presolve: the QP solver (the default, riccati) runs on every step
  linear_mpc_eq_off_qps:
    mpc:
      unconstrained_first: false
      hpipm: {hpipm: {split: qps}}
  linear_mpc_eq_off_hpipm:
    mpc:
      qp_solver: hpipm
      unconstrained_first: false
  gp_mpc_hpipm:
    mpc:
      qp_solver: hpipm
  nmpc_hpipm:
    mpc:
      qp_solver: hpipm

experiment: planar2_train   # must equal the selected experiment= (its trajectory and q0 are used)
system: ${robot.name}        # label written to the `system` key of each record: the robot (a label naming another robot
                            # is refused: its records would replace that robot's in solver.json)
# Controllers composed above but not run, e.g. `bench.skip=[nmpc]` (nmpc compiles C code on first use).
skip: []
# Controllers that run only when bench.system is one of the listed labels (a controller not named here runs on every
# system), e.g. `bench.systems.linear_mpc_eq_off=[ur10e,planar2]`.
systems:
  linear_mpc_eq_off: [ur10e]
  linear_mpc_eq_off_qps: [ur10e]
  linear_mpc_eq_off_hpipm: [ur10e]
# Baseline of a controller, run in the same invocation: its record gets `baseline`, `ratio_to_baseline` (median step
# time / the baseline's) and `p99_ratio_to_baseline`.
baselines:
  gp_mpc: gp_mpc_hpipm
  nmpc: nmpc_hpipm
  linear_mpc_eq_off: linear_mpc_eq_off_hpipm
  linear_mpc_eq_off_qps: linear_mpc_eq_off
# Factor on the joint reference [q, qd] per controller (default 1: the experiment's trajectory). 1.6 drives the
# UR10e's Fourier trajectory into its velocity/acceleration limits, so box constraints are active on part of the steps
# (each record's share_steps_bounds_active says how many).
reference_scale:
  linear_mpc_eq_off: 1.6
  linear_mpc_eq_off_qps: 1.6
  linear_mpc_eq_off_hpipm: 1.6
# Also run each controller with converged SQP (shift=False iterations to sqp_tol) on the same closed loop and
# record the RTI suboptimality (closed-loop tracking cost of RTI vs SQP, §7.2). Off by default (slow).
suboptimality: false
sqp_max_iter: 30
sqp_tol: 1.0e-8
repeats: 1                  # closed-loop runs per controller; statistics pool all steps
# After every step's feedback (outside the timed phases) a fixed piece of CPU-bound work of this many interpreter
# multiply-adds is timed (gpmpc/stages/bench_machine.py; 0 = off): its p99 / median over the run
# (noise_probe_p99_ratio, near 1 on a quiet machine) is the machine's own timing noise while the controller ran, so a
# record shows whether its p99 is the controller's or the machine's. 300 take ~10 us here.
noise_probe_iterations: 300
# Each record's noise_probe_slowdown is its probe median over the smallest of this invocation (1 = the quietest
# record): a host that got busy for part of the run slows every piece of work alike, which the p99 ratio cannot see
# (measured here: two records at 1.7x, their medians up to 2x). A record above this factor gets a warning.
slowdown_warn: 1.3
out: ${paths.results_dir}/bench/solver  # writes <out>.json and <out>.csv
