# gpmpc — two commands from a fresh clone:  `make reproduce-tables`  and  `make test`.
# Every target creates the virtual environment .venv (pip) when it is missing or pyproject.toml changed.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
GPMPC  := $(BIN)/gpmpc
# Extra Hydra overrides for every stage, e.g. `make reproduce-tables ARGS="seed=1"`.
ARGS   ?=
# Launcher of the multirun sweeps below: the jobs of a sweep run in JOBS parallel local processes (joblib; default:
# one per core). `make reproduce-tables LAUNCHER=` runs them one after another (Hydra's basic launcher).
JOBS     ?= $(shell nproc 2>/dev/null || echo 2)
LAUNCHER ?= hydra/launcher=joblib hydra.launcher.n_jobs=$(JOBS)
# The experiments of the tables; longest first (their GP trainings dominate), so parallel workers finish together.
TRAINED  := ur10e_lab_joint,ur10e_lab_task,ur10e_task,space_task,space_joint,ur10e_joint,planar2_train
TORQUE3  := ur10e_lab_joint,ur10e_lab_task,ur10e_task,space_task,space_joint,ur10e_joint

.PHONY: all venv test test-all test-distributed lint bench bench-gp cv study study-variants reproduce-tables clean-results

all: reproduce-tables

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check torch==2.13.0
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[test]'
	@touch $(STAMP)

venv: $(STAMP)

# The default tests in JOBS worker processes (pytest-xdist), whole files per worker so that a module's fixtures are
# built once; `make test JOBS=1` runs them in one process.
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(JOBS) --dist loadfile

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m "slow or not slow"

# Sweeps on the real engines: a local Ray cluster (started and stopped by the tests on 127.0.0.1) and submitit.
test-distributed: $(STAMP)
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[test,ray,slurm]'
	$(BIN)/python -m pytest -q -m distributed

# Lint and formatting (`ruff format gpmpc pipeline tests tools` applies the formatting this checks).
lint: $(STAMP)
	$(BIN)/ruff check gpmpc pipeline tests tools
	$(BIN)/ruff format --check gpmpc pipeline tests tools

# Every stage over all experiments as one sweep each (independent experiments in parallel, see LAUNCHER), in the
# order the stages depend on each other: collect -> train -> evaluate -> tabulate (+ the planar arm's CV).
# An evaluation above max_qp_failure_share exits 3 but keeps its log, so the chain goes on ("-") and the tables show
# its qp_failure_share; a run that wrote no log makes tabulate refuse (exit 2), so real breakage still stops make.
reproduce-tables: $(STAMP)
	$(GPMPC) collect -m experiment=$(TRAINED),planar2_test $(LAUNCHER) $(ARGS)
	$(GPMPC) train -m experiment=$(TRAINED) $(LAUNCHER) $(ARGS)
	-$(GPMPC) evaluate -m experiment=$(TORQUE3) controller=linear_mpc,gp_mpc,nmpc $(LAUNCHER) $(ARGS)
	-$(GPMPC) evaluate -m experiment=planar2_train,planar2_test controller=linear_mpc,gp_mpc $(LAUNCHER) $(ARGS)
	$(GPMPC) cv experiment=planar2_train $(ARGS)
	$(GPMPC) tabulate $(ARGS)
	@echo "tables: results/tables.md (and results/tables.csv); figures: results/figures/"

data/planar2_train/gp_svgp.npz: | $(STAMP)
	$(GPMPC) collect experiment=planar2_train $(ARGS)
	$(GPMPC) train experiment=planar2_train gp=svgp $(ARGS)

data/ur10e_joint/gp_vfe.npz: | $(STAMP)
	$(GPMPC) collect experiment=ur10e_joint $(ARGS)
	$(GPMPC) train experiment=ur10e_joint $(ARGS)

data/space_joint/gp_svgp.npz: | $(STAMP)
	$(GPMPC) collect experiment=space_joint $(ARGS)
	$(GPMPC) train experiment=space_joint $(ARGS)

data/ur10e_task/gp_svgp.npz: | $(STAMP)
	$(GPMPC) collect experiment=ur10e_task $(ARGS)
	$(GPMPC) train experiment=ur10e_task $(ARGS)

