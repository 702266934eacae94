"""Task-space pose-error cost (5.11-5.14) on the UR10e prior kinematics in the world frame."""

import casadi as ca
import numpy as np
import pytest

from gpmpc.control import linear_mpc as lm
from gpmpc.control.gp_mpc import GPMPC
from gpmpc.control.linear_mpc import LinearMPC
from gpmpc.control.task_space import TaskSpaceCost, pose_error_function, task_space_residuals
from gpmpc.errors import ConfigError
from gpmpc.stages import common, rollout
from gpmpc.stages.initial_state import initial_state
from tests.conftest import compose_cfg

from . import linear_gp


@pytest.fixture(scope="module")
def robot():
    return common.build_robot(compose_cfg(["experiment=ur10e_task"]))


def _pose(robot, q):
    p, quat = robot.kinematics.forward_kinematics(q)
    return np.concatenate([p, quat])


def test_error_is_zero_on_the_reference_and_sign_invariant(robot):
    err = pose_error_function(robot.kinematics)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-2, 2, 6)
        ref = _pose(robot, q)
        np.testing.assert_allclose(np.asarray(err(q, ref)).ravel(), 0.0, atol=1e-12)
        flipped = ref.copy()
        flipped[3:] *= -1.0  # the same orientation
        q2 = q + rng.normal(0, 0.05, 6)
        np.testing.assert_allclose(np.asarray(err(q2, ref)), np.asarray(err(q2, flipped)), atol=1e-12)


def test_position_error_and_jacobian(robot):
    err = pose_error_function(robot.kinematics)
    q = np.deg2rad([80.0, -120.0, -100.0, -50.0, 70.0, 0.0])
    ref = _pose(robot, q)
    ref[:3] += [0.01, -0.02, 0.03]
    np.testing.assert_allclose(np.asarray(err(q, ref)).ravel()[:3], [0.01, -0.02, 0.03], atol=1e-12)
    qs, rs = ca.SX.sym("q", 6), ca.SX.sym("r", 7)
    J = ca.Function("J", [qs, rs], [ca.jacobian(err(qs, rs), qs)])
    h = 1e-6
    fd = np.column_stack(
        [(np.asarray(err(q + h * e, ref)) - np.asarray(err(q - h * e, ref))).ravel() / (2 * h) for e in np.eye(6)]
    )
    np.testing.assert_allclose(np.asarray(J(q, ref)), fd, atol=1e-7)


def test_residuals_append_the_extra_term(robot):
    err = pose_error_function(robot.kinematics)
    x, u = ca.SX.sym("x", 12), ca.SX.sym("u", 6)
    extra = ca.Function("qdd", [x, u], [2.0 * u])
    stage, terminal = task_space_residuals(err, 12, 6, extra=extra)
    q = np.zeros(6)
    ref = _pose(robot, q)
    y = np.asarray(stage(np.zeros(12), np.ones(6), ref)).ravel()
    np.testing.assert_allclose(y, np.r_[np.zeros(6), 2.0 * np.ones(6)], atol=1e-12)
    assert terminal.n_in() == 2 and terminal.size1_out(0) == 6


def test_cost_config_is_validated():
    assert TaskSpaceCost.from_config(None, "f") is None
    c = TaskSpaceCost.from_config({"pose_weight": [1.0] * 6, "terminal_scale": 20.0}, "f")
    np.testing.assert_allclose(c.P, 20.0 * np.eye(6))
    with pytest.raises(ConfigError, match="pose_weight"):
        TaskSpaceCost.from_config({"pose_weight": [1.0] * 5}, "f")
    with pytest.raises(ConfigError, match="terminal_scale"):
        TaskSpaceCost.from_config({"pose_weight": [1.0] * 6, "terminal_scale": -1}, "f")


@pytest.mark.parametrize(("controller", "tol"), [("linear_mpc", 1e-6), ("nmpc", 3e-2)])
def test_task_space_controller_holds_a_reached_pose(robot, controller, tol):
    """At rest on the reference pose the planned tool positions stay there [m] (linear MPC: zero cost; NMPC: its
    torque penalty trades a small sag against the holding torque)."""
    cfg = compose_cfg(["experiment=ur10e_task", f"controller={controller}", "controller.mpc.codegen.enabled=false"])
    ctrl, _ = rollout.build_controller(cfg, robot)
    assert ctrl.reference_kind == "pose"
    q0, qd0 = initial_state(cfg, 6)
    x0 = np.concatenate([q0, qd0])
    ref = np.tile(_pose(robot, q0), (ctrl.horizon + 1, 1))
    ctrl.reset(x0)
    for _ in range(3):
        ctrl.prepare(ref)
        res = ctrl.feedback(x0)
    assert not res.failed
    p_plan = np.array([robot.kinematics.forward_kinematics(x[:6])[0] for x in res.x_plan])
    np.testing.assert_allclose(p_plan, np.tile(ref[0, :3], (ctrl.horizon + 1, 1)), atol=tol)


