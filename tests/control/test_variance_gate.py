"""GP-MPC's variance gate (issue 21, item 4): off = today's controller bit for bit, w -> 1 on the data and -> 0 far
from it, the gated correction's Jacobian against finite differences, bad knobs named."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from omegaconf import OmegaConf

from gpmpc.control.chance import margin_function
from gpmpc.control.gp_mpc import GPMPC
from gpmpc.control.variance_gate import VarianceGate, gate_weight, gated_gp, parse_variance_gate, prior_variance
from gpmpc.errors import ConfigError
from gpmpc.gp import ExactGP, GPDataset

from . import WEIGHTS, linear_gp, planar_limits, sinusoid_reference, toy_gp

TS, N = 0.05, 10
NOISE = [1e-3, 2e-3]
REF = np.tile([1.0, -1.0, 0.0, 0.0], (N + 1, 1))
SF2 = np.array([0.5, 2.0])  # prior signal variances of the exact GP (original units)
CONF = Path(__file__).resolve().parents[2] / "conf" / "controller" / "gp_mpc.yaml"


@pytest.fixture(scope="module")
def data() -> GPDataset:
    rng = np.random.default_rng(3)
    Z = rng.uniform(-1.0, 1.0, size=(30, 6))
    Y = np.stack([np.sin(2 * Z[:, 0]) + 0.5 * Z[:, 4], np.cos(Z[:, 1] + Z[:, 5])], axis=1)
    return GPDataset(Z, Y)


@pytest.fixture(scope="module")
def exact_gp(data: GPDataset) -> ca.Function:
    """Exact GP with small noise in the export's inducing form (closed-form mean Jacobian)."""
    model = ExactGP.from_hyperparameters(data, lengthscales=0.8, signal_var=SF2, noise_var=1e-8, noise_std_floor=1e-5)
    return model.to_casadi()


def make(gp_fn: ca.Function, **over) -> GPMPC:
    kw = dict(limits=planar_limits(), ts=TS, horizon=N, gp=gp_fn, gp_noise_var=NOISE, **WEIGHTS)
    kw.update(over)
    return GPMPC(**kw)


def closed_loop(c: GPMPC, gp_fn: ca.Function, steps: int = 15) -> np.ndarray:
    """u, plan and margins of ``steps`` RTI steps on the plant prior + B_d * GP mean."""
    x, out = np.zeros(4), []
    c.reset(x)
    for k in range(steps):
        c.prepare(sinusoid_reference(k, N, TS, amp=0.4))
        res = c.feedback(x)
        out.append(np.concatenate([res.u, res.x_plan.ravel(), res.margins.ravel()]))
        x = c.A @ x + c.B @ res.u + c.Bd @ np.asarray(gp_fn(np.concatenate([x, res.u]))[0]).ravel()
    return np.array(out)


def test_gate_off_is_the_ungated_controller_bit_for_bit(exact_gp):
    default, off = make(exact_gp), make(exact_gp, variance_gate=None)
    assert default.variance_gate is None and default.plan_gp is exact_gp
    np.testing.assert_array_equal(closed_loop(default, exact_gp), closed_loop(off, exact_gp))
    assert OmegaConf.load(CONF).mpc.variance_gate is None  # the shipped default is off


def test_prior_variance_is_the_signal_variance(exact_gp):
    np.testing.assert_allclose(prior_variance(exact_gp), SF2, rtol=1e-12)
    np.testing.assert_allclose(prior_variance(toy_gp(seed=0)), [0.5, 0.5], rtol=1e-12)


def test_weight_is_one_on_the_data_and_zero_far_away(exact_gp, data):
    g = gated_gp(exact_gp, VarianceGate(power=2.0))
    w_data = np.asarray(g.map(data.Z.shape[0])(data.Z.T)[3])
    assert w_data.min() > 1 - 1e-4, w_data.min()
    far = np.full(6, 6.0)  # ~ 7 lengthscales from the unit cube
    mean, _, _, w = (np.asarray(o).ravel() for o in g(far))
    assert np.all(w < 1e-12) and np.all(np.abs(mean) < 1e-12)
    assert np.all(np.abs(np.asarray(exact_gp(far)[0])) > 0.1)  # the raw GP reverts to the prior mean instead
    m_in, _, _, w_in = (np.asarray(o).ravel() for o in g(data.Z[0]))
    np.testing.assert_allclose(m_in, data.Y[0], atol=1e-3)  # w ~ 1: the fit is kept


