"""FITC and VFE (4.23-4.29): identities with the exact GP and SVGP, batching, gradients, persistence, export."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import torch

from gpmpc.errors import ConfigError, NumericalError
from gpmpc.gp import FITC, SVGP, VFE, ExactGP, GPDataset, fit_gp, load_gp
from gpmpc.gp.collapsed import collapsed_objective_std
from gpmpc.gp.optimise import STOP_REASONS

HYP = {"lengthscales": [[0.8, 1.5], [1.2, 0.7]], "signal_var": [1.0, 0.5], "noise_var": [0.01, 0.004]}
CLASSES = {"fitc": FITC, "vfe": VFE}


@pytest.fixture(scope="module")
def small():
    rng = np.random.default_rng(3)
    X = rng.uniform(-2, 2, size=(25, 2))
    Y = np.stack([np.sin(2 * X[:, 0]), X[:, 1] * np.cos(X[:, 0])], axis=1) + 0.05 * rng.normal(size=(25, 2))
    return GPDataset(X, Y, ["a", "b"], ["d1", "d2"]), rng.uniform(-2.5, 2.5, size=(30, 2))


def given(cls, ds, inducing, **kw):
    return cls.from_hyperparameters(ds, inducing, HYP["lengthscales"], HYP["signal_var"], HYP["noise_var"], **kw)


def exact(ds):
    return ExactGP.from_hyperparameters(ds, HYP["lengthscales"], HYP["signal_var"], HYP["noise_var"])


def test_vfe_bound_equals_lml_with_inducing_at_training_inputs(small):
    ds, _ = small
    lml = exact(ds).log_marginal_likelihood()
    np.testing.assert_allclose(given(VFE, ds, ds.Z, jitter=0.0).objective(), lml, rtol=1e-8)


def test_vfe_bound_below_lml_and_grows_with_inducing_points(small):
    ds, _ = small
    lml = exact(ds).log_marginal_likelihood()
    prev = -np.inf
    for M in (2, 5, 12):
        b = given(VFE, ds, ds.Z[:M]).objective()  # nested inducing sets: the bound cannot decrease
        assert np.all(b < lml)
        assert np.all(b >= prev - 1e-9)
        prev = b


@pytest.mark.parametrize("method", ["fitc", "vfe"])
def test_predictions_equal_exact_with_inducing_at_training_inputs(small, method):
    ds, Xs = small
    me, ve = exact(ds).predict(Xs)
    m, v = given(CLASSES[method], ds, ds.Z, jitter=0.0).predict(Xs)
    np.testing.assert_allclose(m, me, atol=1e-8 * np.abs(me).max())
    np.testing.assert_allclose(v, ve, atol=1e-8 * ve.max())
    np.testing.assert_allclose(
        given(FITC, ds, ds.Z, jitter=0.0).objective(), exact(ds).log_marginal_likelihood(), rtol=1e-8
    )


def test_fitc_differs_from_vfe_with_few_inducing_points(small):
    ds, Xs = small
    f, v = given(FITC, ds, ds.Z[:4]), given(VFE, ds, ds.Z[:4])
    assert np.max(np.abs(f.predict(Xs)[0] - v.predict(Xs)[0])) > 1e-3
    assert np.all(np.abs(f.objective() - v.objective()) > 1e-3)


def test_svgp_with_optimal_q_reproduces_vfe(small):
    ds, Xs = small
    v = given(VFE, ds, ds.Z[:6])
    s = SVGP.from_hyperparameters(ds, ds.Z[:6], HYP["lengthscales"], HYP["signal_var"], HYP["noise_var"])
    np.testing.assert_allclose(s.elbo(ds), v.objective(), rtol=1e-10)
    for a, b in zip(s.predict(Xs), v.predict(Xs), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    m, Ls = v.posterior_q()
    np.testing.assert_allclose(m, s.q_mu, atol=1e-10)
    np.testing.assert_allclose(Ls @ np.swapaxes(Ls, -1, -2), s.q_sqrt @ np.swapaxes(s.q_sqrt, -1, -2), atol=1e-10)


@pytest.mark.parametrize("method", ["fitc", "vfe"])
def test_batched_equals_one_output_at_a_time(small, method):
    ds, Xs = small
    both = given(CLASSES[method], ds, ds.Z[:7])
    obj, (mean, var) = both.objective(), both.predict(Xs)
    for p in range(2):
        one = CLASSES[method].from_hyperparameters(
            GPDataset(ds.Z, ds.Y[:, [p]]), ds.Z[:7], [HYP["lengthscales"][p]], HYP["signal_var"][p], HYP["noise_var"][p]
        )
        np.testing.assert_allclose(one.objective(), obj[p], rtol=1e-12)
        m1, v1 = one.predict(Xs)
        np.testing.assert_allclose(m1[:, 0], mean[:, p], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(v1[:, 0], var[:, p], rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("method", ["fitc", "vfe"])
def test_objective_gradient_matches_finite_differences(method):
    rng = np.random.default_rng(1)
    t = lambda a: torch.tensor(a, dtype=torch.float64, requires_grad=True)  # noqa: E731
    xs, ys = torch.as_tensor(rng.normal(size=(15, 2))), torch.as_tensor(rng.normal(size=(15, 2)))
    zu, ls = t(rng.normal(size=(2, 4, 2))), t(rng.uniform(0.5, 1.5, size=(2, 2)))
    sf2, nv = t([1.0, 0.7]), t([0.1, 0.05])

    def f(zu, ls, sf2, nv):
        return collapsed_objective_std(method, xs, ys, zu, ls, sf2, nv, 1e-6)[0]

    assert torch.autograd.gradcheck(f, (zu, ls, sf2, nv), eps=1e-6, atol=1e-5, rtol=1e-4)


@pytest.fixture(scope="module")
def trained(small):
    ds, _ = small
    return {m: fit_gp(ds, m, num_inducing=6, iterations=40)[0] for m in ("fitc", "vfe")}


@pytest.mark.parametrize("method", ["fitc", "vfe"])
def test_training_increases_objective_and_is_deterministic(small, trained, method):
    ds, _ = small
    model, hist = fit_gp(ds, method, num_inducing=6, iterations=40)
    assert np.all(np.diff(hist.objective) >= -1e-9)  # L-BFGS with strong Wolfe: monotone
    assert hist.objective[-1] > hist.objective[0] + 1.0
    assert np.array_equal(model.raw_lengthscale, trained[method].raw_lengthscale)
    assert not np.array_equal(model.inducing, CLASSES[method].initial(ds, 6).inducing)  # inducing inputs moved
    np.testing.assert_allclose(model.objective().sum(), hist.objective[-1], rtol=1e-10)


def test_adam_option_and_bad_optimizer(small):
    ds, _ = small
    model, hist = fit_gp(ds, "vfe", num_inducing=5, optimizer="adam", iterations=30, log_every=10)
    assert hist.iteration.tolist() == [0, 10, 20, 30] and model.metadata["optimizer"] == "adam"
    assert hist.objective[-1] > hist.objective[0]
    with pytest.raises(ConfigError, match="optimizer"):
        fit_gp(ds, "fitc", optimizer="sgd")


def test_adam_warm_start_then_lbfgs_continues_from_the_adam_end_point(small):
    """warm_start_steps=k is exactly k Adam steps followed by L-BFGS from their end point, counted on."""
    from gpmpc.gp.collapsed import train_collapsed

    ds, _ = small
    model, hist = fit_gp(
        ds, "vfe", num_inducing=5, iterations=25, log_every=5, warm_start_steps=10, warm_start_learning_rate=0.05
    )
    assert hist.iteration[0] == 0 and np.all(np.diff(hist.iteration) > 0) and 10 in hist.iteration.tolist()
    assert model.metadata["warm_start_steps"] == 10 and model.metadata["iterations_run"] == hist.iteration[-1]
    init = VFE.initial(ds, 5)
    adam = train_collapsed(init, iterations=10, optimizer="adam", learning_rate=0.05)
    by_hand = train_collapsed(adam, iterations=25, optimizer="lbfgs", log_every=5)
    np.testing.assert_allclose(model.objective(), by_hand.objective(), rtol=1e-12)
    assert model.objective().sum() > adam.objective().sum()
    with pytest.raises(ConfigError, match="warm_start_steps"):
        fit_gp(ds, "vfe", num_inducing=5, warm_start_steps=-1)


@pytest.mark.parametrize("method", ["fitc", "vfe"])
def test_separate_lbfgs_fits_each_output_as_if_alone(small, method):
    """lbfgs_outputs="separate": one L-BFGS per output; output p's fit equals fitting output p alone (20 iterations:
    the standardisation of one column rounds differently from that of two, and FITC's batched GEMMs from single
    ones; such differences grow along a non-convex run, ~1e-6 by 60)."""
    ds, _ = small
    both, hist = fit_gp(ds, method, num_inducing=6, iterations=20, log_every=5, lbfgs_outputs="separate")
    assert both.metadata["lbfgs_outputs"] == "separate"
    per_output = both.metadata["iterations_per_output"]
    assert len(per_output) == 2 and max(per_output) == both.metadata["iterations_run"] == hist.iteration[-1]
    assert np.all(np.diff(hist.objective) >= -1e-9)  # Armijo steps: monotone per output, so also summed
    assert hist.objective[-1] > hist.objective[0] + 1.0
    np.testing.assert_allclose(both.objective().sum(), hist.objective[-1], rtol=1e-10)
    for p in range(2):
        alone, _ = fit_gp(
            GPDataset(ds.Z, ds.Y[:, [p]]), method, num_inducing=6, iterations=20, lbfgs_outputs="separate"
        )
        np.testing.assert_allclose(alone.objective(), both.objective()[p], rtol=1e-9)
        np.testing.assert_allclose(alone.inducing[0], both.inducing[p], rtol=1e-8, atol=1e-8)


def test_summed_lbfgs_option(small):
    """lbfgs_outputs="summed": torch's strong-Wolfe L-BFGS on the summed objective (monotone in the sum)."""
    ds, _ = small
    model, hist = fit_gp(ds, "vfe", num_inducing=6, iterations=40, lbfgs_outputs="summed")
    assert model.metadata["lbfgs_outputs"] == "summed" and model.metadata["stop_reason"] in STOP_REASONS
    assert np.all(np.diff(hist.objective) >= -1e-9) and hist.objective[-1] > hist.objective[0] + 1.0
    separate, _ = fit_gp(ds, "vfe", num_inducing=6, iterations=40)
    assert not np.array_equal(separate.raw_lengthscale, model.raw_lengthscale)  # the option reaches the optimiser


