"""SVGP (4.28-4.30, 4.52): agreement with the exact GP, bound properties, q(v) updates, seeding."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gpmpc.errors import ConfigError
from gpmpc.gp import SVGP, ExactGP, GPDataset, fit_gp
from gpmpc.gp.svgp import collapsed_q, kmeans, natgrad_q, svgp_elbo_std, train_svgp

HYP = {"lengthscales": [[0.8, 1.5], [1.2, 0.7]], "signal_var": [1.0, 0.5], "noise_var": [0.01, 0.004]}


@pytest.fixture(scope="module")
def small():
    rng = np.random.default_rng(7)
    X = rng.uniform(-2, 2, size=(30, 2))
    Y = np.stack([np.sin(2 * X[:, 0]), X[:, 1] * np.cos(X[:, 0])], axis=1) + 0.05 * rng.normal(size=(30, 2))
    Xs = rng.uniform(-2.5, 2.5, size=(40, 2))
    return GPDataset(X, Y), Xs


def exact_and_svgp(ds, **kw):
    ex = ExactGP.from_hyperparameters(ds, HYP["lengthscales"], HYP["signal_var"], HYP["noise_var"])
    sv = SVGP.from_hyperparameters(ds, ds.Z, HYP["lengthscales"], HYP["signal_var"], HYP["noise_var"], **kw)
    return ex, sv


def test_svgp_m_equals_n_collapsed_equals_exact(small):
    # Z_u = X and the optimal q: the variational posterior IS the exact posterior; only the K_uu jitter
    # (1e-10 * sf2) perturbs it, by ~ jitter / sigma_n^2 ~ 1e-8 relative.
    ds, Xs = small
    ex, sv = exact_and_svgp(ds, jitter=1e-10)
    mu_e, var_e = ex.predict(Xs)
    mu_s, var_s = sv.predict(Xs)
    np.testing.assert_allclose(mu_s, mu_e, atol=1e-6 * np.abs(mu_e).max())
    np.testing.assert_allclose(var_s, var_e, atol=1e-6 * var_e.max())
    # and the ELBO is tight: ELBO = log marginal likelihood (Titsias bound with Z_u = X)
    np.testing.assert_allclose(sv.elbo(ds), ex.log_marginal_likelihood(), rtol=1e-6)


def test_svgp_default_jitter_close_to_exact(small):
    # default jitter 1e-6 * sf2 acts like extra noise of that size: relative error ~ 1e-6 / 0.004 ~ 3e-4
    ds, Xs = small
    ex, sv = exact_and_svgp(ds)
    mu_e, _ = ex.predict(Xs)
    mu_s, _ = sv.predict(Xs)
    assert np.max(np.abs(mu_s - mu_e)) < 1e-3 * np.abs(mu_e).max()


def test_elbo_is_a_lower_bound(small):
    ds, _ = small
    ex = ExactGP.from_hyperparameters(ds, HYP["lengthscales"], HYP["signal_var"], HYP["noise_var"])
    for M in (3, 10):
        sv = SVGP.initial(ds, M, init_inducing="random", seed=M)
        sv = SVGP.from_hyperparameters(
            ds, sv.inducing_inputs(), HYP["lengthscales"], HYP["signal_var"], HYP["noise_var"]
        )
        prior_q = SVGP.from_hyperparameters(
            ds, sv.inducing_inputs(), HYP["lengthscales"], HYP["signal_var"], HYP["noise_var"], init_q="prior"
        )
        lml = ex.log_marginal_likelihood()
        assert np.all(sv.elbo(ds) < lml)
        assert np.all(prior_q.elbo(ds) < sv.elbo(ds))  # the collapsed q is the optimum over q


def test_minibatch_elbo_is_unbiased_over_an_epoch(small):
    ds, _ = small
    sv = SVGP.initial(ds, 5, seed=1)
    ls, sf2, nv = sv.torch_hyperparameters()
    x, y = (torch.as_tensor(a) for a in sv._standardised(ds))
    args = [torch.as_tensor(a) for a in (sv.inducing, sv.q_mu, sv.q_sqrt)]
    full = svgp_elbo_std(x, y, 30, *args, ls, sf2, nv, sv.jitter)[0]
    perm = torch.randperm(30, generator=torch.Generator().manual_seed(0))
    parts = [svgp_elbo_std(x[i], y[i], 30, *args, ls, sf2, nv, sv.jitter)[0] for i in perm.split(10)]
    torch.testing.assert_close(torch.stack(parts).mean(0), full, rtol=1e-12, atol=1e-10)


def test_natgrad_full_step_equals_collapsed(small):
    ds, _ = small
    sv = SVGP.initial(ds, 6, init_q="prior", seed=2)
    ls, sf2, nv = sv.torch_hyperparameters()
    x, y = (torch.as_tensor(a) for a in sv._standardised(ds))
    zu = torch.as_tensor(sv.inducing)
    _, _, A = svgp_elbo_std(x, y, 30, zu, torch.as_tensor(sv.q_mu), torch.as_tensor(sv.q_sqrt), ls, sf2, nv, sv.jitter)
    m1, s1 = natgrad_q(torch.as_tensor(sv.q_mu), torch.as_tensor(sv.q_sqrt), A, y.T, nv, 1.0, 1.0)
    m2, s2 = collapsed_q(x, y, zu, ls, sf2, nv, sv.jitter)
    torch.testing.assert_close(m1, m2, rtol=1e-9, atol=1e-10)
    torch.testing.assert_close(s1 @ s1.transpose(-1, -2), s2 @ s2.transpose(-1, -2), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("q_update, iters, lr, tol", [("natgrad", 150, 0.01, 1e-7), ("adam", 1500, 0.02, 2e-2)])
def test_iterative_q_learning_approaches_exact(small, q_update, iters, lr, tol):
    # Fixed hyperparameters and Z_u = X, q started at the prior, no final closed-form step.
    # natgrad on the full batch contracts geometrically ((1-0.3)^150 ~ 1e-23), so only the jitter
    # limits it; Adam on (m, L_S) converges slowly -- 2 % of the output scale after 1500 steps.
    ds, Xs = small
    ex, sv = exact_and_svgp(ds, jitter=1e-10, init_q="prior")
    trained = train_svgp(
        sv,
        ds,
        iterations=iters,
        learning_rate=lr,
        final_lr_fraction=1.0,
        q_update=q_update,
        final_q="none",
        train_inducing=False,
        train_hyperparameters=False,
        batch_size=128,
    )
    mu_e, _ = ex.predict(Xs)
    mu_s, _ = trained.predict(Xs)
    assert np.max(np.abs(mu_s - mu_e)) < tol * np.abs(mu_e).max()
    np.testing.assert_array_equal(trained.raw_lengthscale, sv.raw_lengthscale)  # frozen
    np.testing.assert_array_equal(trained.inducing, sv.inducing)


def test_training_improves_elbo_and_is_seeded(small):
    ds, _ = small
    kw = dict(num_inducing=8, iterations=150, batch_size=10, log_every=25)
    m1, h1 = fit_gp(ds, "svgp", seed=3, **kw)
    m2, h2 = fit_gp(ds, "svgp", seed=3, **kw)
    m3, _ = fit_gp(ds, "svgp", seed=4, **kw)
    assert h1.objective[-1] > h1.objective[0]
    for k, v in m1.raw_parameters().items():
        np.testing.assert_array_equal(v, m2.raw_parameters()[k], err_msg=k)
    np.testing.assert_array_equal(h1.objective, h2.objective)
    assert not np.array_equal(m1.inducing, m3.inducing)
    np.testing.assert_allclose(m1.elbo(ds).sum(), h1.objective[-1], rtol=1e-10)


def test_kmeans_seeded_and_sensible():
    rng = np.random.default_rng(0)
    centres_true = np.array([[0.0, 0.0], [5.0, 5.0], [-5.0, 5.0]])
    X = np.concatenate([c + 0.1 * rng.normal(size=(50, 2)) for c in centres_true])
    a = kmeans(X, 3, np.random.default_rng(1))
    b = kmeans(X, 3, np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    d = np.linalg.norm(a[:, None] - centres_true[None], axis=-1).min(0)
    assert np.all(d < 0.1)


def test_inducing_initialisation_errors(small):
    ds, _ = small
    with pytest.raises(ConfigError, match="gp.num_inducing"):
        SVGP.initial(ds, 31)
    with pytest.raises(ConfigError, match="gp.init_inducing"):
        SVGP.initial(ds, 5, init_inducing="grid")
    with pytest.raises(ConfigError, match="gp.init_inducing"):
        SVGP.initial(ds, 5, init_inducing=np.zeros((5, 3)))
    with pytest.raises(ConfigError, match="gp.init_q"):
        SVGP.initial(ds, 5, init_q="zero")
    sv = SVGP.initial(ds, 5, init_inducing="random", seed=0)
    # a random subset of the training inputs, shared by both outputs
    z = sv.inducing_inputs()
    assert all(np.any(np.all(np.isclose(ds.Z, zi), axis=1)) for zi in z[0])
    np.testing.assert_array_equal(z[0], z[1])
