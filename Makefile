# gpmpc — two commands from a fresh clone:  `make reproduce-tables`  and  `make test`.
# Every target creates the virtual environment .venv (pip) when it is missing or pyproject.toml changed.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
GPMPC  := $(BIN)/gpmpc
# Extra Hydra overrides for every stage, e.g. `make reproduce-tables ARGS="seed=1"`.
ARGS   ?=

.PHONY: all venv test test-all lint bench bench-gp cv reproduce-tables clean-results

all: reproduce-tables

# collect -> train -> evaluate linear MPC, GP-MPC and NMPC on one experiment (recipe lines, via $(call chain,<name>))
define chain
$(GPMPC) collect experiment=$(1) $(ARGS)
	$(GPMPC) train experiment=$(1) $(ARGS)
	$(GPMPC) evaluate -m experiment=$(1) controller=linear_mpc,gp_mpc,nmpc $(ARGS)
endef

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check torch==2.13.0
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[test]'
	@touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m "slow or not slow"

lint: $(STAMP)
	$(BIN)/ruff check gpmpc pipeline tests

reproduce-tables: $(STAMP)
	$(GPMPC) collect experiment=planar2_train $(ARGS)
	$(GPMPC) collect experiment=planar2_test $(ARGS)
	$(GPMPC) train experiment=planar2_train gp=svgp $(ARGS)
	$(GPMPC) cv experiment=planar2_train $(ARGS)
	$(GPMPC) evaluate -m experiment=planar2_train,planar2_test controller=linear_mpc,gp_mpc $(ARGS)
	$(call chain,ur10e_joint)
	$(call chain,ur10e_task)
	$(call chain,ur10e_lab_joint)
	$(call chain,ur10e_lab_task)
	$(call chain,space_joint)
	$(call chain,space_task)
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

clean-results:
	rm -rf results/planar2_* results/ur10e_* results/space_* results/figures results/bench results/.multirun
