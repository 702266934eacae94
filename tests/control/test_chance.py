"""Covariance propagation (4.42)-(4.44) and chance-constraint tightening (4.51)."""

from __future__ import annotations

from statistics import NormalDist

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.control.chance import covariance_function, margin_function, tighten, tightening_factor
from gpmpc.control.double_integrator import disturbance_matrix, double_integrator
from gpmpc.errors import ConfigError

from . import linear_gp, toy_gp

TS, N, NQ = 0.05, 8, 2


def prior() -> ca.Function:
    A, B = double_integrator(NQ, TS)
    x, u = ca.SX.sym("x", 2 * NQ), ca.SX.sym("u", NQ)
    return ca.Function("prior", [x, u], [ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u)])


def stack(S: np.ndarray) -> list[np.ndarray]:
    nx = S.shape[0]
    return [S[:, i * nx : (i + 1) * nx] for i in range(S.shape[1] // nx)]


def test_tightening_factor_two_sided():
    assert tightening_factor(0.0456) == pytest.approx(NormalDist().inv_cdf(1 - 0.0228), rel=1e-12)
    assert tightening_factor(0.0456) == pytest.approx(2.0, abs=1e-3)  # 2-sigma for the thesis' epsilon
    assert tightening_factor(0.01) > tightening_factor(0.1)
    for bad in (0.0, 1.0, -0.1, 2.0):
        with pytest.raises(ConfigError):
            tightening_factor(bad)


@settings(max_examples=50, deadline=None)
@given(v=st.floats(0.0, 1e3), dv=st.floats(1e-6, 1e3), eps=st.floats(1e-4, 0.5))
def test_tightening_monotone_in_variance_and_zero_at_zero(v, dv, eps):
    assert tighten(0.0, eps) == 0.0
    assert tighten(v + dv, eps) > tighten(v, eps) >= 0.0
    assert tighten(v, eps) == pytest.approx(tightening_factor(eps) * np.sqrt(v))


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), noise=st.booleans())
def test_covariance_equals_closed_form_for_linear_mean(seed, noise):
    rng = np.random.default_rng(seed)
    nx = 2 * NQ
    G = rng.normal(scale=0.5, size=(NQ, nx + NQ))
    var = rng.uniform(0.01, 1.0, NQ)
    sw = rng.uniform(0.0, 0.1, NQ)
    A, _ = double_integrator(NQ, TS)
    Bd = disturbance_matrix(NQ, TS)
    f = covariance_function(linear_gp(G, var), prior(), Bd, N, sw if noise else None)
    X, U = rng.normal(size=(nx, N + 1)), rng.normal(size=(NQ, N))
    seq = stack(np.asarray(f(X, U)))
    Acl = A + Bd @ G[:, :nx]  # (4.42) with Sigma^xd (4.43) and Sigma^d (4.44) collapsed
    W = Bd @ np.diag(var + (sw if noise else 0.0)) @ Bd.T
    closed = np.zeros((nx, nx))
    assert len(seq) == N + 1
    np.testing.assert_array_equal(seq[0], 0.0)
    for k in range(1, N + 1):
        closed = closed + np.linalg.matrix_power(Acl, k - 1) @ W @ np.linalg.matrix_power(Acl, k - 1).T
        np.testing.assert_allclose(seq[k], closed, rtol=1e-10, atol=1e-14)
        np.testing.assert_array_equal(seq[k], seq[k].T)
        assert np.linalg.eigvalsh(seq[k]).min() >= -1e-14


def test_covariance_symmetric_psd_for_nonlinear_gp_and_margins_consistent():
    rng = np.random.default_rng(3)
    gp = toy_gp(seed=1)
    Bd = disturbance_matrix(NQ, TS)
    sw = np.array([1e-3, 2e-3])
    X, U = rng.uniform(-1, 1, (4, N + 1)), rng.uniform(-1, 1, (2, N))
    seq = stack(np.asarray(covariance_function(gp, prior(), Bd, N, sw)(X, U)))
    for S in seq:
        np.testing.assert_array_equal(S, S.T)
        assert np.linalg.eigvalsh(S).min() >= -1e-12 * max(1.0, np.abs(S).max())
    m = np.asarray(margin_function(gp, prior(), Bd, N, 0.0456, sw)(X, U))
    expected = np.stack([tighten(np.diag(S), 0.0456) for S in seq], axis=1)
    np.testing.assert_allclose(m, expected, rtol=1e-12, atol=1e-15)
    # B_d acts on the velocities: the angle uncertainty appears one stage later
    assert np.all(m[:, 0] == 0.0) and np.all(m[:2, 1] == 0.0)
    assert np.all(m[2:, 1:] > 0.0) and np.all(m[:2, 2:] > 0.0)


