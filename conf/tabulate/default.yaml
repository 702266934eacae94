# What `gpmpc tabulate` gathers into results/tables.{md,csv} and figures: experiment -> controllers evaluated on it.
# (A plain list of experiments plus `controllers: [...]` is accepted too: every listed controller on every experiment.)
experiments:
  planar2_train: [linear_mpc, gp_mpc]          # Table 6.5
  planar2_test: [linear_mpc, gp_mpc]           # Table 6.5
  ur10e_joint: [linear_mpc, gp_mpc, nmpc]      # Table 6.11
  ur10e_task: [linear_mpc, gp_mpc, nmpc]       # Table 6.13
  ur10e_lab_joint: [linear_mpc, gp_mpc, nmpc]  # Table D.2 (lab; ours emulated: velocity interface, g = 0 prior)
  ur10e_lab_task: [linear_mpc, gp_mpc, nmpc]   # Table 6.15 (lab; ours emulated)
  space_joint: [linear_mpc, gp_mpc, nmpc]      # Table 6.21
  space_task: [linear_mpc, gp_mpc, nmpc]       # Table D.4
# Experiments whose runs emulate the thesis' lab tests in simulation: their rows get source `gpmpc (emulated)`.
emulated: [ur10e_lab_joint, ur10e_lab_task]
reference_table: data/reference/thesis_tables.csv  # thesis values, shown as source=thesis rows