@pytest.mark.parametrize("lbfgs_outputs", ["separate", "summed"])
def test_training_log_follows_the_hyperparameters(small, lbfgs_outputs):
    """The logged hyperparameter trajectory (Fig. 6.12) moves with the fit and ends at the trained model's values
    (the separate L-BFGS once logged its starting values at every step)."""
    ds, _ = small
    model, hist = fit_gp(ds, "vfe", num_inducing=6, iterations=30, log_every=1, lbfgs_outputs=lbfgs_outputs)
    assert not np.allclose(hist.lengthscales[0], hist.lengthscales[-1])
    assert not np.allclose(hist.noise_var[1], hist.noise_var[-1])
    np.testing.assert_allclose(hist.lengthscales[-1], model.lengthscales, rtol=1e-12)
    np.testing.assert_allclose(hist.signal_var[-1], model.signal_variance, rtol=1e-12)
    np.testing.assert_allclose(hist.noise_var[-1], model.noise_variance, rtol=1e-12)


def test_separate_lbfgs_with_fixed_inducing_inputs_and_bad_choice(small):
    ds, _ = small
    init = VFE.initial(ds, 5)
    model, _ = fit_gp(ds, "vfe", num_inducing=5, iterations=30, train_inducing=False, lbfgs_outputs="separate")
    np.testing.assert_array_equal(model.inducing, init.inducing)
    assert np.all(model.objective() > init.objective())
    with pytest.raises(ConfigError, match="lbfgs_outputs"):
        fit_gp(ds, "vfe", num_inducing=5, lbfgs_outputs="joint")


