"""Exact GP regression against independent closed forms (eqs. 4.19-4.21, 4.35)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

from gpmpc.errors import ConfigError
from gpmpc.gp import ExactGP, GPDataset, fit_gp
from gpmpc.gp.exact import exact_lml_std
from gpmpc.gp.kernels import constrained_hyperparameters


def k_se(a, b, ls, sf2):
    d = (a[:, None, :] - b[None, :, :]) / ls
    return sf2 * np.exp(-0.5 * (d**2).sum(-1))


def closed_form(X, y, Xs, ls, sf2, nv, mean=0.0):
    K = k_se(X, X, ls, sf2) + nv * np.eye(X.shape[0])
    Ks = k_se(Xs, X, ls, sf2)
    mu = mean + Ks @ np.linalg.solve(K, y - mean)
    var = sf2 - np.einsum("ij,ji->i", Ks, np.linalg.solve(K, Ks.T))
    return mu, var


@pytest.fixture
def data_1d():
    rng = np.random.default_rng(3)
    X = rng.uniform(-3, 3, size=(15, 1))
    y = np.sin(2 * X[:, 0]) + 0.5 + 0.1 * rng.normal(size=15)
    Xs = np.linspace(-4, 4, 41)[:, None]
    return X, y, Xs


@pytest.mark.parametrize("normalise", [False, True])
def test_exact_posterior_equals_closed_form_1d(data_1d, normalise):
    X, y, Xs = data_1d
    ls, sf2, nv = 0.7, 1.3, 0.05
    gp = ExactGP.from_hyperparameters(GPDataset(X, y[:, None]), ls, sf2, nv, normalise=normalise)
    mu, var = gp.predict(Xs)
    mu_ref, var_ref = closed_form(X, y, Xs, ls, sf2, nv, mean=y.mean() if normalise else 0.0)
    np.testing.assert_allclose(mu[:, 0], mu_ref, atol=1e-10, rtol=0)
    np.testing.assert_allclose(var[:, 0], var_ref, atol=1e-10, rtol=0)
    np.testing.assert_allclose(gp.noise_variance, [nv], rtol=1e-12)
    np.testing.assert_allclose(gp.lengthscales, [[ls]], rtol=1e-12)
    np.testing.assert_allclose(gp.signal_variance, [sf2], rtol=1e-12)


def test_exact_posterior_multi_output_ard():
    rng = np.random.default_rng(4)
    X = rng.normal(size=(25, 2)) * [1.0, 3.0]
    Y = np.stack([np.sin(X[:, 0]), np.cos(X[:, 1] / 3)], axis=1) + 0.05 * rng.normal(size=(25, 2))
    Xs = rng.normal(size=(30, 2)) * [1.0, 3.0]
    ls = np.array([[0.8, 5.0], [2.0, 1.5]])
    sf2, nv = np.array([1.0, 0.4]), np.array([0.01, 0.002])
    gp = ExactGP.from_hyperparameters(GPDataset(X, Y), ls, sf2, nv)
    mu, var = gp.predict(Xs)
    for p in range(2):
        m_ref, v_ref = closed_form(X, Y[:, p], Xs, ls[p], sf2[p], nv[p], mean=Y[:, p].mean())
        np.testing.assert_allclose(mu[:, p], m_ref, atol=1e-10)
        np.testing.assert_allclose(var[:, p], v_ref, atol=1e-10)


@pytest.mark.parametrize("normalise", [False, True])
def test_log_marginal_likelihood_equals_scipy(data_1d, normalise):
    X, y, _ = data_1d
    ls, sf2, nv = 0.9, 0.8, 0.02
    gp = ExactGP.from_hyperparameters(GPDataset(X, y[:, None]), ls, sf2, nv, normalise=normalise)
    cov = k_se(X, X, ls, sf2) + nv * np.eye(X.shape[0])
    ref = multivariate_normal(mean=np.full(15, y.mean() if normalise else 0.0), cov=cov).logpdf(y)
    np.testing.assert_allclose(gp.log_marginal_likelihood(), [ref], rtol=1e-11)


def test_lml_custom_gradient_matches_autograd_check():
    rng = np.random.default_rng(0)
    x, y = torch.as_tensor(rng.normal(size=(12, 3))), torch.as_tensor(rng.normal(size=(12, 2)))
    raw = [torch.as_tensor(rng.normal(size=s) * 0.3).requires_grad_() for s in ((2, 3), (2,), (2,))]
    y_std = torch.tensor([1.5, 0.7], dtype=torch.float64)

    def f(a, b, c):
        return exact_lml_std(x, y, *constrained_hyperparameters(a, b, c, 1e-4, y_std))[0]

    assert torch.autograd.gradcheck(f, raw)


@pytest.mark.parametrize("optimizer, lr", [("lbfgs", 1.0), ("adam", 0.05)])
def test_training_increases_lml(optimizer, lr):
    rng = np.random.default_rng(1)
    X = rng.uniform(-2, 2, size=(60, 2))
    Y = np.stack([np.sin(2 * X[:, 0]) * X[:, 1], X[:, 0] ** 2], axis=1) + 0.05 * rng.normal(size=(60, 2))
    model, hist = fit_gp(GPDataset(X, Y), "exact", iterations=40, optimizer=optimizer, learning_rate=lr)
    assert hist.objective[-1] > hist.objective[0] + 50
    np.testing.assert_allclose(model.log_marginal_likelihood().sum(), hist.objective[-1], rtol=1e-9)
    if optimizer == "lbfgs":  # Wolfe line search: monotone
        assert np.all(np.diff(hist.objective) >= -1e-9 * np.abs(hist.objective[1:]))
    if optimizer == "lbfgs":  # Adam is far from converged after 40 steps
        assert np.all(hist.rmse[-1] < 0.1)
        assert np.all(np.sqrt(model.noise_variance) < 0.1)


def test_lbfgs_stops_at_tolerance():
    rng = np.random.default_rng(2)
    X = rng.uniform(-2, 2, size=(40, 1))
    Y = np.sin(X) + 0.1 * rng.normal(size=(40, 1))
    _, hist = fit_gp(GPDataset(X, Y), "exact", iterations=500, tolerance=1e-6)
    assert hist.iteration[-1] < 500
    f = hist.objective
    assert abs(f[-1] - f[-2]) <= 1e-6 * max(1.0, abs(f[-1]))


def test_noise_floor_and_bad_hyperparameters():
    ds = GPDataset(np.zeros((3, 1)) + np.arange(3)[:, None], np.arange(3.0)[:, None])
    with pytest.raises(ConfigError, match="noise_var"):
        ExactGP.from_hyperparameters(ds, 1.0, 1.0, (0.5e-4) ** 2, noise_std_floor=1e-4)
    with pytest.raises(ConfigError, match="lengthscales"):
        ExactGP.from_hyperparameters(ds, -1.0, 1.0, 0.1)
    with pytest.raises(ConfigError):
        ExactGP.from_hyperparameters(ds, [1.0, 2.0, 3.0], 1.0, 0.1)
    gp = ExactGP.from_hyperparameters(ds, 1.0, 1.0, 0.1)
    with pytest.raises(ConfigError, match="gp.predict.Z"):
        gp.predict(np.zeros((2, 3)))
