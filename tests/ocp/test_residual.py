"""Nonlinear least-squares residual (Gauss-Newton Hessian, eq. 3.15) in the RTI engine: SQP converges to the
IPOPT optimum with either QP back end; the QP data matches finite differences of the residual cost."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gpmpc.ocp.qp import MAX_ITER_REACHED
from gpmpc.ocp.rti import RTISolver
from tests.ocp.test_rti import REF, TIGHT, X0, make_ocp

W = np.diag([0.5, 0.2])


def residual() -> ca.Function:
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    return ca.Function("y", [x, u], [ca.vertcat(-2.0 * ca.sin(x[0]) + u[0], x[1] * u[0])])


@pytest.mark.parametrize("qp", [TIGHT, {"backend": "hpipm", "inf": 1e4}])
def test_sqp_with_residual_matches_ipopt(qp):
    s = RTISolver(make_ocp(residual=residual(), W=W), qp)
    s.reset(X0)
    out = s.solve_sqp(X0, REF, max_iter=100, tol=1e-10)
    assert out.converged
    ip = s.solve_ipopt(X0, REF)
    np.testing.assert_allclose(s.solution[1], ip.u_plan, atol=1e-6)
    np.testing.assert_allclose(s.solution[0], ip.x_plan, atol=1e-7)
    # the residual matters: without it the optimum is different
    plain = RTISolver(make_ocp(), TIGHT)
    plain.reset(X0)
    plain.solve_sqp(X0, REF, max_iter=100, tol=1e-10)
    assert np.abs(plain.solution[1] - s.solution[1]).max() > 1e-2


def test_gauss_newton_terms_match_finite_differences():
    s = RTISolver(make_ocp(residual=residual(), W=W), TIGHT)
    rng = np.random.default_rng(3)
    s.reset(X0)
    s._z[:] = rng.normal(size=s._z.size) * 0.3
    s.prepare(REF, shift=False)
    y = residual()
    nX = s._nX

    def cost(z):  # 0.5 sum_i ||y(x_i, u_i)||_W^2 (the QP objective's scaling)
        X, U = z[:nX].reshape(-1, 2), z[nX:].reshape(-1, 1)
        return sum(
            0.5 * float(np.asarray(y(X[i], U[i])).ravel() @ W @ np.asarray(y(X[i], U[i])).ravel())
            for i in range(U.shape[0])
        )

    z = s._zb.copy()
    h = 1e-6
    grad = np.array([(cost(z + h * e) - cost(z - h * e)) / (2 * h) for e in np.eye(z.size)])
    # QP gradient at zb = H_gn zb + q_gn (tracking terms removed: Q (x - r), P (x_N - r_N), R u)
    H = np.zeros((z.size, z.size))
    H[s._gn_rows, s._gn_cols] = s._Px[s._gn_pos] - s._gn_base
    H = H + np.triu(H, 1).T
    q_res = s._q.copy()
    q_res[: 10 * 2] -= (-(REF[:10] @ s.ocp.Q)).ravel()
    q_res[10 * 2 : nX] -= -(s.ocp.P @ REF[10])
    np.testing.assert_allclose(H @ z + q_res, grad, atol=1e-6)
    assert np.abs(grad).max() > 0.1


def test_hpipm_max_iter_is_a_failure():
    s = RTISolver(make_ocp(), {"backend": "hpipm", "hpipm": {"iter_max": 2}})
    s.reset(X0)
    s.prepare(REF)
    r = s.feedback(X0)
    assert r.failed and r.status == MAX_ITER_REACHED
