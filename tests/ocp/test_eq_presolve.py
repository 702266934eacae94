"""Equality-constrained presolve (unconstrained_first): equals the QP solution when no bound is active, defers to the
QP solver when one is, applies only to fixed QPs."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gpmpc.ocp.problem import OCP
from gpmpc.ocp.rti import RTISolver

TIGHT = {"eps_abs": 1e-12, "eps_rel": 1e-12, "polish": True, "max_iter": 50000}
A = np.array([[1.0, 0.1], [0.0, 1.0]])
B = np.array([[0.005], [0.1]])
N = 12


def _ocp(**over) -> OCP:
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    F = ca.Function("di", [x, u], [ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u) + np.array([0.0, 0.01])])
    kw = dict(
        N=N,
        nx=2,
        nu=1,
        F=F,
        affine=True,
        Q=np.diag([10.0, 1.0]),
        R=np.eye(1) * 0.1,
        P=np.diag([20.0, 2.0]),
        x_min=[-2.0, -0.8],
        x_max=[2.0, 0.8],
        u_min=[-1.5],
        u_max=[1.5],
    )
    kw.update(over)
    return OCP(**kw)


def _solve(ocp: OCP, x0, ref, first: bool):
    s = RTISolver(ocp, TIGHT, unconstrained_first=first)
    s.reset(x0)
    s.prepare(ref)
    return s, s.feedback(x0)


@pytest.mark.parametrize("soft", [None, {"slack_l1": [10.0, 10.0], "slack_l2": [100.0, 100.0]}])
def test_inactive_bounds_give_the_qp_solution_without_the_solver(soft):
    ocp = _ocp(**(soft or {}))
    rng = np.random.default_rng(0)
    ref = np.column_stack([0.2 * np.sin(np.arange(N + 1) * 0.3), np.zeros(N + 1)])
    x0 = np.array([0.05, 0.0]) + 0.01 * rng.standard_normal(2)
    s, fast = _solve(ocp, x0, ref, first=True)
    _, slow = _solve(ocp, x0, ref, first=False)
    assert s.presolve is not None and s.presolve.hits == 1 and fast.qp_iter == 0 and not fast.failed
    assert slow.qp_iter > 0
    np.testing.assert_allclose(fast.x_plan, slow.x_plan, atol=1e-8)
    np.testing.assert_allclose(fast.u_plan, slow.u_plan, atol=1e-8)


def test_active_bound_defers_to_the_qp_solver():
    ref = np.tile([1.5, 0.0], (N + 1, 1))  # far target: |u| <= 1.5 and |qd| <= 0.8 become active
    s, fast = _solve(_ocp(), np.zeros(2), ref, first=True)
    _, slow = _solve(_ocp(), np.zeros(2), ref, first=False)
    assert s.presolve.calls == 1 and s.presolve.hits == 0 and fast.qp_iter > 0
    assert np.max(np.abs(fast.u_plan)) == pytest.approx(1.5, abs=1e-6)
    np.testing.assert_allclose(fast.u_plan, slow.u_plan, atol=1e-8)


def test_ignored_when_the_qp_changes_between_steps():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    pend = ca.Function("p", [x, u], [ca.vertcat(x[0] + 0.1 * x[1], x[1] + 0.1 * (-2 * ca.sin(x[0]) + u[0]))])
    s = RTISolver(_ocp(F=pend, affine=False), TIGHT, unconstrained_first=True)
    assert s.presolve is None
    y = ca.Function("y", [x, u], [ca.vertcat(ca.sin(x[0]), u)])  # nonlinear residual: Hessian changes
    s = RTISolver(_ocp(residual=y, W=np.eye(2)), TIGHT, unconstrained_first=True)
    assert s.presolve is None
    lin = ca.Function("y", [x, u], [ca.vertcat(2 * x[0] - u, u)])  # linear residual: fixed Hessian
    assert RTISolver(_ocp(residual=lin, W=np.eye(2)), TIGHT, unconstrained_first=True).presolve is not None
