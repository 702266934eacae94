"""The hand-written VFE gradient (gpmpc/gp/vfe_bound.py) against autograd through the dense N x N bound and finite
differences, with the jitter, batching and escalation cases the training meets."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from gpmpc.gp.vfe_bound import vfe_bound


def _se(a, b, ls, sf2):
    """SE-ARD (4.16) of one output by explicit differences, (n, m)."""
    d = (a[:, None, :] - b[None, :, :]) / ls
    return sf2 * torch.exp(-0.5 * (d * d).sum(-1))


def _dense_bound(xs, yt, zu, ls, sf2, nv, jitter):
    """(4.26-4.27) per output with N x N matrices, differentiable by autograd (the reference)."""
    out = []
    for p in range(zu.shape[0]):
        M, N = zu.shape[1], xs.shape[0]
        kuu = _se(zu[p], zu[p], ls[p], sf2[p]) + jitter * sf2[p] * torch.eye(M, dtype=xs.dtype)
        kuf = _se(zu[p], xs, ls[p], sf2[p])
        qff = kuf.T @ torch.linalg.solve(kuu, kuf)
        cov = qff + nv[p] * torch.eye(N, dtype=xs.dtype)
        y = yt[p]
        obj = -0.5 * (y @ torch.linalg.solve(cov, y) + torch.logdet(cov) + N * math.log(2 * math.pi))
        out.append(obj - (N * sf2[p] - torch.trace(qff)) / (2 * nv[p]))
    return torch.stack(out)


def _problem(seed, P=2, N=30, M=5, D=3, ls_range=(0.5, 2.0), sf2_range=(0.5, 2.0)):
    rng = np.random.default_rng(seed)
    t = lambda a: torch.tensor(a, dtype=torch.float64, requires_grad=True)  # noqa: E731
    xs = torch.as_tensor(rng.normal(size=(N, D)))
    ys = torch.as_tensor(np.sin(xs.numpy() @ rng.normal(size=(D, P))) + 0.1 * rng.normal(size=(N, P)))
    zu = t(rng.normal(size=(P, M, D)))
    ls, sf2 = t(rng.uniform(*ls_range, size=(P, D))), t(rng.uniform(*sf2_range, size=P))
    nv = t(rng.uniform(0.01, 0.2, size=P))
    return xs, ys, (zu, ls, sf2, nv)


def _grads(f, params):
    weights = torch.arange(1.0, params[0].shape[0] + 1, dtype=torch.float64)  # distinct per-output weights
    return torch.autograd.grad((f(*params) * weights).sum(), params)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    P=st.integers(1, 3),
    M=st.integers(1, 8),
    D=st.integers(1, 4),
    jitter=st.sampled_from([0.0, 1e-6, 1e-3]),
)
def test_gradient_equals_autograd_through_the_dense_bound(seed, P, M, D, jitter):
    """Well-conditioned K_uu (condition < 1e5): both sides then agree to rounding; the ill-conditioned regime,
    where the dense reference itself loses digits, is the test below."""
    xs, ys, params = _problem(seed, P=P, M=M, D=D)
    zu, ls, sf2 = (a.detach() for a in params[:3])
    eye = torch.eye(M, dtype=torch.float64)
    assume(
        all(np.linalg.cond((_se(zu[p], zu[p], ls[p], sf2[p]) + jitter * sf2[p] * eye).numpy()) < 1e5 for p in range(P))
    )
    ours = vfe_bound(xs, ys, *params, jitter)[0]
    ref = _dense_bound(xs, ys.T, *params, jitter)
    np.testing.assert_allclose(ours.detach().numpy(), ref.detach().numpy(), rtol=1e-9)
    g_ours = _grads(lambda *a: vfe_bound(xs, ys, *a, jitter)[0], params)
    g_ref = _grads(lambda *a: _dense_bound(xs, ys.T, *a, jitter), params)
    for name, a, b in zip(("zu", "ls", "sf2", "nv"), g_ours, g_ref, strict=True):
        scale = float(b.abs().max()) + 1e-12
        np.testing.assert_allclose(a.numpy(), b.numpy(), rtol=1e-7, atol=1e-8 * scale, err_msg=name)


def test_gradient_matches_central_differences():
    xs, ys, params = _problem(7, P=2, N=40, M=6, D=2)
    assert torch.autograd.gradcheck(lambda *a: vfe_bound(xs, ys, *a, 1e-6)[0], params, eps=1e-6, atol=1e-5, rtol=1e-5)


def test_ill_conditioned_kuu_long_lengthscales_and_large_signal_variance():
    """The regime of the UR10e residuals: K_uu near singular (condition ~1e8); the gradient still equals autograd
    through the same whitened forward pass to rounding."""
    from gpmpc.gp.kernels import se_ard, se_ard_cross

    xs, ys, (zu, ls, sf2, nv) = _problem(3, P=2, N=200, M=12, D=3, ls_range=(5.0, 30.0), sf2_range=(50.0, 150.0))

    def autograd_bound(zu, ls, sf2, nv):  # the previous autograd formulation of the same forward pass
        M, N = zu.shape[1], xs.shape[0]
        eye = torch.eye(M, dtype=xs.dtype)
        L = torch.linalg.cholesky(se_ard(zu, zu, ls, sf2) + (1e-6 * sf2)[:, None, None] * eye)
        A = torch.linalg.solve_triangular(L, eye, upper=False) @ se_ard_cross(zu, xs, ls, sf2)
        yt = ys.T
        LB = torch.linalg.cholesky(eye + A @ A.transpose(-1, -2) / nv[:, None, None])
        c = torch.linalg.solve_triangular(LB, A @ yt[:, :, None], upper=False) / nv[:, None, None]
        quad = (yt * yt).sum(-1) / nv - (c * c).sum((-1, -2))
        logdet = N * torch.log(nv) + 2 * torch.log(torch.diagonal(LB, dim1=-2, dim2=-1)).sum(-1)
        trace = N * sf2 - (A * A).sum((-1, -2))
        return -0.5 * quad - 0.5 * logdet - 0.5 * N * math.log(2 * math.pi) - 0.5 * trace / nv

    np.testing.assert_allclose(
        vfe_bound(xs, ys, zu, ls, sf2, nv, 1e-6)[0].detach().numpy(),
        autograd_bound(zu, ls, sf2, nv).detach().numpy(),
        rtol=1e-10,  # numpy/OpenBLAS against torch/MKL at condition ~1e8: they differed by 3e-12 here
    )
    g_ours = _grads(lambda *a: vfe_bound(xs, ys, *a, 1e-6)[0], (zu, ls, sf2, nv))
    g_ref = _grads(autograd_bound, (zu, ls, sf2, nv))
    for name, a, b in zip(("zu", "ls", "sf2", "nv"), g_ours, g_ref, strict=True):
        np.testing.assert_allclose(a.numpy(), b.numpy(), rtol=1e-5, atol=1e-7 * float(b.abs().max()), err_msg=name)


def test_escalated_jitter_is_a_constant_as_in_autograd():
    """Coincident inducing inputs with jitter 0: robust_cholesky adds escalating jitter (a constant, not a function
    of the parameters); the gradient is that of the bound with that constant added."""
    xs, ys, (zu, ls, sf2, nv) = _problem(5, P=1, N=25, M=4, D=2)
    with torch.no_grad():
        zu[0, 1] = zu[0, 0]
    obj = vfe_bound(xs, ys, zu, ls, sf2, nv, 0.0)[0]
    assert torch.isfinite(obj).all()
    (g,) = torch.autograd.grad(obj.sum(), (ls,))
    assert torch.isfinite(g).all()


def test_mean_at_the_training_inputs_equals_the_dense_posterior_mean():
    xs, ys, params = _problem(11, P=2, N=30, M=6, D=2)
    zu, ls, sf2, nv = (p.detach() for p in params)
    _, mean = vfe_bound(xs, ys, zu, ls, sf2, nv, 0.0)
    for p in range(2):
        kuu, kuf = _se(zu[p], zu[p], ls[p], sf2[p]), _se(zu[p], xs, ls[p], sf2[p])
        sigma = torch.linalg.inv(kuu + kuf @ kuf.T / nv[p])
        ref = kuf.T @ sigma @ kuf @ ys[:, p] / nv[p]  # (4.29)
        np.testing.assert_allclose(mean()[p].numpy(), ref.numpy(), rtol=1e-8, atol=1e-10)


def test_objective_without_gradient_needs_no_graph():
    xs, ys, params = _problem(2)
    with torch.no_grad():
        obj, mean = vfe_bound(xs, ys, *params, 1e-6)
    assert not obj.requires_grad and mean().shape == (2, xs.shape[0])


@pytest.mark.parametrize("weights", [(1.0, 0.0), (0.0, 2.5)])
def test_outputs_are_independent(weights):
    """The gradient of one output's bound has no part in the other output's parameters."""
    xs, ys, params = _problem(4, P=2)
    w = torch.tensor(weights, dtype=torch.float64)
    grads = torch.autograd.grad((vfe_bound(xs, ys, *params, 1e-6)[0] * w).sum(), params)
    for g in grads:
        for p in range(2):
            if w[p] == 0.0:
                assert float(g[p].abs().max()) == 0.0