# Solver timing of linear MPC, GP-MPC and NMPC on the planar arm (N = 24), the UR10e and the space manipulator
# (N = 20), one JSON file.
bench: $(STAMP) data/planar2_train/gp_svgp.npz data/ur10e_joint/gp_vfe.npz data/space_joint/gp_svgp.npz
	$(GPMPC) bench solver experiment=planar2_train $(ARGS)
	$(GPMPC) bench solver experiment=ur10e_joint bench.experiment=ur10e_joint bench.system=ur10e $(ARGS)
	$(GPMPC) bench solver experiment=space_joint bench.experiment=space_joint bench.system=space3 $(ARGS)
	$(GPMPC) bench solver experiment=planar2_test bench.experiment=planar2_test bench.system=planar2 \
		bench.suboptimality=true bench.out=results/bench/rti_suboptimality $(ARGS)
	@echo "benchmark: results/bench/solver.json, RTI vs converged SQP: results/bench/rti_suboptimality.json"

# GP training benchmark (issue: sparse GP suite). Its Adam baseline (bench.baseline_iterations, 40 000 by default)
# takes long on 2 cores; e.g. `make bench-gp ARGS="bench.baseline_iterations=2000"` for a quick look.
bench-gp: $(STAMP) data/planar2_train/gp_svgp.npz data/ur10e_joint/gp_vfe.npz
	$(GPMPC) bench gp $(ARGS)
	@echo "benchmark: results/bench/gp_training.json"

# GP cross-validation (Fig. 6.14 M~ sweep and Fig. 6.31 method comparison): planar2_train (also part of
# reproduce-tables) and the method comparison on the UR10e joint-space data set, as in the thesis (several minutes).
cv: $(STAMP) data/planar2_train/gp_svgp.npz data/ur10e_joint/gp_vfe.npz
	$(GPMPC) cv experiment=planar2_train $(ARGS)
	$(GPMPC) cv experiment=ur10e_joint 'cv.studies=[methods]' $(ARGS)

# Generalisation study (issue 21): on STUDY_K seeded random held-out references per system (conf/experiment/study_*.yaml,
# the robot starting on each at rest) GP-MPC with the GP trained on the system's single training trajectory (as the
# thesis), linear MPC and NMPC; one sweep on LAUNCHER (runs keyed by the reference seed, paths.variant=_r<seed>), GP-MPC
# with the online dictionary (variant online, every system), then `gpmpc study` ->
# results/study/{runs,summary,missing}.csv and the ratio figures (the runs of `make study-variants` are listed as
# missing until it has run). A run above max_qp_failure_share
# exits 3 but keeps its log ("-"): `gpmpc study` reports its qp_failure_share; a run without a log is listed as missing.
# It needs the trained GPs of the four training experiments (made here when missing, as for `make bench`).
STUDY_K       ?= 20
STUDY_SYSTEMS := study_ur10e_task,study_ur10e_joint,study_space_joint,study_planar2
STUDY_GPS     := data/planar2_train/gp_svgp.npz data/ur10e_joint/gp_vfe.npz data/ur10e_task/gp_svgp.npz \
	data/space_joint/gp_svgp.npz

# Variant `multi` (UR10e joint space and planar arm; `make study-variants`): the GP trained on the training experiment's own trajectory plus
# STUDY_X random excitation references (reference seeds 100.., disjoint from the study's 0..K-1; collected by the same
# linear MPC with the same excitation), then GP-MPC with it on the study's references (paths.variant=_multi_r<seed>).
# The planar arm's multi GP takes the SVGP's own ELBO hyperparameters (the thesis' choice): its exact-ML step is
# O(N^3) in the 9000 samples (8.5 GB and over 5 min before it was stopped). Each GP is made once: delete
# data/<experiment>/gp_<method>_multi.npz to remake it (e.g. with another STUDY_X).
STUDY_X       ?= 8
STUDY_X_END    = $(shell expr 100 + $(STUDY_X))
STUDY_X_LOGS   = $(shell seq -s, -f '_x%g' 100 $$((99 + $(STUDY_X))))
STUDY_MULTI   := data/ur10e_joint/gp_vfe_multi.npz data/planar2_train/gp_svgp_multi.npz