def test_margins_vanish_at_zero_variance_and_grow_with_it():
    Bd = disturbance_matrix(NQ, TS)
    G = np.zeros((NQ, 3 * NQ))
    X, U = np.zeros((4, N + 1)), np.zeros((2, N))
    zero = np.asarray(margin_function(linear_gp(G, np.zeros(NQ)), prior(), Bd, N, 0.0456, None)(X, U))
    np.testing.assert_array_equal(zero, 0.0)
    small = np.asarray(margin_function(linear_gp(G, np.full(NQ, 0.1)), prior(), Bd, N, 0.0456, None)(X, U))
    large = np.asarray(margin_function(linear_gp(G, np.full(NQ, 0.2)), prior(), Bd, N, 0.0456, None)(X, U))
    assert np.all(large[2:, 1:] > small[2:, 1:]) and np.all(large[:2, 2:] > small[:2, 2:])
    assert np.all(small[2:, 1:] > 0) and np.all(small[:2, 2:] > 0)
    assert np.all(np.diff(small[:, 1:], axis=1) > 0)  # the uncertainty grows along the horizon


def test_gp_shape_is_checked():
    z = ca.SX.sym("z", 5)
    bad = ca.Function("bad", [z], [z[:2], z[:2]])
    with pytest.raises(ConfigError) as exc:
        margin_function(bad, prior(), disturbance_matrix(NQ, TS), N, 0.05)
    assert exc.value.field == "gp"


def _nonlinear_prior() -> ca.Function:
    x, u = ca.SX.sym("x", 2 * NQ), ca.SX.sym("u", NQ)
    A, B = double_integrator(NQ, TS)
    return ca.Function("prior_nl", [x, u], [ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u) + 0.1 * ca.sin(x)])


@pytest.mark.parametrize("symbolic", ["SX", "MX"])
@pytest.mark.parametrize("make_prior", [prior, _nonlinear_prior])  # constant / state-dependent prior Jacobian
def test_stagewise_margins_equal_the_horizon_function(symbolic, make_prior):
    """recursion(stage.map(N)(X, U)) is margin_function(X, U), also padded for input-rate augmentation."""
    from gpmpc.control.chance import stagewise_margins

    rng = np.random.default_rng(5)
    gp, pr, Bd, sw = toy_gp(seed=2), make_prior(), disturbance_matrix(NQ, TS), np.array([1e-3, 2e-3])
    X, U = rng.uniform(-1, 1, (4, N + 1)), rng.uniform(-1, 1, (2, N))
    want = np.asarray(margin_function(gp, pr, Bd, N, 0.0456, sw, symbolic=symbolic)(X, U))
    split = stagewise_margins(gp, pr, Bd, N, 0.0456, sw, symbolic=symbolic)
    got = np.asarray(split.recursion(split.stage.map(N)(X[:, :N], U)))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    assert np.all(want[:, 2:] > 0)
    pad = split.padded(4, 2, N)
    Xa = np.vstack([X, rng.uniform(-1, 1, (2, N + 1))])
    got_pad = np.asarray(pad.recursion(pad.stage.map(N)(Xa[:, :N], U)))
    np.testing.assert_allclose(got_pad, np.vstack([want, np.zeros((2, N + 1))]), rtol=1e-12, atol=1e-15)


def test_closed_form_gp_jacobian_is_used_when_given():
    """A GP with a third output dmean supplies d mu / dz (here deliberately scaled by 2 to show it is used)."""
    from gpmpc.control.chance import gp_mean_jacobian

    z = ca.SX.sym("z", 3 * NQ)
    G = np.arange(NQ * 3 * NQ, dtype=float).reshape(NQ, 3 * NQ)
    plain = ca.Function("g", [z], [ca.mtimes(ca.DM(G), z), ca.DM.ones(NQ) + 0 * z[0]])
    given_jac = ca.Function("g", [z], [ca.mtimes(ca.DM(G), z), ca.DM.ones(NQ) + 0 * z[0], ca.DM(2 * G)])
    for fn, scale in ((plain, 1.0), (given_jac, 2.0)):
        np.testing.assert_array_equal(np.asarray(ca.evalf(gp_mean_jacobian(fn, z, fn.call([z])))), scale * G)
