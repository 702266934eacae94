"""The numpy VFE training loss at raw parameters (gpmpc/gp/vfe_raw.py) against autograd through the torch objective
the other optimisers use, and the VFE fit's independence of the worker count."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gpmpc.gp import GPDataset
from gpmpc.gp.collapsed import VFE
from gpmpc.gp.hyperprior import LengthscalePrior
from gpmpc.gp.separate_lbfgs import objective_of_raw
from gpmpc.gp.training import fit_gp
from gpmpc.gp.vfe_bound import TrainingInputs
from gpmpc.gp.vfe_raw import VFETrainingLoss


def _data(seed=0, N=40, D=3, P=2):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(N, D))
    Y = np.stack([np.sin(X @ rng.normal(size=D)) * (p + 1) for p in range(P)], 1) + 0.05 * rng.normal(size=(N, P))
    return GPDataset(X, Y)


@pytest.mark.parametrize("prior", [None, LengthscalePrior(3.0, 2.0)])
@pytest.mark.parametrize("train_inducing", [True, False])
def test_loss_and_gradient_equal_autograd_through_the_torch_objective(prior, train_inducing):
    model = VFE.initial(_data(), 5)
    rng = np.random.default_rng(1)
    xs, ys = model.standardised_data("cpu")
    y_std = torch.as_tensor(model.standardisation.y_std)
    P, M, D = model.inducing.shape
    zu = model.inducing + 0.1 * rng.normal(size=model.inducing.shape)
    raw = [model.raw_lengthscale + 0.3 * rng.normal(size=(P, D)), model.raw_signal_var + 0.2, model.raw_noise_std - 0.5]
    loss = VFETrainingLoss(
        TrainingInputs.of(xs.numpy()),
        np.ascontiguousarray(ys.numpy().T),
        y_std.numpy(),
        M,
        model.noise_std_floor,
        model.jitter,
        prior,
        None if train_inducing else zu,
    )
    for p in range(P):
        t = [torch.tensor(a[p : p + 1], requires_grad=True) for a in raw]
        z = torch.tensor(zu[p : p + 1], requires_grad=train_inducing)
        obj, mean = objective_of_raw(model, xs, ys[:, p : p + 1], y_std[p : p + 1], *t, z, prior)
        grads = torch.autograd.grad(obj.sum(), [*t, z] if train_inducing else t)
        ref = -torch.cat([g.reshape(-1) for g in grads]).numpy() / xs.shape[0]
        x = np.concatenate([a[p].reshape(-1) for a in raw] + ([zu[p].reshape(-1)] if train_inducing else []))
        ours, grad, m = loss(p, x[None, :])
        np.testing.assert_allclose(ours[0], -float(obj.detach()) / xs.shape[0], rtol=1e-12)
        np.testing.assert_allclose(grad[0], ref, rtol=1e-8, atol=1e-12 * np.abs(ref).max())
        np.testing.assert_allclose(m[0], mean()[0].numpy(), rtol=1e-10, atol=1e-12)


def test_gradient_is_zero_beyond_the_raw_clip():
    model = VFE.initial(_data(), 4)
    xs, ys = model.standardised_data("cpu")
    M, D = model.inducing.shape[1:]
    loss = VFETrainingLoss(
        TrainingInputs.of(xs.numpy()), np.ascontiguousarray(ys.numpy().T), model.standardisation.y_std, M, 1e-4, 1e-6
    )
    x = np.concatenate([model.raw_lengthscale[0], [model.raw_signal_var[0], -60.0], model.inducing[0].ravel()])
    value, grad, _ = loss(0, x[None, :])
    assert np.isfinite(value).all() and grad[0, D + 1] == 0.0  # noise std at its floor: exp(-50) and flat


def test_vfe_fit_is_the_same_for_any_number_of_worker_processes():
    ds = _data(seed=2, P=3)
    fits = [fit_gp(ds, "vfe", num_inducing=5, iterations=40, output_workers=w)[0] for w in (1, 2, 3)]
    for other in fits[1:]:
        for name in ("inducing", "raw_lengthscale", "raw_signal_var", "raw_noise_std"):
            np.testing.assert_array_equal(getattr(other, name), getattr(fits[0], name))
        assert other.metadata["iterations_per_output"] == fits[0].metadata["iterations_per_output"]
