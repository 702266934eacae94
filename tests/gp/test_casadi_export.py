"""to_casadi(): the SX function equals predict() and is compact and differentiable."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.gp import GPDataset, fit_gp

D, P = 6, 2
SCALES = np.array([1.0, 1.0, 0.5, 0.5, 3.0, 3.0])


def make_data(n, seed):
    rng = np.random.default_rng(seed)
    Z = rng.normal(size=(n, D)) * SCALES
    Y = np.stack(
        [2 * np.sin(Z[:, 0]) - 0.5 * Z[:, 2] + 0.1 * Z[:, 4], np.sin(Z[:, 0] + Z[:, 1]) + 0.2 * Z[:, 5]], axis=1
    )
    return GPDataset(Z, Y + 0.03 * rng.normal(size=Y.shape))


@pytest.fixture(scope="module")
def models():
    svgp, _ = fit_gp(make_data(300, 0), "svgp", num_inducing=20, iterations=100)
    exact, _ = fit_gp(make_data(40, 1), "exact", iterations=20)
    vfe, _ = fit_gp(make_data(400, 2), "vfe", num_inducing=15, iterations=60)
    return {"svgp": svgp, "exact": exact, "vfe": vfe}


def casadi_eval(f, Z):
    F = f.map(Z.shape[0])
    mean, var = F(Z.T)[:2]
    return np.array(mean).T, np.array(var).T


@pytest.mark.parametrize("method", ["svgp", "exact"])
def test_function_interface(models, method):
    f = models[method].to_casadi("gp_test")
    assert f.name() == "gp_test"
    assert f.n_in() == 1 and f.n_out() == 3
    assert f.name_in() == ["z"] and f.name_out() == ["mean", "var", "dmean"]
    assert f.size_in(0) == (D, 1) and f.size_out(0) == (P, 1) and f.size_out(1) == (P, 1)
    assert f.size_out(2) == (P, D)
    assert f.is_a("SXFunction")


@pytest.mark.parametrize("method", ["svgp", "exact", "vfe"])
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), spread=st.sampled_from([0.1, 1.0, 3.0, 10.0]))
def test_casadi_equals_predict(models, method, seed, spread):
    model = models[method]
    Z = np.random.default_rng(seed).normal(size=(16, D)) * SCALES * spread
    mu, var = model.predict(Z)
    cm, cv = casadi_eval(model.to_casadi(), Z)
    np.testing.assert_allclose(cm, mu, atol=1e-9, rtol=0)
    np.testing.assert_allclose(cv, var, atol=1e-9, rtol=0)


@pytest.mark.parametrize("method", ["svgp", "exact", "vfe"])
def test_casadi_far_away_reverts_to_prior(models, method):
    model = models[method]
    cm, cv = casadi_eval(model.to_casadi(), np.full((1, D), 1e3))
    np.testing.assert_allclose(cm[0], model.standardisation.y_mean, atol=1e-12)
    np.testing.assert_allclose(cv[0], model.signal_variance, rtol=1e-12)


def test_svgp_function_is_compact_and_jacobian_matches_finite_differences(models):
    model = models["svgp"]
    f = model.to_casadi()
    assert f.n_instructions() < 6000  # M=20, D=6, P=2: vectorised SX, triangular constants stored sparse
    z = ca.SX.sym("z", D)
    mean, var, _ = f(z)
    J = ca.Function("J", [z], [ca.jacobian(ca.vertcat(mean, var), z)])
    z0 = np.array([0.3, -0.2, 0.1, 0.05, 1.0, -2.0])
    Jc = np.array(J(z0))
    h = 1e-5
    Jfd = np.zeros((2 * P, D))
    for i in range(D):
        e = np.zeros(D)
        e[i] = h
        mp, vp = model.predict((z0 + e)[None])
        mm, vm = model.predict((z0 - e)[None])
        Jfd[:, i] = np.concatenate([mp[0] - mm[0], vp[0] - vm[0]]) / (2 * h)
    np.testing.assert_allclose(Jc, Jfd, atol=1e-6 * max(1.0, np.abs(Jfd).max()))


@pytest.mark.parametrize("method", ["svgp", "exact"])
@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), spread=st.sampled_from([0.1, 1.0, 3.0]))
def test_closed_form_mean_jacobian_equals_automatic_differentiation(models, method, seed, spread):
    f = models[method].to_casadi()
    z = ca.SX.sym("z", D)
    mean, _, dmean = f(z)
    both = ca.Function("both", [z], [dmean, ca.jacobian(mean, z)])
    z0 = np.random.default_rng(seed).normal(size=D) * SCALES * spread
    closed, ad = (np.array(v) for v in both(z0))
    np.testing.assert_allclose(closed, ad, atol=1e-10 * max(1.0, np.abs(ad).max()))


def _variance_50_digits(model, z: np.ndarray) -> np.ndarray:
    """Latent variance at one input z (D,) from the model's float64 constants, evaluated with 50 digits."""
    import mpmath

    mpmath.mp.dps = 50
    t, s = model.predictive_terms(), model.standardisation
    zs = [mpmath.mpf(float(v)) for v in (z - s.z_mean) / s.z_std]
    out = []
    for p in range(t.centres.shape[0]):
        sf2 = mpmath.mpf(float(t.signal_var[p]))
        ls = [mpmath.mpf(float(v)) for v in t.lengthscale[p]]
        k = mpmath.matrix(
            [
                sf2 * mpmath.exp(-mpmath.fsum(((zs[d] - float(c[d])) / ls[d]) ** 2 for d in range(len(zs))) / 2)
                for c in t.centres[p]
            ]
        )
        a = mpmath.lu_solve(mpmath.matrix(t.chol[p].tolist()), k)
        q = mpmath.fsum(x**2 for x in a)
        if t.r is not None:
            q -= mpmath.fsum(x**2 for x in mpmath.matrix(t.r[p].tolist()) * a)
        out.append(float((sf2 - q) * mpmath.mpf(float(s.y_std[p])) ** 2))
    return np.array(out)


