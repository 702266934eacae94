"""Random held-out references (issue 21): seeded, within safety x the limits on a dense grid, different per seed,
starting at the initial state at rest; built by the existing builders through the stages' config path."""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf

from gpmpc.errors import ConfigError
from gpmpc.resources import conf_dir
from gpmpc.stages import common
from gpmpc.stages.initial_state import initial_state
from gpmpc.trajectories.random import (
    derivative,
    fourier_joint_reference,
    planar_joint_reference,
    required_input,
    sample_reference,
)
from gpmpc.trajectories.random_pose import joint_path, pose_at
from tests.conftest import compose_cfg

CONF = conf_dir()
# family config -> (robot config, experiment whose limits and q0 it uses)
FAMILIES = {
    "random_planar": ("planar2", "planar2_train"),
    "random_ur10e_fourier": ("ur10e", "ur10e_joint"),
    "random_space_fourier": ("space3", "space_joint"),
    "random_trefoil3d": ("ur10e", "ur10e_task"),
}
_ROBOTS: dict[str, object] = {}


def _setup(name: str, **changes):
    robot_name, exp = FAMILIES[name]
    ecfg = OmegaConf.load(CONF / "experiment" / f"{exp}.yaml")
    if robot_name + exp not in _ROBOTS:
        rcfg = OmegaConf.load(CONF / "robot" / f"{robot_name}.yaml")
        if "robot" in ecfg:
            rcfg = OmegaConf.merge(rcfg, ecfg.robot)
        _ROBOTS[robot_name + exp] = common.build_robot(OmegaConf.create({"robot": rcfg}))
    fcfg = OmegaConf.load(CONF / "trajectory" / f"{name}.yaml")
    for k, v in changes.items():
        fcfg[k] = v
    return fcfg, _ROBOTS[robot_name + exp], np.deg2rad(np.asarray(ecfg.experiment.q0_deg, float))


def _draw(name: str, seed: int, **changes):
    fcfg, robot, q0 = _setup(name, seed=seed, **changes)
    return sample_reference(fcfg, robot, q0), robot, fcfg


def _joint_rows(family: str, drawn, robot, t: np.ndarray) -> np.ndarray:
    """[q, qd] (T, 2 nq) of a drawn joint-space reference by the existing builders."""
    if family == "random_planar":
        return planar_joint_reference(drawn.trajectory, robot, t)
    return fourier_joint_reference(drawn.trajectory, t)


def _assert_within(q, qd, qdd, limits, safety, tol=1e-9):
    assert np.all(np.abs(q) <= safety * limits.q_max + tol)
    assert np.all(np.abs(qd) <= safety * limits.qd_max + tol)
    assert np.all(np.abs(qdd) <= safety * limits.qdd_max + tol)


@pytest.mark.parametrize("family", ["random_planar", "random_ur10e_fourier", "random_space_fourier"])
def test_joint_families_keep_the_limits_for_20_seeds(family):
    t = np.arange(4001) * 0.01  # the configs' check grid over 40 s (planar: also past its 20 s window)
    for seed in range(20):
        drawn, robot, fcfg = _draw(family, seed)
        window = t[t <= float(fcfg.check_duration) + 1e-9]
        x = _joint_rows(family, drawn, robot, window)
        nq = robot.limits.nq
        q, qd, qdd = x[:, :nq], x[:, nq:], derivative(x[:, nq:], window)
        safety = float(fcfg.safety)
        _assert_within(q, qd, qdd, robot.limits, safety)
        # the plant can follow it: the computed-torque input it needs keeps safety x the qdd bounds (every 0.1 s)
        u = required_input(q[::10], qd[::10], qdd[::10], robot)
        assert np.all(np.abs(u) <= safety * robot.limits.qdd_max + 1e-9)
        # the robot starts on the reference at rest
        np.testing.assert_allclose(x[0, :nq], drawn.q0, atol=1e-12)
        np.testing.assert_allclose(x[0, nq:], 0.0, atol=1e-12)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_seeded_determinism_and_different_seeds_differ(family):
    short = {"check_duration": 3.0} if family == "random_trefoil3d" else {}
    a, _, _ = _draw(family, 7, **short)
    b, _, _ = _draw(family, 7, **short)
    c, _, _ = _draw(family, 8, **short)
    assert a.trajectory == b.trajectory and np.array_equal(a.q0, b.q0)
    assert a.trajectory != c.trajectory and not np.allclose(a.q0, c.q0)


