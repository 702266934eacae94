"""Planar-arm NMPC (5.6): SQP vs IPOPT, RTI fixed point, torque-input closed loop, ERK4, config errors."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from gpmpc.closed_loop import run_closed_loop
from gpmpc.control.nmpc import NMPC, erk4
from gpmpc.errors import ConfigError
from gpmpc.ocp.problem import OCP
from gpmpc.robots.limits import JointLimits
from gpmpc.robots.planar2 import Planar2Model, Planar2Params
from gpmpc.sim.erk4 import ERK4Simulator

LIM = JointLimits.symmetric([np.pi] * 2, [1.0] * 2, [8.0] * 2)
PRIOR = Planar2Model(Planar2Params(link_length=(1.0, 1.0), mass=(4.0, 6.25), inertia=(5e-3, 7.813e-3)))
KW = dict(
    limits=LIM,
    ts=0.01,
    prior_model=PRIOR,
    q_weight=[100.0, 100.0],
    qd_weight=[10.0, 10.0],
    r_qdd_weight=[1.0, 1.0],
    r_tau_weight=[1e-6, 1e-6],
    tau_max=[250.0, 100.0],
)
TIGHT = {"eps_abs": 1e-11, "eps_rel": 1e-11, "polish": True, "max_iter": 100000}
X0 = np.array([0.2, 1.3, 0.0, 0.0])


def _ref(N: int) -> np.ndarray:
    return np.tile([0.5, 1.0, 0.0, 0.0], (N + 1, 1))


@pytest.mark.parametrize("qp_solver", ["osqp", "hpipm"])
def test_sqp_matches_ipopt_and_is_a_fixed_point(qp_solver):
    c = NMPC(**KW, horizon=8, qp=TIGHT, qp_solver=qp_solver, hpipm={"inf": 1e4})
    c.reset(X0)
    out = c.solver.solve_sqp(X0, _ref(8), max_iter=100, tol=1e-9)
    assert out.converged, out.step_norm
    ip = c.solver.solve_ipopt(X0, _ref(8))
    assert not ip.failed
    x, u = c.solver.solution
    np.testing.assert_allclose(u, ip.u_plan, atol=1e-5 * 250)
    np.testing.assert_allclose(x, ip.x_plan, atol=1e-7)
    assert np.abs(u[0]).max() > 10.0  # gravity compensation: a non-trivial torque plan
    # prepare + feedback at the converged point (no shift) reproduces it
    c.solver.prepare(_ref(8), shift=False)
    r = c.solver.feedback(X0)
    np.testing.assert_allclose(r.u_plan, u, atol=1e-6)


def test_closed_loop_applies_torque_and_tracks():
    c = NMPC(**KW, horizon=24)
    assert c.input_kind == "torque"
    sim = ERK4Simulator(PRIOR, dt=0.001, control_period=0.01, velocity_noise_std=0.0, seed=0)
    applied = []

    class Spy:
        def __init__(self, s):
            self.s, self.control_period, self.nq = s, s.control_period, 2

        def reset(self, q0, qd0):
            self.s.reset(q0, qd0)

        def measure(self):
            return self.s.measure()

        @property
        def true_state(self):
            return self.s.true_state

        def step(self, tau):
            applied.append(np.array(tau))
            self.s.step(tau)

    ref = np.tile([0.5, 1.0, 0.0, 0.0], (300, 1))

    def no_inverse_dynamics(q, qd, u):
        raise AssertionError("torque controllers must not go through the inverse dynamics")

    out = run_closed_loop(
        sim=Spy(sim),
        controller=c,
        prior_inverse_dynamics=no_inverse_dynamics,
        reference=ref,
        q0=X0[:2],
        qd0=X0[2:],
        steps=250,
        writer=None,
    )
    assert out.failures == 0
    err = np.abs(sim.true_state - ref[0])
    assert err[:2].max() < 1e-2 and err[2:].max() < 2e-2, err  # started 0.3 rad away
    assert np.all(np.abs(np.array(applied)) <= np.array([250.0, 100.0]) + 1e-6)


def test_erk4_matches_exact_linear_solution():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    A = np.array([[0.0, 1.0], [-4.0, -0.3]])
    f = ca.Function("f", [x, u], [ca.mtimes(ca.DM(A), x) + ca.vertcat(0, u)])
    exact = expm(A * 0.1) @ np.array([1.0, 0.0])
    e1 = np.abs(np.asarray(erk4(f, 0.1, 1)([1.0, 0.0], 0.0)).ravel() - exact).max()
    e4 = np.abs(np.asarray(erk4(f, 0.1, 4)([1.0, 0.0], 0.0)).ravel() - exact).max()
    assert e1 < 1e-4 and e4 < e1 / 100  # fourth order: 4 sub-steps -> ~256x smaller


@pytest.mark.parametrize(
    "over, field",
    [
        ({"rk4_steps": 0}, "rk4_steps"),
        ({"tau_max": [1.0, -1.0]}, "tau_max"),
        ({"prior_model": 3}, "prior_model"),
        ({"qp_solver": "x"}, "qp_solver"),
    ],
)
def test_config_errors(over, field):
    with pytest.raises(ConfigError, match=field):
        NMPC(**{**KW, "horizon": 4, **over}, field_prefix="controller.mpc")


def test_prior_model_from_parameters():
    params = {"link_length": [1.0, 1.0], "mass": [4.0, 6.25], "inertia": [5e-3, 7.813e-3], "gravity": 9.81}
    a, b = NMPC(**{**KW, "prior_model": params}, horizon=4), NMPC(**KW, horizon=4)
    np.testing.assert_allclose(np.asarray(a.dynamics(X0, [10.0, 2.0])), np.asarray(b.dynamics(X0, [10.0, 2.0])))


def test_residual_validation():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    F = ca.Function("F", [x, u], [x])
    kw = dict(
        N=3, nx=2, nu=1, F=F, Q=np.eye(2), R=np.eye(1), P=np.eye(2), x_min=[-1, -1], x_max=[1, 1], u_min=[-1], u_max=[1]
    )
    with pytest.raises(ConfigError, match="W"):
        OCP(**kw, W=np.eye(1))
    with pytest.raises(ConfigError, match="W"):
        OCP(**kw, residual=ca.Function("y", [x, u], [x[0] * u]))
    assert OCP(**kw, residual=ca.Function("y", [x, u], [x[0] * u]), W=np.eye(1)).ny == 1


def test_soft_state_knob():
    from gpmpc.control.linear_mpc import LinearMPC

    lin_kw = dict(limits=LIM, ts=0.01, horizon=6, q_weight=[1.0, 1.0], qd_weight=[1.0, 1.0], r_weight=[1.0, 1.0])
    soft = LinearMPC(**lin_kw, soft_state={"l1": 1e3, "l2": 10.0})
    assert soft.solver.ocp.soft and not LinearMPC(**lin_kw).solver.ocp.soft
    np.testing.assert_array_equal(soft.solver.ocp.slack_l1, np.full(4, 1e3))
    c = NMPC(**KW, horizon=4, soft_state={"l1": [1e3, 1e3, 1e3, 1e3]})
    assert c.solver.ocp.soft and np.all(c.solver.ocp.slack_l2 == 0)
    with pytest.raises(ConfigError, match="controller.mpc.soft_state"):
        NMPC(**KW, horizon=4, soft_state={"rho": 1.0}, field_prefix="controller.mpc")


def test_erk4_linearised_matches_automatic_differentiation():
    """Chain-rule ERK4 sensitivities (used for large models) equal AD of the ERK4 map."""
    from gpmpc.control.nmpc import erk4, erk4_linearised

    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    f = ca.Function("f", [x, u], [ca.vertcat(x[2], x[3], ca.sin(x[0]) * u[0] - x[3] ** 2, ca.cos(x[1]) + u[1] * x[2])])
    for steps in (1, 3):
        F, FL = erk4(f, 0.05, steps), erk4_linearised(f, 0.05, steps)
        xs, us = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
        y = F(xs, us)
        jac = ca.Function("j", [xs, us], [y, ca.jacobian(y, xs), ca.jacobian(y, us)])
        rng = np.random.default_rng(steps)
        for _ in range(3):
            xv, uv = rng.normal(size=4), rng.normal(size=2)
            for a, b in zip(jac(xv, uv), FL(xv, uv), strict=True):
                np.testing.assert_allclose(np.asarray(b), np.asarray(a), atol=1e-12)


def test_soft_qdd_bounds_the_planned_acceleration():
    """soft_qdd (5.6e with 5.16-5.17): an aggressive reference makes the unbounded NMPC plan accelerations above
    qdd_max; with the soft bound the SQP solution keeps them at the bound (slacks only for violations)."""
    lim = JointLimits.symmetric([np.pi] * 2, [5.0] * 2, [2.0] * 2)
    kw = {**KW, "limits": lim, "q_weight": [1e4, 1e4], "qp_solver": "hpipm", "hpipm": {"inf": 1e4}}
    qdd_max = []
    for soft in (None, {"l1": 1e4, "l2": 1e4}):
        c = NMPC(**kw, horizon=8, soft_qdd=soft)
        c.reset(X0)
        c.solver.solve_sqp(X0, _ref(8), max_iter=100, tol=1e-9)
        x, tau = c.solver.solution
        qdd = np.array([np.asarray(c.forward_dynamics(xk, uk)).ravel()[2:] for xk, uk in zip(x[:-1], tau, strict=True)])
        qdd_max.append(np.abs(qdd).max())
    assert qdd_max[0] > 3.0  # unbounded: well above the 2 rad/s^2 limit
    assert qdd_max[1] <= 2.0 + 1e-3


def test_soft_qdd_is_validated():
    with pytest.raises(ConfigError, match="soft_qdd"):
        NMPC(**KW, horizon=4, soft_qdd={"l1": -1.0})