# $(call multi_gp,<training experiment>,<random reference family>,<extra train overrides>)
define multi_gp
	$(GPMPC) collect -m experiment=$(1) trajectory=$(2) 'trajectory.seed=range(100,$(STUDY_X_END))' \
		'paths.variant=_x$${trajectory.seed}' $(LAUNCHER) 'hydra.sweep.dir=$${paths.results_dir}/multirun/study_collect_$(1)' $(ARGS)
	$(GPMPC) train experiment=$(1) 'train_collect_variants=["",$(STUDY_X_LOGS)]' paths.variant=_multi $(3) $(ARGS)
endef

# $(call variant_eval,<study experiment>,<overrides>,<run prefix>): GP-MPC of a study variant on the study's references,
# runs paths.variant=<run prefix>_r<seed> (one sweep per experiment: Hydra composes a multirun's overrides with the
# default experiment first, which has no experiment.gp_variant). Variants (conf/study/default.yaml): multi
# (MULTI_GP), online (ONLINE: controller.mpc.online=STUDY_ONLINE), multi_online (both)
STUDY_ONLINE ?= {size: 20, stride: 1}
MULTI_GP     := experiment.gp_variant=_multi
ONLINE       := 'controller.mpc.online=$(STUDY_ONLINE)'
define variant_eval
	-$(GPMPC) evaluate -m experiment=$(1) controller=gp_mpc 'trajectory.seed=range(0,$(STUDY_K))' \
		$(2) 'paths.variant=$(3)_r$${trajectory.seed}' $(LAUNCHER) \
		'hydra.sweep.dir=$${paths.results_dir}/multirun/study$(3)_$(1)' $(ARGS)
endef

data/ur10e_joint/gp_vfe_multi.npz: | $(STAMP) data/ur10e_joint/gp_vfe.npz
	$(call multi_gp,ur10e_joint,random_ur10e_fourier,)

data/planar2_train/gp_svgp_multi.npz: | $(STAMP) data/planar2_train/gp_svgp.npz
	$(call multi_gp,planar2_train,random_planar,gp.hyperparameters=elbo)

study: $(STAMP) $(STUDY_GPS)
	-$(GPMPC) evaluate -m experiment=$(STUDY_SYSTEMS) controller=linear_mpc,gp_mpc,nmpc \
		'trajectory.seed=range(0,$(STUDY_K))' 'paths.variant=_r$${trajectory.seed}' $(LAUNCHER) \
		'hydra.sweep.dir=$${paths.results_dir}/multirun/study' $(ARGS)
	$(call variant_eval,study_ur10e_joint,$(ONLINE),_online)
	$(call variant_eval,study_planar2,$(ONLINE),_online)
	$(call variant_eval,study_space_joint,$(ONLINE),_online)
	$(call variant_eval,study_ur10e_task,$(ONLINE),_online)
	$(GPMPC) study study.n_references=$(STUDY_K) $(ARGS)
	@echo "study: results/study/summary.csv (runs.csv, missing.csv, study_ratio_box.png, study_ratio_cdf.png)"

# The data variants, after `make study`: the multi GPs (collected and trained once), GP-MPC with them without
# (multi) and with the online dictionary (multi_online), then the study table of every variant
study-variants: $(STAMP) $(STUDY_GPS) $(STUDY_MULTI)
	$(call variant_eval,study_ur10e_joint,$(MULTI_GP),_multi)
	$(call variant_eval,study_planar2,$(MULTI_GP),_multi)
	$(call variant_eval,study_ur10e_joint,$(MULTI_GP) $(ONLINE),_multi_online)
	$(call variant_eval,study_planar2,$(MULTI_GP) $(ONLINE),_multi_online)
	$(GPMPC) study study.n_references=$(STUDY_K) $(ARGS)
	@echo "study: results/study/summary.csv (runs.csv, missing.csv, study_ratio_box.png, study_ratio_cdf.png)"

clean-results:
	rm -rf results/planar2_* results/ur10e_* results/space_* results/figures results/bench results/multirun \
		results/aggregate results/study_* results/study