@pytest.mark.parametrize("method", ["vfe", "svgp"])
def test_export_variance_is_accurate_at_the_training_inputs(models, method):
    """Where the variance is small and sf2 - k^T B k cancels, the export equals predict() and a 50-digit
    evaluation of the same constants to 1e-9 relative."""
    model = models[method]
    Z = make_data(400 if method == "vfe" else 300, 2 if method == "vfe" else 0).Z
    _, var = model.predict(Z)
    _, cv = casadi_eval(model.to_casadi(), Z)
    if method == "vfe":  # the regime where the subtraction cancels (400 points, 15 inducing points)
        assert np.median(var / model.signal_variance) < 1e-2
    np.testing.assert_allclose(cv, var, rtol=1e-9, atol=0)
    for i in np.random.default_rng(0).choice(Z.shape[0], 3, replace=False):
        np.testing.assert_allclose(cv[i], _variance_50_digits(model, Z[i]), rtol=1e-9, atol=0)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), shrink=st.sampled_from([0.0, 0.3, 0.9, 0.999]))
def test_variance_cholesky_is_exact_or_refused(seed, shrink):
    """|Lt^-1 k|^2 = k^T L^-T (I - R^T R) L^-1 k for |R| < 1; |R| > 1 (I - R^T R indefinite) is refused."""
    from scipy.linalg import solve_triangular

    from gpmpc.gp.casadi_export import variance_cholesky

    rng = np.random.default_rng(seed)
    M = 10
    A = rng.normal(size=(M, M))
    L = np.linalg.cholesky(A @ A.T + M * np.eye(M))
    k = rng.normal(size=M)
    r = np.tril(shrink * np.linalg.qr(rng.normal(size=(M, M)))[0])
    r = r / max(1.0, np.linalg.norm(r, 2) / max(shrink, 1e-300)) if shrink else None
    lt = variance_cholesky(L, r)
    assert np.allclose(lt, np.tril(lt))
    a = solve_triangular(L, k, lower=True)
    want = a @ a - (0.0 if r is None else np.sum((r @ a) ** 2))
    np.testing.assert_allclose(np.sum(solve_triangular(lt, k, lower=True) ** 2), want, rtol=1e-9)
    assert variance_cholesky(L, 1.5 * np.eye(M)) is None
