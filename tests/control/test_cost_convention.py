"""cost_convention: acados (stage terms x t_s, terminal x 1) against dense formulas and identities between methods;
the task-space controllers have no joint-space Riccati terminal."""

from __future__ import annotations

import numpy as np
import pytest

from gpmpc.control.double_integrator import double_integrator
from gpmpc.control.linear_mpc import LinearMPC
from gpmpc.control.riccati import solve_dare
from gpmpc.errors import ConfigError
from gpmpc.ocp.problem import OCP, stage_cost_scale
from gpmpc.stages import common, rollout
from tests.conftest import compose_cfg

from . import WEIGHTS, planar_limits

TS, N = 0.01, 12
TIGHT = {"eps_abs": 1e-12, "eps_rel": 1e-12, "polish": True, "max_iter": 100000}


def _batch_solution(A, B, Qs, Rs, P, x0, ref):
    """Minimiser of sum_i ||x_i - r_i||_Qs^2 + ||u_i||_Rs^2 + ||x_N - r_N||_P^2, x_{i+1} = A x_i + B u_i (dense
    condensed least squares: x = Phi x0 + Gamma u)."""
    nx, nu = B.shape
    Phi = np.vstack([np.linalg.matrix_power(A, i) for i in range(N + 1)])
    Gam = np.zeros(((N + 1) * nx, N * nu))
    for i in range(1, N + 1):
        for j in range(i):
            Gam[i * nx : (i + 1) * nx, j * nu : (j + 1) * nu] = np.linalg.matrix_power(A, i - 1 - j) @ B
    Wx = np.zeros(((N + 1) * nx, (N + 1) * nx))
    for i in range(N):
        Wx[i * nx : (i + 1) * nx, i * nx : (i + 1) * nx] = Qs
    Wx[N * nx :, N * nx :] = P
    Wu = np.kron(np.eye(N), Rs)
    e0 = Phi @ x0 - ref.ravel()
    H = Gam.T @ Wx @ Gam + Wu
    return np.linalg.solve(H, -Gam.T @ Wx @ e0).reshape(N, nu)


@pytest.mark.parametrize("convention", ["acados", "as_written"])
def test_unconstrained_linear_mpc_equals_the_dense_solution(convention):
    c = LinearMPC(
        limits=planar_limits(qdd_max=1e3, qd_max=1e3), ts=TS, horizon=N, qp=TIGHT, cost_convention=convention, **WEIGHTS
    )
    scale = TS if convention == "acados" else 1.0
    A, B = double_integrator(2, TS)
    Q, R = np.diag([100.0, 100.0, 10.0, 10.0]), np.eye(2)
    P = solve_dare(A, B, Q, R)  # the DARE of the weights as printed under either convention
    np.testing.assert_allclose(c.P, P, rtol=1e-12)
    rng = np.random.default_rng(1)
    x0, ref = rng.normal(0, 0.3, 4), rng.normal(0, 0.3, (N + 1, 4))
    c.reset(x0)
    c.prepare(ref)
    res = c.feedback(x0)
    assert not res.failed
    np.testing.assert_allclose(res.u_plan, _batch_solution(A, B, scale * Q, scale * R, P, x0, ref), atol=1e-8)


def test_acados_convention_is_as_written_with_scaled_stage_weights():
    """Identity between methods: acados = as_written with t_s Q, t_s R, t_s S and the terminal P unchanged."""
    A, B = double_integrator(2, TS)
    P = solve_dare(A, B, np.diag([100.0, 100.0, 10.0, 10.0]), np.eye(2))
    common_kw = dict(
        limits=planar_limits(qdd_max=2.0), ts=TS, horizon=N, qp_solver="hpipm", soft_state={"l1": 1.0e2, "l2": 1.0e3}
    )
    acados = LinearMPC(**common_kw, cost_convention="acados", jerk_weight=[1e-3, 1e-3], **WEIGHTS)
    written = LinearMPC(
        **common_kw,
        cost_convention="as_written",
        jerk_weight=[TS * 1e-3] * 2,
        q_weight=[TS * 100.0] * 2,
        qd_weight=[TS * 10.0] * 2,
        r_weight=[TS] * 2,
        terminal=P.tolist(),
    )
    x0 = np.array([0.2, -0.1, 0.0, 0.0])
    ref = np.tile([1.0, 0.5, 0.0, 0.0], (N + 1, 1))  # far away: the input bound binds
    plans = []
    for c in (acados, written):
        c.reset(x0)
        c.prepare(ref)
        plans.append(c.feedback(x0).u_plan)
    # only the terminal-stage slack penalty differs (x1 under acados, x t_s here); no state bound is active
    np.testing.assert_allclose(plans[0], plans[1], atol=1e-7)
    assert np.max(np.abs(plans[0])) > 1.99  # the bound is active


