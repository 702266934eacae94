"""Per-stage parameters, parameterised dynamics/residuals and the terminal residual (eqs. 5.11-5.15):
linearisation and Gauss-Newton data match finite differences; SQP converges to the IPOPT optimum."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gpmpc.errors import ConfigError, SolverError
from gpmpc.ocp.rti import RTISolver
from tests.ocp.test_rti import REF, TIGHT, TS, X0, N, make_ocp

W, W_N = np.diag([0.5, 0.2]), np.diag([3.0])
HP = {"backend": "hpipm", "inf": 1e4}


def dyn_p() -> ca.Function:
    """Pendulum with the gravity gain p[0] and an input offset p[1]."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 2)
    acc = -p[0] * ca.sin(x[0]) + u[0] + p[1]
    return ca.Function("pend_p", [x, u, p], [ca.vertcat(x[0] + TS * x[1], x[1] + TS * acc)])


def res_p() -> ca.Function:
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 2)
    return ca.Function("y", [x, u, p], [ca.vertcat(ca.sin(x[0]) - 0.5 * p[0], x[1] * u[0] * p[1])])


def term_p() -> ca.Function:
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    return ca.Function("yN", [x, p], [ca.cos(x[0]) * x[1] - p[1] + x[0]])


def params(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([2.0 + 0.3 * rng.standard_normal(N + 1), 0.2 * rng.standard_normal(N + 1)])


def ocp(**over):
    kw = dict(n_p=2, F=dyn_p(), residual=res_p(), W=W, terminal_residual=term_p(), W_N=W_N)
    kw.update(over)
    return make_ocp(**kw)


def test_linearisation_and_gauss_newton_match_finite_differences():
    s = RTISolver(ocp(), TIGHT)
    rng = np.random.default_rng(3)
    s._z[:] = rng.normal(size=s._z.size) * 0.3
    P = params(1)
    s.prepare(REF, shift=False, params=P)
    F, y, yN = dyn_p(), res_p(), term_p()
    xb, ub = s.linearisation_point
    h = 1e-6
    nc = N * 2
    C, MA = s._linbuf[:nc].reshape(N, 2), s._linbuf[nc : nc + N * 4].reshape(N, 2, 2)  # (i, col, row)
    for i in range(N):
        f0 = np.asarray(F(xb[i], ub[i], P[i])).ravel()
        A = np.column_stack(
            [
                (np.asarray(F(xb[i] + h * e, ub[i], P[i])).ravel() - np.asarray(F(xb[i] - h * e, ub[i], P[i])).ravel())
                / (2 * h)
                for e in np.eye(2)
            ]
        )
        np.testing.assert_allclose(-MA[i].T, A, atol=1e-7)
        np.testing.assert_allclose(C[i], f0 - A @ xb[i] - TS * ub[i] * np.array([0, 1]), atol=1e-7)
    nX = s._nX

    def cost(z):  # 0.5 (sum_i ||y(x_i, u_i, p_i)||_W^2 + ||y_N(x_N, p_N)||_WN^2), the QP scaling
        X, U = z[:nX].reshape(-1, 2), z[nX:].reshape(-1, 1)
        c = sum(
            0.5 * float(np.asarray(y(X[i], U[i], P[i])).ravel() @ W @ np.asarray(y(X[i], U[i], P[i])).ravel())
            for i in range(N)
        )
        return c + 0.5 * W_N[0, 0] * float(yN(X[N], P[N])) ** 2

    z = s._zb.copy()
    grad = np.array([(cost(z + h * e) - cost(z - h * e)) / (2 * h) for e in np.eye(z.size)])
    H = np.zeros((z.size, z.size))
    H[s._gn_rows, s._gn_cols] = s._Px[s._gn_pos] - s._gn_base
    H = H + np.triu(H, 1).T
    q_res = s._q.copy()
    q_res[: N * 2] -= (-(REF[:N] @ s.ocp.Q)).ravel()
    q_res[N * 2 : nX] -= -(s.ocp.P @ REF[N])
    np.testing.assert_allclose(H @ z + q_res, grad, atol=1e-6)
    assert np.abs(grad[N * 2 : nX]).max() > 0.1  # the terminal residual contributes


@pytest.mark.parametrize("qp", [TIGHT, HP])
def test_sqp_with_parameters_matches_ipopt(qp):
    s = RTISolver(ocp(), qp)
    s.reset(X0)
    out = s.solve_sqp(X0, REF, max_iter=100, tol=1e-10, params=params())
    assert out.converged
    ip = s.solve_ipopt(X0, REF)
    assert not ip.failed
    np.testing.assert_allclose(s.solution[1], ip.u_plan, atol=1e-6)
    np.testing.assert_allclose(s.solution[0], ip.x_plan, atol=1e-7)
    u_a = s.solution[1]
    s.solve_sqp(X0, REF, max_iter=100, tol=1e-10, params=params(5))  # the parameters matter
    assert np.abs(s.solution[1] - u_a).max() > 1e-2


def test_constant_parameter_vector_and_rti_steps():
    s = RTISolver(ocp(terminal_residual=None, W_N=None), TIGHT)
    s.reset(X0)
    x = X0.copy()
    for _ in range(20):
        s.prepare(REF, params=np.array([2.0, 0.0]))
        r = s.feedback(x)
        assert not r.failed
        x = np.asarray(dyn_p()(x, r.u, [2.0, 0.0])).ravel()
    np.testing.assert_allclose(s.params, np.tile([2.0, 0.0], (N + 1, 1)))


def test_two_argument_functions_still_work_with_parameters():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    y2 = ca.Function("y", [x, u], [ca.sin(x[0]) + u[0]])
    a = RTISolver(make_ocp(residual=y2, W=np.eye(1)), TIGHT)
    b = RTISolver(make_ocp(residual=y2, W=np.eye(1), n_p=3), TIGHT)
    for s in (a, b):
        s.reset(X0)
    a.solve_sqp(X0, REF, tol=1e-10)
    b.solve_sqp(X0, REF, tol=1e-10, params=np.ones((N + 1, 3)))
    np.testing.assert_allclose(a.solution[1], b.solution[1], atol=1e-8)


def test_parameter_errors():
    with pytest.raises(ConfigError, match="residual"):
        make_ocp(residual=res_p(), W=W)  # 3 inputs need n_p > 0
    with pytest.raises(ConfigError, match="F"):
        make_ocp(F=dyn_p(), n_p=3)  # wrong parameter size
    with pytest.raises(ConfigError, match="W_N"):
        ocp(W_N=None)
    with pytest.raises(ConfigError, match="n_p"):
        make_ocp(n_p=-1)
    s = RTISolver(ocp(), TIGHT)
    with pytest.raises(SolverError, match="params"):
        s.prepare(REF, params=np.zeros((N, 2)))