def test_pose_family_starts_on_the_curve_and_keeps_the_limits():
    for seed in range(5):
        drawn, robot, fcfg = _draw("random_trefoil3d", seed, check_duration=3.0)
        assert drawn.trajectory["kind"] in ("trefoil3d", "lissajous3d")
        pos, quat = pose_at(drawn.trajectory, np.zeros(1))
        p0, quat0 = robot.kinematics.forward_kinematics(drawn.q0)
        np.testing.assert_allclose(p0, pos[0], atol=1e-7)
        assert abs(abs(float(np.dot(quat0, quat[0]))) - 1.0) < 1e-9  # the same rotation
        t = np.arange(0.0, 3.0 + 1e-9, 0.025)  # a finer grid than the sampler's (0.05 s)
        q = joint_path(drawn.trajectory, robot, drawn.q0, t, 1e-8, 0.02)
        assert q is not None
        qd = derivative(q, t)
        _assert_within(q, qd, derivative(qd, t), robot.limits, float(fcfg.safety), tol=0.02)


@pytest.mark.parametrize(
    ("system", "steps"), [("study_planar2", 400), ("study_ur10e_joint", 300), ("study_space_joint", 300)]
)
def test_the_stages_reference_starts_at_the_initial_state(system, steps, tmp_path):
    cfg = compose_cfg([f"experiment={system}", "trajectory.seed=3"], tmp_path)
    robot = common.build_robot(cfg)
    q0, qd0 = initial_state(cfg, robot.limits.nq)
    _, ref = common.state_reference(cfg, robot, steps)
    np.testing.assert_allclose(ref[0], np.concatenate([q0, qd0]), atol=1e-12)
    assert np.all(qd0 == 0.0) and common.trajectory_kind(cfg) in ("planar", "fourier")
    other = compose_cfg([f"experiment={system}", "trajectory.seed=4"], tmp_path)
    assert not np.allclose(initial_state(other, robot.limits.nq)[0], q0)


def test_task_space_study_reference_starts_at_the_tool_pose(tmp_path):
    cfg = compose_cfg(["experiment=study_ur10e_task", "trajectory.seed=1", "trajectory.check_duration=3.0"], tmp_path)
    robot = common.build_robot(cfg)
    q0, _ = initial_state(cfg, robot.limits.nq)
    ref = common.pose_reference(cfg, robot, 10)
    p0, quat0 = common.initial_tool_pose(robot, q0)
    np.testing.assert_allclose(ref[0, :3], p0, atol=1e-7)
    assert abs(abs(float(np.dot(ref[0, 3:], quat0))) - 1.0) < 1e-9


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"safety": 1.5}, "trajectory.safety"),
        ({"blending": {"kind": "logistic", "duration": 2.0}}, "trajectory.blending"),
        ({"family": "spline"}, "trajectory.family"),
        ({"seed": -1}, "trajectory.seed"),
        ({"radius": [1.0, 0.5]}, "trajectory.radius"),
        ({"radius": [0.5, 0.6], "max_attempts": 5}, "trajectory.max_attempts"),
    ],
)
def test_bad_family_settings_name_the_field(change, field):
    fcfg, robot, q0 = _setup("random_planar", **change)
    with pytest.raises(ConfigError) as err:
        sample_reference(fcfg, robot, q0)
    assert err.value.field == field


def test_required_input_inverts_the_computed_torque_law():
    """u* drives the TRUE model along the reference under tau = ID_prior(q, qd, u): FD_true(ID_prior(u*)) = qdd."""
    _, robot, _ = _setup("random_ur10e_fourier")
    rng = np.random.default_rng(0)
    q, qd, qdd = rng.uniform(-1, 1, (3, 5, 6))
    u = required_input(q, qd, qdd, robot)
    for k in range(5):
        tau = robot.prior_model.inverse_dynamics(q[k], qd[k], u[k])
        np.testing.assert_allclose(robot.true_model.forward_dynamics(q[k], qd[k], tau), qdd[k], atol=1e-8)


def test_the_input_check_rejects_draws_the_plant_cannot_follow():
    """Without the check some UR10e draws need more than the input bound on the wrist (the prior's last link is about
    twice as heavy as the true one, Table 6.8); with it, every draw keeps safety x the bound."""
    t = np.arange(0, 40.0 + 1e-9, 0.1)
    worst = []
    for seed in range(20):
        drawn, robot, fcfg = _draw("random_ur10e_fourier", seed, input_check_dt=None)
        x = fourier_joint_reference(drawn.trajectory, t)
        u = required_input(x[:, :6], x[:, 6:], derivative(x[:, 6:], t), robot)
        worst.append(float(np.max(np.abs(u) / robot.limits.qdd_max)))
    assert max(worst) > 1.0  # some unchecked draw is beyond what any controller may command
    with pytest.raises(ConfigError) as err:
        _draw("random_ur10e_fourier", 0, input_check_dt=-0.1)
    assert err.value.field == "trajectory.input_check_dt"