def test_slack_penalties_scale_the_stages_and_not_the_terminal():
    ocp = OCP(
        N=4,
        nx=2,
        nu=1,
        F=_double_integrator_fn(),
        Q=np.eye(2),
        R=np.eye(1),
        P=np.eye(2),
        x_min=[-1, -1],
        x_max=[1, 1],
        u_min=[-1],
        u_max=[1],
        affine=True,
        slack_l1=[10.0, 20.0],
        slack_l2=[1.0, 2.0],
        stage_scale=0.1,
    )
    l1, l2 = ocp.slack_penalties()  # rows: stages 1..N
    np.testing.assert_allclose(l1, [[1.0, 2.0]] * 3 + [[10.0, 20.0]])
    np.testing.assert_allclose(l2, [[0.1, 0.2]] * 3 + [[1.0, 2.0]])
    np.testing.assert_allclose(ocp.Q_stage, 0.1 * np.eye(2))
    np.testing.assert_allclose(ocp.R_stage, 0.1 * np.eye(1))


def _double_integrator_fn():
    import casadi as ca

    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    A, B = double_integrator(1, TS)
    return ca.Function("F", [x, u], [ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u)])


@pytest.mark.parametrize("bad", ["acado", "", None, 3])
def test_unknown_convention_is_a_config_error(bad):
    with pytest.raises(ConfigError) as err:
        LinearMPC(
            limits=planar_limits(), ts=TS, horizon=N, cost_convention=bad, field_prefix="controller.mpc", **WEIGHTS
        )
    assert err.value.field == "controller.mpc.cost_convention"


def test_stage_scale_validation():
    assert stage_cost_scale("acados", 0.015) == 0.015 and stage_cost_scale("as_written", 0.015) == 1.0
    with pytest.raises(ConfigError):
        OCP(
            N=2,
            nx=2,
            nu=1,
            F=_double_integrator_fn(),
            Q=np.eye(2),
            R=np.eye(1),
            P=np.eye(2),
            x_min=[-1, -1],
            x_max=[1, 1],
            u_min=[-1],
            u_max=[1],
            stage_scale=0.0,
        )


def test_joint_space_riccati_without_angle_weight_is_a_config_error():
    with pytest.raises(ConfigError) as err:
        LinearMPC(
            limits=planar_limits(),
            ts=TS,
            horizon=N,
            q_weight=[0.0, 100.0],
            qd_weight=[10.0, 10.0],
            r_weight=[1.0, 1.0],
            field_prefix="controller.mpc",
        )
    assert err.value.field == "controller.mpc.terminal"
    assert "not detectable" in err.value.problem and "terminal" in err.value.fix


@pytest.mark.parametrize("controller", ["linear_mpc", "gp_mpc", "nmpc"])
def test_every_thesis_experiment_uses_the_acados_convention(controller):
    cfg = compose_cfg(["experiment=ur10e_lab_task", f"controller={controller}"])
    assert cfg.controller.mpc.cost_convention == "acados"


def test_build_controller_names_the_experiment(tmp_path):
    cfg = compose_cfg(["experiment=planar2_train", "tuning.q_weight=[0.0,0.0]"], tmp_path)
    with pytest.raises(ConfigError) as err:
        rollout.build_controller(cfg, common.build_robot(cfg))
    assert err.value.field == "controller.mpc.terminal" and "planar2_train" in err.value.problem
