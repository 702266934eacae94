# What `gpmpc tabulate` gathers into results/tables.{md,csv} and figures: experiment -> controllers evaluated on it.
# A plain list of experiments plus `controllers` is accepted too: every listed controller on every experiment, e.g.
# `gpmpc tabulate '~tabulate.experiments' '+tabulate.experiments=[planar2_test]' 'tabulate.controllers=[linear_mpc]'`.
controllers: null   # the controllers of every experiment when `experiments` is a list (unused for a mapping)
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
reference_table: data/reference/thesis_tables.csv  # thesis values, shown as source=thesis rows; null: no thesis rows
# The sections of results/tables.md, one per thesis table, in this order: the experiments it holds and the tracking
# error (rmse_q | rmse_p) by which its generated Conclusions line orders the controllers (and by rmse_pred where the
# thesis reports it). Experiments no entry lists go to a last section.
tables:
  - {id: "6.5", title: "planar arm, trefoil (training) and Lissajous (test) references (§6.1)", experiments: [planar2_train, planar2_test], metric: rmse_q}
  - {id: "6.11", title: "UR10e, joint space, simulation (§6.2.1)", experiments: [ur10e_joint], metric: rmse_q}
  - {id: "6.13", title: "UR10e, task space, simulation (§6.2.2)", experiments: [ur10e_task], metric: rmse_p}
  - {id: "6.21", title: "space manipulator, joint space (§6.4)", experiments: [space_joint], metric: rmse_q}
  - {id: "D.4", title: "space manipulator, task space (App. D.2)", experiments: [space_task], metric: rmse_p}
  - {id: "D.2", title: "UR10e lab, joint space (App. D.1; ours emulated)", experiments: [ur10e_lab_joint], metric: rmse_q}
  - {id: "6.15", title: "UR10e lab, task space (§6.3; ours emulated)", experiments: [ur10e_lab_task], metric: rmse_p}
# A log whose recorded config differs from the one tabulate expects (the experiment's defaults plus the overrides
# given to tabulate) is refused (exit 2); true: its row is kept and flagged "(config differs)".
allow_config_mismatch: false
# Hydra overrides the tabulated runs were made with (each run is expected at the path and with the config that
# `experiment=<e> controller=<c>` plus these give). null: the overrides given to this `gpmpc tabulate` call (e.g.
# `make reproduce-tables ARGS="seed=1"` passes seed=1 to every stage, tabulate included). A list: each entry is
# checked as a command-line override (type, NaN, unknown key); experiment=, controller= and hydra.* are refused.
run_overrides: null
