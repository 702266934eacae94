"""Log-normal lengthscale prior (type-II MAP for FITC / VFE): density, validation, and its use in training."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gpmpc.errors import ConfigError
from gpmpc.gp import VFE, GPDataset, fit_gp
from gpmpc.gp.hyperprior import LengthscalePrior, lengthscale_prior
from gpmpc.gp.training import best_per_output


@pytest.fixture(scope="module")
def small():
    rng = np.random.default_rng(5)
    X = rng.uniform(-2, 2, size=(40, 3))
    Y = np.stack([np.sin(2 * X[:, 0]), X[:, 1] * np.cos(X[:, 0])], axis=1) + 0.05 * rng.normal(size=(40, 2))
    return GPDataset(X, Y)  # input 3 is irrelevant to both outputs


def test_log_density_is_the_normal_density_of_log_lengthscale():
    prior = LengthscalePrior(median=3.0, log_std=1.7)
    raw = torch.tensor([[0.1, 2.0, -1.0], [5.0, 1.0986, 0.0]], dtype=torch.float64)
    f64 = {"dtype": torch.float64}
    ref = torch.distributions.Normal(torch.tensor(math.log(3.0), **f64), torch.tensor(1.7, **f64)).log_prob(raw).sum(-1)
    torch.testing.assert_close(prior.log_density(raw), ref, rtol=1e-13, atol=1e-13)
    assert torch.argmax(prior.log_density(torch.log(torch.tensor([[3.0], [30.0]], dtype=torch.float64)))) == 0


@pytest.mark.parametrize(
    ("median", "std", "field"),
    [(0.0, 2.0, "median"), (3.0, -1.0, "std"), (3.0, float("nan"), "std"), (float("inf"), 1.0, "median")],
)
def test_bad_prior_settings_name_the_field(median, std, field):
    with pytest.raises(ConfigError, match=f"lengthscale_prior_{field}"):
        lengthscale_prior(median, std)


def test_no_std_means_no_prior_and_other_methods_refuse_one(small):
    assert lengthscale_prior(3.0, None) is None
    for method in ("exact", "svgp"):
        with pytest.raises(ConfigError, match="lengthscale_prior_std"):
            fit_gp(small, method, iterations=2, lengthscale_prior_std=1.0)


@pytest.mark.parametrize("lbfgs_outputs", ["separate", "summed"])
def test_training_maximises_bound_plus_log_prior(small, lbfgs_outputs):
    """The logged objective is bound + log prior; objective() is the bound alone; a narrow prior pins the
    (standardised) lengthscales at its median, also for the irrelevant input that maximum likelihood switches off."""
    free, _ = fit_gp(small, "vfe", num_inducing=6, iterations=60, lbfgs_outputs=lbfgs_outputs)
    model, hist = fit_gp(
        small,
        "vfe",
        num_inducing=6,
        iterations=60,
        lbfgs_outputs=lbfgs_outputs,
        lengthscale_prior_std=0.05,
        lengthscale_prior_median=2.0,
    )
    prior = LengthscalePrior(2.0, 0.05)
    log_prior = prior.log_density(torch.as_tensor(model.raw_lengthscale)).numpy()
    np.testing.assert_allclose(hist.objective[-1], model.objective().sum() + log_prior.sum(), rtol=1e-10)
    assert model.metadata["lengthscale_prior_std"] == 0.05 and model.metadata["lengthscale_prior_median"] == 2.0
    ls_std = np.exp(model.raw_lengthscale)
    np.testing.assert_allclose(ls_std, 2.0, rtol=0.25)
    assert np.exp(free.raw_lengthscale[:, 2]).min() > 4.0  # without the prior input 3 is (being) switched off
    assert model.objective().sum() < free.objective().sum()  # the prior costs bound


def test_restarts_are_compared_by_bound_plus_log_prior(small):
    """A fit whose lengthscales sit at the prior median wins under a narrow prior although its bound is lower."""
    trained, _ = fit_gp(small, "vfe", num_inducing=6, iterations=60)
    at_median = trained.replace(raw_lengthscale=np.full_like(trained.raw_lengthscale, math.log(3.0)))
    assert np.all(at_median.objective() < trained.objective())
    assert best_per_output([trained, at_median]).metadata["restart_chosen"] == [0, 0]
    chosen = best_per_output([trained, at_median], LengthscalePrior(3.0, 0.1))
    assert chosen.metadata["restart_chosen"] == [1, 1]
    np.testing.assert_array_equal(chosen.raw_lengthscale, at_median.raw_lengthscale)


def test_prior_with_restarts_trains(small):
    model, _ = fit_gp(small, "vfe", num_inducing=6, iterations=20, restarts=2, lengthscale_prior_std=2.0)
    assert isinstance(model, VFE) and len(model.metadata["restart_chosen"]) == 2