def _task_kw(robot, ts: float = 0.015, r: float = 1.0, **more) -> dict:
    """Constructor arguments of a task-space controller on the UR10e (zero joint weights, pose cost, HPIPM)."""
    return dict(
        limits=robot.limits,
        ts=ts,
        horizon=5,
        q_weight=[0.0] * 6,
        qd_weight=[0.0] * 6,
        r_weight=[r] * 6,
        task_space={"pose_weight": [1e4] * 6, "terminal_scale": 20.0},
        kinematics=robot.kinematics,
        qp_solver="hpipm",
        **more,
    )


@pytest.mark.parametrize("ts,r", [(0.015, 1.0), (0.01, 0.1), (0.015, 1.0e-2)])
def test_task_space_controllers_solve_no_joint_space_riccati(robot, monkeypatch, ts, r):
    """The pose terminal replaces the joint one (§6.2.2.1): no DARE on the zero joint weights, on any machine."""

    def no_dare(*_a, **_k):
        raise AssertionError("a task-space controller must not solve the joint-space Riccati equation")

    monkeypatch.setattr(lm, "lqr_gain", no_dare)
    kw = _task_kw(robot, ts=ts, r=r)
    c = LinearMPC(**kw)
    assert c.K is None and np.all(c.P == 0)
    np.testing.assert_allclose(c.solver.ocp.W_N, 20.0 * 1e4 * np.eye(6))  # the pose terminal, unscaled
    g = GPMPC(**kw, gp=linear_gp(np.zeros((6, 18)), np.full(6, 1e-4)), gp_noise_var=np.full(6, 1e-6))
    assert g.K is None and np.all(g.P == 0)


def test_task_space_with_joint_weights_is_refused(robot):
    with pytest.raises(ConfigError) as err:
        LinearMPC(
            limits=robot.limits,
            ts=0.015,
            horizon=5,
            q_weight=[1.0] * 6,
            qd_weight=[0.0] * 6,
            r_weight=[1.0] * 6,
            task_space={"pose_weight": [1e4] * 6},
            kinematics=robot.kinematics,
            field_prefix="controller.mpc",
        )
    assert err.value.field == "controller.mpc.q_weight"


def test_task_space_gp_mpc_takes_the_online_dictionary_after_the_pose_rows(robot):
    """Task-space GP-MPC with the online dictionary: stage parameters [pose (7); dictionary], the dynamics see the
    dictionary part only (a residual sample shifts its prediction), and a reached pose is held as without it."""
    kw = _task_kw(robot, gp=linear_gp(np.zeros((6, 18)), np.full(6, 1e-4)), gp_noise_var=np.full(6, 1e-6))
    hyp = {"lengthscales": np.ones((6, 18)), "signal_var": np.ones(6), "noise_var": np.full(6, 1e-4)}
    g = GPMPC(**kw, online={"size": 4}, gp_hyperparameters=hyp)
    n_own = g.online.params.size
    assert g.solver.ocp.n_p == 7 + n_own
    q0 = np.array([1.4, -2.1, -1.7, -1.0, 1.57, 0.0])
    x0 = np.concatenate([q0, np.zeros(6)])
    ref = np.tile(_pose(robot, q0), (g.horizon + 1, 1))
    g.reset(x0)
    for _ in range(3):
        g.prepare(ref)
        res = g.feedback(x0)
    assert not res.failed and g.online.n_points == 1  # the first full (x, u, x_next) sample
    p_plan = np.array([robot.kinematics.forward_kinematics(x[:6])[0] for x in res.x_plan])
    np.testing.assert_allclose(p_plan, np.tile(ref[0, :3], (g.horizon + 1, 1)), atol=1e-4)
    u = np.zeros(6)
    on = np.asarray(g.solver.ocp.F(x0, u, np.concatenate([ref[0], g.online.params]))[0]).ravel()
    off = np.asarray(g.solver.ocp.F(x0, u, np.concatenate([ref[0], np.zeros(n_own)]))[0]).ravel()
    np.testing.assert_allclose(on - off, g.Bd @ g.online.correction(np.concatenate([x0, u])), rtol=1e-9, atol=1e-15)
