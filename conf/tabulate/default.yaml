# What `gpmpc tabulate` gathers into results/tables.{md,csv} and figures.
experiments: [planar2_train, planar2_test]
controllers: [linear_mpc, gp_mpc]
reference_table: data/reference/thesis_tables.csv  # thesis values, shown as source=thesis rows
