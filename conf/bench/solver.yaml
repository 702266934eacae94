# `gpmpc bench solver`: closed-loop RTI step timing of every listed controller on one experiment.
# Each controller's full config is composed here, so e.g. `bench.controllers.gp_mpc.mpc.horizon=30` works.
defaults:
  - /controller@controllers.linear_mpc: linear_mpc
  - /controller@controllers.gp_mpc: gp_mpc
  - /controller@controllers.nmpc: nmpc

experiment: planar2_train   # must equal the selected experiment= (its trajectory and q0 are used)
system: planar2             # label written to the `system` key of each record
# Controllers composed above but not run, e.g. `bench.skip=[nmpc]` (nmpc compiles C code on first use).
skip: []
# Also run each controller with converged SQP (shift=False iterations to sqp_tol) on the same closed loop and
# record the RTI suboptimality (closed-loop tracking cost of RTI vs SQP, §7.2). Off by default (slow).
suboptimality: false
sqp_max_iter: 30
sqp_tol: 1.0e-8
repeats: 1                  # closed-loop runs per controller; statistics pool all steps
out: ${paths.results_dir}/bench/solver  # writes <out>.json and <out>.csv
