"""General nonlinear path constraints h_lo <= h(x_i, u_i) <= h_hi (hard or soft, eqs. 5.16-5.17) with both
QP back ends: inactive slacks when feasible, feasible QPs from infeasible starts, IPOPT agreement, HPIPM
equal to OSQP."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gpmpc.errors import ConfigError
from gpmpc.ocp.qp import SOLVED
from gpmpc.ocp.rti import RTISolver
from tests.ocp.test_rti import REF, X0, make_ocp
from tests.ocp.test_rti import TIGHT as _TIGHT

TIGHT = {**_TIGHT, "eps_abs": 1e-9, "eps_rel": 1e-9}
HP = {"backend": "hpipm", "inf": 1e4}
SOFT = {"h_slack_l1": 300.0, "h_slack_l2": 10.0}


def acc() -> ca.Function:
    """Pendulum acceleration (x, u) -> -2 sin(theta) + u (the 'qdd' of the NMPC use case)."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    return ca.Function("acc", [x, u], [-2.0 * ca.sin(x[0]) + u[0]])


def vel() -> ca.Function:
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    return ca.Function("vel", [x, u], [x[1]])


def acc_ocp(**over):
    return make_ocp(path_constraint=acc(), h_min=[-0.6], h_max=[0.6], **over)


def slacks(s):
    return s._z[s._n - s._nSh :]


@pytest.mark.parametrize("qp", [TIGHT, HP])
def test_hard_constraint_is_active_and_matches_ipopt(qp):
    s = RTISolver(acc_ocp(), qp)
    s.reset(X0)
    assert s.solve_sqp(X0, REF, max_iter=100, tol=1e-9).converged
    x, u = s.solution
    a = -2.0 * np.sin(x[:-1, 0]) + u[:, 0]
    assert np.abs(a).max() == pytest.approx(0.6, abs=1e-6)  # active
    ip = s.solve_ipopt(X0, REF)
    np.testing.assert_allclose(u, ip.u_plan, atol=1e-5)
    free = RTISolver(make_ocp(), TIGHT)
    free.reset(X0)
    free.solve_sqp(X0, REF, tol=1e-9)
    assert np.abs(free.solution[1] - u).max() > 1e-2


@pytest.mark.parametrize("qp", [TIGHT, HP])
def test_soft_inactive_when_feasible(qp):
    hard, soft = RTISolver(acc_ocp(), qp), RTISolver(acc_ocp(**SOFT), qp)
    for s in (hard, soft):
        s.reset(X0)
        assert s.solve_sqp(X0, REF, max_iter=100, tol=1e-8).converged
    np.testing.assert_allclose(soft.solution[1], hard.solution[1], atol=1e-5)
    assert np.abs(slacks(soft)).max() < 1e-6


@pytest.mark.parametrize("qp", [TIGHT, HP])
def test_soft_feasible_from_infeasible_start(qp):
    x0 = np.array([0.0, 0.8])  # |omega| <= 0.1 violated at stage 0 (fixed by x0)
    narrow = {"path_constraint": vel(), "h_min": [-0.1], "h_max": [0.1]}
    hard = RTISolver(make_ocp(**narrow), qp)
    hard.reset(x0)
    hard.prepare(REF)
    assert hard.feedback(x0).failed
    soft = RTISolver(make_ocp(**narrow, **SOFT), qp)
    soft.reset(x0)
    soft.prepare(REF)
    r = soft.feedback(x0)
    assert not r.failed and r.status == SOLVED
    sl = slacks(soft)
    assert sl[0] == pytest.approx(0.7, abs=1e-5) and np.all(sl >= -1e-7)
    assert soft.solve_sqp(x0, REF, max_iter=100, tol=1e-8).converged
    ip = soft.solve_ipopt(x0, REF)
    np.testing.assert_allclose(soft.solution[1], ip.u_plan, atol=1e-4)


def acc_vel() -> ca.Function:
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    return ca.Function("h", [x, u], [ca.vertcat(-2.0 * ca.sin(x[0]) + u[0], x[1])])


@pytest.mark.parametrize("backend", ["hpipm", "hpipm_casadi", "riccati"])
def test_hpipm_equals_osqp_on_soft_problem(backend):
    # soft bounds on the acceleration and on qd (the NMPC use case); x0 violates the qd bound
    kw = {"path_constraint": acc_vel(), "h_min": [-0.6, -0.3], "h_max": [0.6, 0.3], **SOFT}
    x0 = np.array([0.0, 0.35])
    out = []
    for qp in ({"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 100000}, {**HP, "backend": backend}):
        s = RTISolver(make_ocp(**kw), qp)
        s.reset(x0)
        s.prepare(REF)
        r = s.feedback(x0)  # one RTI QP (ADMM needs ~1e4 iterations here, HPIPM ~10)
        assert r.status == SOLVED
        out.append((s.solution[1], slacks(s), s._y.copy()))
    np.testing.assert_allclose(out[0][0], out[1][0], atol=1e-5)
    np.testing.assert_allclose(out[0][1], out[1][1], atol=1e-5)
    if backend in (
        "hpipm",
        "riccati",
    ):  # multipliers of every row (soft rows and s >= 0 rows included) in OSQP's convention
        np.testing.assert_allclose(out[1][2], out[0][2], atol=1e-3 * max(1.0, np.abs(out[0][2]).max()))
    assert out[1][1][1] == pytest.approx(0.05, abs=1e-6)  # qd slack of stage 0 (0.35 - 0.3)


def test_path_config_errors():
    with pytest.raises(ConfigError, match="h_min"):
        make_ocp(h_min=[0.0])
    with pytest.raises(ConfigError, match="exceeds"):
        make_ocp(path_constraint=acc(), h_min=[1.0], h_max=[0.0])
    with pytest.raises(ConfigError, match="path_constraint"):
        make_ocp(path_constraint=ca.Function("h", [ca.SX.sym("x", 2)], [1.0]))