@pytest.mark.parametrize("method", ["fitc", "vfe"])
def test_save_load_round_trip(small, trained, method, tmp_path):
    ds, Xs = small
    model = trained[method]
    back = load_gp(model.save(tmp_path / f"{method}.npz"), expect_input_dim=2)
    assert type(back) is CLASSES[method] and back.metadata["method"] == method
    for a, b in zip(model.predict(Xs), back.predict(Xs), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("method", ["fitc", "vfe"])
def test_casadi_export_equals_torch(small, trained, method):
    ds, Xs = small
    model = trained[method]
    f = model.to_casadi("gp")
    mean, var = f.map(Xs.shape[0])(Xs.T)[:2]
    m, v = model.predict(Xs)
    np.testing.assert_allclose(np.array(mean).T, m, rtol=1e-9, atol=1e-11)
    # variance: a difference of two O(sf2) terms; the FITC fit's K_uu (cond ~1e6, sf2 ~2) costs ~1e-11 of it in rounding
    np.testing.assert_allclose(np.array(var).T, v, rtol=1e-9, atol=1e-10)
    z = ca.SX.sym("z", 2)
    jac = ca.Function("j", [z], [ca.jacobian(f(z)[0], z)])
    assert np.all(np.isfinite(np.array(jac(Xs[0]))))


@pytest.mark.parametrize("method", ["fitc", "vfe"])
def test_singular_data_trains_without_nan_or_fails_clearly(method):
    rng = np.random.default_rng(5)
    Z = np.repeat(rng.normal(size=(4, 2)), 10, axis=0)  # every input 10 times
    ds = GPDataset(Z, np.repeat(rng.normal(size=(4, 1)), 10, axis=0))  # exactly noise-free targets
    try:
        model, hist = fit_gp(ds, method, num_inducing=8, iterations=30, init_inducing="random")
    except NumericalError as err:
        assert "fix" in str(err)
        return
    assert np.all(np.isfinite(hist.objective))
    m, v = model.predict(Z)
    assert np.all(np.isfinite(m)) and np.all(np.isfinite(v)) and np.all(v >= 0)
    assert np.sqrt(model.noise_variance[0]) >= model.noise_std_floor


def test_vfe_bound_smooth_when_kuu_ill_conditioned():
    """Long lengthscales and a large signal variance (a near-linear target, as the UR10e residuals): K_uu is
    ill-conditioned. The bound must still be smooth at rounding level and its gradient must match central finite
    differences; through the Gram K_uf K_fu it was noisy by ~0.05 nat here and stalled L-BFGS line searches."""
    from gpmpc.gp.collapsed_objective import collapsed_objective

    rng = np.random.default_rng(0)
    N, D, M = 2000, 6, 20
    X = rng.normal(size=(N, D))
    y = X @ rng.normal(size=D) + 0.1 * np.sin(3 * X[:, 0]) + 0.03 * rng.normal(size=N)
    xs, ys = torch.tensor(X), torch.tensor(((y - y.mean()) / y.std())[:, None])
    zu0 = torch.tensor(X[rng.choice(N, M, replace=False)][None])
    ls = torch.full((1, D), np.exp(3.0), dtype=torch.float64)
    sf2, nv = torch.tensor([150.0], dtype=torch.float64), torch.tensor([0.03**2], dtype=torch.float64)
    d = torch.tensor(rng.normal(size=zu0.shape))

    def bound(zu):
        return collapsed_objective("vfe", xs, ys, zu, ls, sf2, nv, 1e-6)[0].sum()

    with torch.no_grad():
        vals = np.array([float(bound(zu0 + t * d)) for t in (0.0, 1e-12, 2e-12, 3e-12)])
        h = 1e-4
        fd = (float(bound(zu0 + h * d)) - float(bound(zu0 - h * d))) / (2 * h)
    assert np.ptp(vals) < 1e-5
    zu = zu0.clone().requires_grad_(True)
    bound(zu).backward()
    assert float((zu.grad * d).sum()) == pytest.approx(fd, rel=1e-4)


def _se(A, B, ls, sf2):
    d2 = (((A[:, None, :] - B[None, :, :]) / np.asarray(ls)) ** 2).sum(-1)
    return sf2 * np.exp(-0.5 * d2)


def _dense_sparse_gp(method, X, y, Zu, ls, sf2, nv, Xs):
    """FITC (4.23-4.24) / VFE (4.26-4.29) written out densely with N x N matrices: objective, latent mean, var."""
    Kuu, Kuf, Kff = _se(Zu, Zu, ls, sf2), _se(Zu, X, ls, sf2), _se(X, X, ls, sf2)
    Qff = Kuf.T @ np.linalg.solve(Kuu, Kuf)
    Lam = np.diag(np.diag(Kff - Qff)) + nv * np.eye(len(X)) if method == "fitc" else nv * np.eye(len(X))
    C = Qff + Lam
    _, logdet = np.linalg.slogdet(C)
    obj = -0.5 * (y @ np.linalg.solve(C, y) + logdet + len(X) * np.log(2 * np.pi))
    if method == "vfe":
        obj -= np.trace(Kff - Qff) / (2 * nv)
    Sigma = np.linalg.inv(Kuu + Kuf @ np.linalg.solve(Lam, Kuf.T))
    Ksu = _se(Xs, Zu, ls, sf2)
    mean = Ksu @ Sigma @ Kuf @ np.linalg.solve(Lam, y)
    Qss = Ksu @ np.linalg.solve(Kuu, Ksu.T)
    var = np.diag(_se(Xs, Xs, ls, sf2) - Qss + Ksu @ Sigma @ Ksu.T)
    return obj, mean, var


@pytest.mark.parametrize("method", ["fitc", "vfe"])
@pytest.mark.parametrize("M", [3, 7])
def test_fewer_inducing_points_than_data_equal_the_dense_formulas(small, method, M):
    """M < N: objective and latent predictions against the N x N formulas (no jitter, original units)."""
    ds, Xs = small
    Zu = ds.Z[::4][:M]
    model = CLASSES[method].from_hyperparameters(
        ds, Zu, HYP["lengthscales"], HYP["signal_var"], HYP["noise_var"], jitter=0.0, normalise=False
    )
    mean, var = model.predict(Xs)
    objective = model.objective()
    for p in range(2):
        obj, m, v = _dense_sparse_gp(
            method, ds.Z, ds.Y[:, p], Zu, HYP["lengthscales"][p], HYP["signal_var"][p], HYP["noise_var"][p], Xs
        )
        np.testing.assert_allclose(objective[p], obj, rtol=1e-9)
        np.testing.assert_allclose(mean[:, p], m, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(var[:, p], v, rtol=1e-7, atol=1e-10)
