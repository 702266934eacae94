"""GP-MPC (5.9): RTI fixed point, IPOPT agreement, tightening, consistency with linear MPC,
failures, config."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gpmpc.control.chance import margin_function
from gpmpc.control.gp_mpc import GPMPC
from gpmpc.control.linear_mpc import LinearMPC
from gpmpc.errors import ConfigError
from gpmpc.ocp.rti import NON_FINITE_LINEARISATION

from . import WEIGHTS, linear_gp, planar_limits, sinusoid_reference, toy_gp

TS, N = 0.05, 10
TIGHT = {"eps_abs": 1e-12, "eps_rel": 1e-12, "polish": True, "max_iter": 50000}
NOISE = [1e-3, 2e-3]
REF = np.tile([1.0, -1.0, 0.0, 0.0], (N + 1, 1))  # far step: the velocity bounds become active
X0 = np.zeros(4)


@pytest.fixture(scope="module")
def gp() -> ca.Function:
    return toy_gp(seed=0)


def make(gp_fn, **over) -> GPMPC:
    kw = dict(limits=planar_limits(), ts=TS, horizon=N, gp=gp_fn, gp_noise_var=NOISE, qp=TIGHT, **WEIGHTS)
    kw.update(over)
    return GPMPC(**kw)


def test_converged_rti_is_fixed_point_and_matches_ipopt(gp):
    c = make(gp)
    assert (c.name, c.nx, c.nu, c.horizon) == ("gp_mpc", 4, 2, N)
    c.reset(X0)
    out = c.solver.solve_sqp(X0, REF, max_iter=100, tol=1e-11)
    assert out.converged, out.step_norm
    x_conv, u_conv = c.solver.solution
    margins = c.solver.margins
    # tightened velocity bound active (4.51)
    assert np.max(np.abs(x_conv[1:, 2:]) - (1.0 - margins[1:, 2:])) > -1e-7
    c.solver.prepare(REF, shift=False)  # one more RTI step at the converged point
    res = c.feedback(X0)
    assert not res.failed
    assert np.max(np.abs(res.x_plan - x_conv)) < 1e-7 and np.max(np.abs(res.u_plan - u_conv)) < 1e-7
    ipopt = c.solver.solve_ipopt(X0, REF)
    assert not ipopt.failed, ipopt.status
    np.testing.assert_allclose(ipopt.x_plan, x_conv, atol=1e-5)
    np.testing.assert_allclose(ipopt.u_plan, u_conv, atol=1e-5)


def test_margins_follow_the_shifted_plan(gp):
    c = make(gp, qp=None)
    c.reset(X0)
    c.prepare(REF)
    first = c.feedback(X0)
    c.prepare(REF)
    res = c.feedback(first.x_plan[1])
    xb, ub = c.solver.linearisation_point
    f = margin_function(gp, _prior(c), c.Bd, N, 0.0456, np.asarray(NOISE))
    np.testing.assert_allclose(res.margins, np.asarray(f(xb.T, ub.T)).T, rtol=1e-10, atol=1e-14)
    assert res.margins.shape == (N + 1, 4) and np.all(res.margins[0] == 0.0) and np.all(res.margins[1, 2:] > 0)
    planned_qd = np.abs(res.x_plan[1:, 2:])
    assert np.all(planned_qd <= 1.0 - res.margins[1:, 2:] + 1e-4)


def _prior(c: GPMPC) -> ca.Function:
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    return ca.Function("prior", [x, u], [ca.mtimes(ca.DM(c.A), x) + ca.mtimes(ca.DM(c.B), u)])


def test_without_tightening_margins_are_none_and_plan_is_less_cautious(gp):
    tight, loose = make(gp), make(gp, tighten=False)
    for c in (tight, loose):
        c.reset(X0)
        c.prepare(REF)
    rt, rl = tight.feedback(X0), loose.feedback(X0)
    assert rl.margins is None and rt.margins is not None
    assert np.max(np.abs(rl.x_plan[:, 2:])) > np.max(np.abs(rt.x_plan[:, 2:])) + 1e-3


def test_zero_gp_reduces_to_linear_mpc():
    zero = linear_gp(np.zeros((2, 6)), np.zeros(2))
    g = make(zero, gp_noise_var=[0.0, 0.0], horizon=N)
    lin = LinearMPC(limits=planar_limits(), ts=TS, horizon=N, qp=TIGHT, **WEIGHTS)
    x0 = np.array([0.1, -0.2, 0.3, 0.0])
    for c in (g, lin):
        c.reset(x0)
        c.prepare(REF)
    rg, rl = g.feedback(x0), lin.feedback(x0)
    np.testing.assert_allclose(rg.u_plan, rl.u_plan, atol=1e-7)
    np.testing.assert_array_equal(rg.margins, 0.0)
    np.testing.assert_allclose(g.P, lin.P)


def test_gp_knowledge_improves_prediction_and_tracking(gp):
    """Plant = prior + B_d * GP mean: GP-MPC predicts the next state exactly and tracks better."""
    ts, horizon = 0.01, 12
    g = make(gp, ts=ts, horizon=horizon, qp=None)
    lin = LinearMPC(limits=planar_limits(), ts=ts, horizon=horizon, **WEIGHTS)
    errs, pred = {}, {}
    for c in (g, lin):
        x = np.zeros(4)
        c.reset(x)
        e, p = [], []
        for k in range(250):
            ref = sinusoid_reference(k, horizon, ts, amp=0.4)
            c.prepare(ref)
            res = c.feedback(x)
            assert not res.failed and res.t_prep_ms > 0 and res.t_feedback_ms > 0
            d = np.asarray(gp(np.concatenate([x, res.u]))[0]).ravel()
            x = g.A @ x + g.B @ res.u + g.Bd @ d  # (5.7) without process noise
            e.append(np.abs(x[:2] - ref[1, :2]).max())
            p.append(np.abs(x - res.x_plan[1]).max())
        errs[c.name], pred[c.name] = np.mean(e[50:]), np.max(p[50:])
    assert pred["gp_mpc"] < 1e-6 < 1e-4 < pred["linear_mpc"], pred
    assert errs["gp_mpc"] < 0.75 * errs["linear_mpc"], errs


def test_gp_eval_matches_function(gp):
    c = make(gp)
    x, u = np.array([0.1, 0.2, -0.3, 0.4]), np.array([0.5, -0.6])
    mean, var = c.gp_eval(x, u)
    m_ref, v_ref = gp(np.concatenate([x, u]))
    np.testing.assert_allclose(mean, np.asarray(m_ref).ravel(), rtol=1e-14)
    np.testing.assert_allclose(var, np.asarray(v_ref).ravel(), rtol=1e-14)
    assert mean.shape == (2,) and var.shape == (2,)


def test_non_finite_gp_falls_back_without_raising():
    z = ca.SX.sym("z", 6)
    nan_gp = ca.Function("nan_gp", [z], [ca.vertcat(ca.sqrt(z[0]), 0.0 * z[1]), ca.vertcat(0.1, 0.1) + 0 * z[0]])
    c = make(nan_gp)
    x0 = np.array([-0.5, 0.0, 0.0, 0.0])  # sqrt(q1 < 0) on the linearisation trajectory
    c.reset(x0)
    c.prepare(REF)
    res = c.feedback(x0)
    assert res.failed and res.status == NON_FINITE_LINEARISATION
    np.testing.assert_array_equal(res.x_plan, np.tile(x0, (N + 1, 1)))
    np.testing.assert_array_equal(res.u, np.zeros(2))


@pytest.mark.parametrize(
    "over, field",
    [
        ({"gp_noise_var": [1e-3]}, "gp_noise_var"),
        ({"gp_noise_var": [1e-3, -1.0]}, "gp_noise_var"),
        ({"epsilon": 0.0}, "epsilon"),
        ({"epsilon": 1.5}, "epsilon"),
        ({"gp": "not a function"}, "gp"),
        ({"r_weight": [1.0, -2.0]}, "r_weight"),
        ({"horizon": 0}, "horizon"),
    ],
)
def test_bad_config_names_the_field(gp, over, field):
    with pytest.raises(ConfigError) as exc:
        make(gp, **over)
    assert exc.value.field == field


def test_gp_with_wrong_input_size_rejected():
    z = ca.SX.sym("z", 4)
    bad = ca.Function("bad", [z], [z[:2], z[:2]])
    with pytest.raises(ConfigError) as exc:
        make(bad, field_prefix="controller.mpc")
    assert exc.value.field == "controller.mpc.gp"


def test_process_noise_widens_the_margins(gp):
    with_noise, without = make(gp, qp=None), make(gp, qp=None, include_process_noise=False)
    for c in (with_noise, without):
        c.reset(X0)
        c.prepare(REF)
    mw, mo = with_noise.feedback(X0).margins, without.feedback(X0).margins
    assert np.all(mw[1, 2:] > mo[1, 2:]) and np.all(mw[2:] > mo[2:])


def test_a_gp_with_huge_variance_degrades_to_the_nominal_box_instead_of_failing_every_step():
    """Huge latent variance: the tightened box keeps (1 - margin_cap) of its width and, where even that is
    infeasible (the state already outside it), the step is solved without the tightening; no step replays a stale
    plan, the plan respects the nominal bounds."""
    from gpmpc.ocp.rti import SOLVED_UNTIGHTENED

    c = make(linear_gp(np.zeros((2, 6)), np.array([1e6, 1e6])), qp=None)
    x0 = np.array([0.2, -0.1, 0.6, -0.5])  # fast: outside the narrowed velocity box
    c.reset(x0)
    statuses = []
    x = x0.copy()
    for _ in range(6):
        c.prepare(REF)
        res = c.feedback(x)
        statuses.append(res.status)
        assert not res.failed
        assert np.all(np.abs(res.x_plan[1:, 2:]) <= 1.0 + 1e-3)  # the nominal |qd| <= 1 holds
        m = c.solver.margins[1:, 2:]
        assert np.all(m <= 0.9 * 1.0 + 1e-12) and np.all(m > 0.5)  # capped, not collapsed to a point
        x = c.A @ x + c.B @ res.u
    assert SOLVED_UNTIGHTENED in statuses
