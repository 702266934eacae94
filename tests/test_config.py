"""Every experiment composes and dry-runs: robot, simulator, reference, initial state, baseline controller."""

import numpy as np
import pytest

from gpmpc.errors import ConfigError
from gpmpc.stages import common, rollout
from gpmpc.stages.initial_state import initial_state
from tests.conftest import EXPERIMENTS, compose_cfg


def test_there_are_experiments():
    assert {"planar2_train", "planar2_test"} <= set(EXPERIMENTS)


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_experiment_composes_and_dry_runs(experiment, tmp_path):
    cfg = compose_cfg([f"experiment={experiment}"], tmp_path)
    assert cfg.experiment.name == experiment
    robot = common.build_robot(cfg)
    sim = common.build_simulator(cfg, robot)
    steps, N = common.n_steps(cfg), common.horizon(cfg)
    q0, qd0 = initial_state(cfg, robot.limits.nq)
    ctrl, _ = rollout.build_controller(cfg, robot)
    ref = common.controller_reference(cfg, robot, ctrl, steps + N)
    assert ref.shape[0] == steps + N + 1 and np.all(np.isfinite(ref))
    if ctrl.reference_kind == "joint":
        assert ref.shape[1] == 2 * robot.limits.nq
        assert np.all(np.abs(ref[:, robot.limits.nq :]) <= robot.limits.qd_max), "reference violates velocity limits"
    else:  # task space: [p, unit quaternion], starting at the initial tool pose
        assert ref.shape[1] == 7 and np.allclose(np.linalg.norm(ref[:, 3:], axis=1), 1.0)
        p0, _ = common.initial_tool_pose(robot, q0)
        assert np.allclose(ref[0, :3], p0)
    sim.reset(q0, qd0)
    ctrl.reset(np.concatenate([q0, qd0]))
    rows = ref[: N + 1]
    if getattr(ctrl, "base_params", 0):  # floating base: the measured base pose is a stage parameter (5.46)
        rows = np.hstack([rows, np.tile(sim.base_state().pose, (N + 1, 1))])
    ctrl.prepare(rows)
    res = ctrl.feedback(sim.measure().x)
    assert res.u.shape == (robot.limits.nq,) and not res.failed
    assert res.x_plan.shape == (N + 1, 2 * robot.limits.nq)


def test_thesis_values_of_tables_6_1_to_6_4():
    train = compose_cfg(["experiment=planar2_train"])
    test = compose_cfg(["experiment=planar2_test", "controller=gp_mpc"])
    assert common.n_steps(train) == 1000 and common.n_steps(test) == 1500
    mpc = test.controller.mpc
    assert mpc.horizon == 24 and mpc.ts == 0.01 and mpc.epsilon == 0.0456
    assert list(mpc.q_weight) == [100, 100] and list(mpc.qd_weight) == [10, 10] and list(mpc.r_weight) == [1, 1]
    assert list(train.experiment.q0_deg) == [10, 75] and list(test.experiment.q0_deg) == [30, 90]
    assert train.trajectory.name == "trefoil" and test.trajectory.name == "lissajous"
    assert test.gp.num_inducing == 20 and test.gp.batch_size == 128 and test.gp.noise_std_floor == 1e-4


@pytest.mark.parametrize("method", ["fitc", "vfe"])
def test_collapsed_gp_configs_set_every_lbfgs_knob(method):
    """conf/gp/<method>.yaml sets each L-BFGS knob itself, so a run never falls back to fit_gp's generic defaults
    (tolerance 1e-9, window 1: the run goes to the iteration cap) because an edit dropped a line."""
    from gpmpc.stages.cv import OPTIONAL_GP_KEYS

    g = compose_cfg([f"gp={method}"]).gp
    lbfgs_keys = (
        "optimizer",
        "tolerance",
        "tolerance_window",
        "grad_tolerance",
        "history_size",
        "lbfgs_outputs",
        "warm_start_steps",
        "warm_start_learning_rate",
        "restarts",
        "jitter",
        "num_threads",
        "lengthscale_prior_std",
        "lengthscale_prior_median",
    )
    assert set(lbfgs_keys) <= set(OPTIONAL_GP_KEYS)
    missing = [k for k in lbfgs_keys if k not in g]
    assert not missing, f"conf/gp/{method}.yaml lacks {missing}"
    assert 0 < g.tolerance < 1e-3 and g.tolerance_window > 1 and g.lbfgs_outputs in ("separate", "summed")


def test_a_controller_sampling_time_other_than_the_control_period_is_refused():
    """RTI shifts its plan by one stage per control period: a plan in other steps would be shifted wrongly."""
    cfg = compose_cfg(["experiment=planar2_train", "controller=linear_mpc", "controller.mpc.ts=0.02"])
    robot = common.build_robot(cfg)
    with pytest.raises(ConfigError) as err:
        rollout.build_controller(cfg, robot)
    assert err.value.field == "controller.mpc.ts" and "sim.control_period" in err.value.fix
    slower = compose_cfg(["experiment=planar2_train", "controller=linear_mpc", "sim.control_period=0.02"])
    ctrl, _ = rollout.build_controller(slower, common.build_robot(slower))  # the period itself may change
    assert ctrl.horizon == common.horizon(slower)
