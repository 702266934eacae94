"""SQP-RTI engine on small generic OCPs: fixed point, IPOPT agreement, shifting, margins, failure
handling."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gpmpc.errors import ConfigError, NonFiniteDataError, SolverError
from gpmpc.ocp.problem import OCP
from gpmpc.ocp.qp import MAX_ITER_REACHED
from gpmpc.ocp.rti import NON_FINITE_LINEARISATION, RTISolver

TS, N = 0.1, 10
TIGHT = {"eps_abs": 1e-12, "eps_rel": 1e-12, "polish": True, "max_iter": 50000}


def pendulum(ts: float = TS) -> ca.Function:
    """Forward-Euler pendulum x = [theta, omega], u = torque."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    return ca.Function("pend", [x, u], [ca.vertcat(x[0] + ts * x[1], x[1] + ts * (-2.0 * ca.sin(x[0]) + u[0]))])


def casadi_margins(N: int = N) -> ca.Function:
    X, U = ca.SX.sym("X", 2, N + 1), ca.SX.sym("U", 1, N)
    return ca.Function("m", [X, U], [0.02 * ca.sqrt(1.0 + X**2) + 0.01 * ca.repmat(ca.horzcat(U, U[:, -1]) ** 2, 2, 1)])


def numpy_margins(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    uu = np.concatenate([u[:, 0], u[-1:, 0]])
    return 0.02 * np.sqrt(1.0 + x**2) + 0.01 * uu[:, None] ** 2


def make_ocp(margin_fn=None, **over) -> OCP:
    kw = dict(
        N=N,
        nx=2,
        nu=1,
        F=pendulum(),
        Q=np.diag([10.0, 1.0]),
        R=np.eye(1) * 0.1,
        P=np.diag([20.0, 2.0]),
        x_min=[-np.inf, -0.8],
        x_max=[np.inf, 0.8],
        u_min=[-1.5],
        u_max=[1.5],
        margin_fn=margin_fn,
    )
    kw.update(over)
    return OCP(**kw)


REF = np.tile([1.0, 0.0], (N + 1, 1))
X0 = np.array([0.0, 0.3])


@pytest.mark.parametrize("hook", [None, "casadi", "numpy"])
def test_sqp_fixed_point_and_ipopt_agreement(hook):
    margin_fn = {None: None, "casadi": casadi_margins(), "numpy": numpy_margins}[hook]
    s = RTISolver(make_ocp(margin_fn), TIGHT)
    s.reset(X0)
    out = s.solve_sqp(X0, REF, max_iter=100, tol=1e-11)
    assert out.converged, out.step_norm
    x_conv, u_conv = s.solution
    # the velocity bound is active somewhere (the test exercises the constraints)
    hi = 0.8 - (s.margins[1:, 1] if hook else 0.0)
    assert np.max(x_conv[1:, 1] - hi) > -1e-6
    # one more RTI step without shift from the converged point is a fixed point
    s.prepare(REF, shift=False)
    res = s.feedback(X0)
    assert not res.failed and res.qp_iter <= 10  # primal-dual warm start at the solution
    assert np.max(np.abs(res.x_plan - x_conv)) < 1e-7 and np.max(np.abs(res.u_plan - u_conv)) < 1e-7
    # converged SQP == IPOPT on the same OCP (margins fixed at the converged linearisation)
    ref_sol = s.solve_ipopt(X0, REF)
    assert not ref_sol.failed, ref_sol.status
    np.testing.assert_allclose(ref_sol.x_plan, x_conv, atol=1e-5)
    np.testing.assert_allclose(ref_sol.u_plan, u_conv, atol=1e-5)
    if hook:
        assert res.margins.shape == (N + 1, 2) and np.all(res.margins > 0)
    else:
        assert res.margins is None


def test_casadi_and_numpy_hooks_agree():
    a, b = RTISolver(make_ocp(casadi_margins()), TIGHT), RTISolver(make_ocp(numpy_margins), TIGHT)
    for s in (a, b):
        s.reset(X0)
        s.prepare(REF)
    np.testing.assert_allclose(a.margins, b.margins, rtol=1e-12)
    np.testing.assert_allclose(a.feedback(X0).u_plan, b.feedback(X0).u_plan, atol=1e-8)


def test_affine_offset_dynamics_are_exact():
    """x+ = A x + B u + d: the QP constraint offset c_i must reproduce the dynamics exactly."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    A, B, d = (np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]]), np.array([0.01, -0.02]))
    F = ca.Function("aff", [x, u], [ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u) + d])
    for affine in (True, False):
        s = RTISolver(make_ocp(F=F, affine=affine, x_min=[-np.inf] * 2, x_max=[np.inf] * 2), TIGHT)
        s.reset(X0)
        s.prepare(REF)
        res = s.feedback(X0)
        pred = res.x_plan[:-1] @ A.T + res.u_plan @ B.T + d
        np.testing.assert_allclose(res.x_plan[1:], pred, atol=1e-9)
        np.testing.assert_allclose(res.x_plan[0], X0, atol=1e-12)


def test_shift_duplicates_last_stage_and_times_are_reported():
    s = RTISolver(make_ocp(), {"eps_abs": 1e-8, "eps_rel": 1e-8})
    s.reset(X0)
    s.prepare(REF)
    first = s.feedback(X0)
    t_prep = s.prepare(REF, shift=True)
    xb, ub = s.linearisation_point
    np.testing.assert_array_equal(xb[:-1], first.x_plan[1:])
    np.testing.assert_array_equal(xb[-1], first.x_plan[-1])
    np.testing.assert_array_equal(ub[:-1], first.u_plan[1:])
    np.testing.assert_array_equal(ub[-1], first.u_plan[-1])
    second = s.feedback(first.x_plan[1])
    assert second.t_prep_ms == pytest.approx(t_prep) and second.t_feedback_ms > 0


def test_qp_failure_keeps_shifted_plan():
    s = RTISolver(make_ocp(), {"max_iter": 1, "check_termination": 1, "eps_abs": 1e-12, "eps_rel": 1e-12})
    s.reset(X0)
    s.prepare(REF)
    res = s.feedback(X0)
    assert res.failed and res.status == MAX_ITER_REACHED
    xb, ub = s.linearisation_point
    np.testing.assert_array_equal(res.x_plan, xb)
    np.testing.assert_array_equal(res.u, ub[0])


def test_non_finite_linearisation_falls_back():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    F = ca.Function("sq", [x, u], [ca.vertcat(x[0] + TS * x[1], x[1] + TS * (ca.sqrt(x[0] + 1.0) + u[0]))])
    s = RTISolver(make_ocp(F=F), TIGHT)
    s.reset(np.array([-3.0, 0.0]))  # sqrt of a negative number on the linearisation trajectory
    s.prepare(REF)
    res = s.feedback(np.array([-3.0, 0.0]))
    assert res.failed and res.status == NON_FINITE_LINEARISATION
    np.testing.assert_array_equal(res.x_plan, np.tile([-3.0, 0.0], (N + 1, 1)))
    # recovers once the plan is re-initialised in the valid region
    s.reset(X0)
    s.prepare(REF)
    assert not s.feedback(X0).failed


def test_margin_larger_than_box_is_capped_and_an_infeasible_tightening_falls_back_to_the_box():
    """Huge margins (e.g. a GP with a huge variance): the box keeps 10 % of its width, never a point, and a QP the
    tightening makes infeasible is solved once more without it (not a failure, not a replayed stale plan)."""
    from gpmpc.ocp.rti import SOLVED_UNTIGHTENED

    big = lambda x, u: np.full((N + 1, 2), 5.0)  # noqa: E731
    s = RTISolver(make_ocp(big, x_min=[-1.0, -0.8], x_max=[3.0, 0.8]), {"max_iter": 4000})
    s.reset(X0)
    s.prepare(REF)
    np.testing.assert_allclose(s._l_xb, np.tile([-1.0 + 1.8, -0.8 + 0.72], (N, 1)))  # 0.9 of the half-widths
    np.testing.assert_allclose(s._u_xb, np.tile([3.0 - 1.8, 0.8 - 0.72], (N, 1)))
    res = s.feedback(X0)  # X0 lies outside the narrowed box at stage 1: infeasible with the margins
    assert not res.failed and res.status == SOLVED_UNTIGHTENED
    inside = (res.x_plan[1:] >= np.array([-1.0, -0.8]) - 1e-4) & (res.x_plan[1:] <= np.array([3.0, 0.8]) + 1e-4)
    assert inside.all()  # the nominal box holds
    with pytest.raises(ConfigError, match="margin_cap"):
        make_ocp(big, margin_cap=1.5)


def test_misuse_raises_typed_errors():
    s = RTISolver(make_ocp())
    with pytest.raises(SolverError):
        s.feedback(X0)  # no prepare
    with pytest.raises(SolverError):
        s.prepare(REF[:-1])
    ref = REF.copy()
    ref[3, 1] = np.nan
    with pytest.raises(NonFiniteDataError):
        s.prepare(ref)
    s.prepare(REF)
    with pytest.raises(NonFiniteDataError):
        s.feedback(np.array([np.inf, 0.0]))