@pytest.mark.parametrize("gate", [VarianceGate(1.0, 0.0), VarianceGate(2.0, 0.1), VarianceGate(1.5, 0.3)])
def test_casadi_weight_equals_the_numpy_formula(exact_gp, gate):
    g = gated_gp(exact_gp, gate)
    Z = np.random.default_rng(0).normal(size=(40, 6)) * 1.5
    mean, var = (np.asarray(o) for o in exact_gp.map(40)(Z.T)[:2])
    gm, gv, _, gw = (np.asarray(o) for o in g.map(40)(Z.T))
    w_np = gate_weight(var, SF2[:, None], gate)
    np.testing.assert_allclose(gw, w_np, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(gm, w_np * mean, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(gv, var)  # the variance is the GP's
    assert 0.05 < np.mean((gw > 0) & (gw < 1))  # the sample covers the graded region


def _fd_jacobian(f, z: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = [(f(z + h * e) - f(z - h * e)) / (2 * h) for e in np.eye(z.size)]
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("which", ["exact", "toy"])
def test_gated_jacobian_matches_finite_differences(exact_gp, which):
    gp_fn = exact_gp if which == "exact" else toy_gp(seed=0)
    g = gated_gp(gp_fn, VarianceGate(power=2.0, floor=0.05))
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(40):
        z = rng.normal(size=6) * 1.2
        w = np.asarray(g(z)[3]).ravel()
        if not np.all((w > 1e-3) & (w < 1 - 1e-3)):  # away from the clip kinks
            continue
        fd = _fd_jacobian(lambda zz: np.asarray(g(zz)[0]).ravel(), z)
        np.testing.assert_allclose(np.asarray(g(z)[2]), fd, rtol=1e-5, atol=1e-7)
        checked += 1
    assert checked >= 5, checked


def test_ocp_linearisation_uses_the_gated_correction(exact_gp):
    c = make(exact_gp, variance_gate={"power": 2.0, "floor": 0.05})
    g = c.plan_gp
    x, u = np.array([0.3, -0.2, 0.8, -0.5]), np.array([0.4, -1.1])
    fx, jx, ju = (np.asarray(o) for o in c.dynamics(x, u))
    d = np.asarray(g(np.concatenate([x, u]))[0]).ravel()
    np.testing.assert_allclose(fx.ravel(), c.A @ x + c.B @ u + c.Bd @ d, rtol=1e-13, atol=1e-15)
    step = lambda xx, uu: np.asarray(c.dynamics(xx, uu)[0]).ravel()  # noqa: E731
    np.testing.assert_allclose(jx, _fd_jacobian(lambda xx: step(xx, u), x), rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(ju, _fd_jacobian(lambda uu: step(x, uu), u), rtol=1e-5, atol=1e-8)
    mean, var = c.gp_eval(x, u)  # logging stays the GP itself
    np.testing.assert_array_equal(mean, np.asarray(exact_gp(np.concatenate([x, u]))[0]).ravel())


def test_a_gp_at_its_prior_variance_everywhere_is_gated_to_the_nominal_model():
    """Constant latent variance = the prior's: w = 0, GP-MPC plans as with a zero mean, same tightening."""
    var = np.array([0.02, 0.03])
    G = np.random.default_rng(2).normal(size=(2, 6))
    gated = make(linear_gp(G, var), variance_gate={"power": 1})
    zero = make(linear_gp(np.zeros((2, 6)), var))
    x0 = np.array([0.1, -0.2, 0.3, 0.0])
    for c in (gated, zero):
        c.reset(x0)
        c.prepare(REF)
    rg, rz = gated.feedback(x0), zero.feedback(x0)
    np.testing.assert_allclose(rg.u_plan, rz.u_plan, atol=1e-9)
    np.testing.assert_allclose(rg.margins, rz.margins, rtol=1e-12)
    xb, ub = gated.solver.linearisation_point
    f = margin_function(gated.plan_gp, _prior(gated), gated.Bd, N, 0.0456, np.asarray(NOISE))
    np.testing.assert_allclose(rg.margins, np.asarray(f(xb.T, ub.T)).T, rtol=1e-10, atol=1e-14)


def _prior(c: GPMPC) -> ca.Function:
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    return ca.Function("prior", [x, u], [ca.mtimes(ca.DM(c.A), x) + ca.mtimes(ca.DM(c.B), u)])


def test_parse_accepts_mappings_and_defaults():
    assert parse_variance_gate(None) is None
    assert parse_variance_gate({}) == VarianceGate(1.0, 0.0)
    assert parse_variance_gate(OmegaConf.create({"power": 2, "floor": 0.05})) == VarianceGate(2.0, 0.05)


@pytest.mark.parametrize(
    "spec, field",
    [
        ({"power": 0.5}, "controller.mpc.variance_gate.power"),
        ({"power": "2"}, "controller.mpc.variance_gate.power"),
        ({"power": True}, "controller.mpc.variance_gate.power"),
        ({"power": float("nan")}, "controller.mpc.variance_gate.power"),
        ({"floor": 1.0}, "controller.mpc.variance_gate.floor"),
        ({"floor": -0.1}, "controller.mpc.variance_gate.floor"),
        ({"floor": None}, "controller.mpc.variance_gate.floor"),
        ({"pow": 2.0}, "controller.mpc.variance_gate"),
        (2.0, "controller.mpc.variance_gate"),
    ],
)
def test_bad_knob_names_the_field(exact_gp, spec, field):
    with pytest.raises(ConfigError) as exc:
        make(exact_gp, variance_gate=spec, field_prefix="controller.mpc")
    assert exc.value.field == field


def test_gp_without_a_prior_variance_is_refused_when_gated():
    z = ca.SX.sym("z", 6)
    nonstationary = ca.Function("ns", [z], [z[:2], ca.vertcat(1.0, 1.0) + 1e-3 * z[:2] ** 2])
    make(nonstationary)  # fine without the gate
    with pytest.raises(ConfigError) as exc:
        make(nonstationary, variance_gate={"power": 2}, field_prefix="controller.mpc")
    assert exc.value.field == "controller.mpc.gp"
