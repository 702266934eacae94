# `gpmpc bench solver`: closed-loop RTI step timing of every listed controller on one experiment.
# Each controller's full config is composed here, so e.g. `bench.controllers.gp_mpc.mpc.horizon=30` works.
defaults:
  - /controller@controllers.linear_mpc: linear_mpc
  - /controller@controllers.gp_mpc: gp_mpc

experiment: planar2_train   # must equal the selected experiment= (its trajectory and q0 are used)
system: planar2             # label written to the `system` key of each record
repeats: 1                  # closed-loop runs per controller; statistics pool all steps
out: ${paths.results_dir}/bench/solver  # writes <out>.json and <out>.csv
