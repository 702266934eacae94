"""Kernel (4.16), positivity transforms and jittered Cholesky."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.errors import NumericalError
from gpmpc.gp.kernels import constrained_hyperparameters, inv_positive_np, positive_np, se_ard
from gpmpc.gp.linalg import cholesky_np, robust_cholesky


def se_numpy(a, b, ls, sf2):
    d = (a[:, None, :] - b[None, :, :]) / ls
    return sf2 * np.exp(-0.5 * (d**2).sum(-1))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 7), m=st.integers(1, 7), D=st.integers(1, 4))
def test_se_ard_matches_direct_formula(seed, n, m, D):
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(n, D)), rng.normal(size=(m, D))
    ls, sf2 = rng.uniform(0.3, 3.0, size=(2, D)), rng.uniform(0.5, 2.0, size=2)
    K = se_ard(torch.as_tensor(a), torch.as_tensor(b), torch.as_tensor(ls), torch.as_tensor(sf2)).numpy()
    assert K.shape == (2, n, m)
    for p in range(2):
        np.testing.assert_allclose(K[p], se_numpy(a, b, ls[p], sf2[p]), rtol=1e-12, atol=1e-14)


def test_se_ard_batched_inputs_and_diagonal():
    rng = np.random.default_rng(1)
    x = torch.as_tensor(rng.normal(size=(2, 5, 3)))
    K = se_ard(x, x, torch.ones(2, 3, dtype=torch.float64), torch.tensor([1.5, 0.5], dtype=torch.float64))
    np.testing.assert_allclose(torch.diagonal(K, dim1=-2, dim2=-1).numpy(), [[1.5] * 5, [0.5] * 5], rtol=1e-14)
    assert torch.all(K >= 0)


def test_positive_transform_roundtrip_and_noise_floor():
    y = np.array([1e-8, 0.3, 1.0, 40.0, 1e6])
    np.testing.assert_allclose(positive_np(inv_positive_np(y)), y, rtol=1e-13)
    raw = torch.tensor([-50.0, 0.0], dtype=torch.float64)
    _, _, nv = constrained_hyperparameters(
        torch.zeros(2, 1, dtype=torch.float64),
        torch.zeros(2, dtype=torch.float64),
        raw,
        1e-4,
        torch.tensor([2.0, 0.5], dtype=torch.float64),
    )
    # noise std = floor + exp(raw) in ORIGINAL units; standardised variance divides by y_std^2
    np.testing.assert_allclose(nv.numpy(), [((1e-4 + np.exp(-50.0)) / 2.0) ** 2, ((1e-4 + 1.0) / 0.5) ** 2])


@pytest.mark.parametrize("method", ["vfe", "fitc"])
def test_collapsed_objective_finite_at_far_line_search_trial_points(method):
    """A quasi-Newton trial step can move raw (log) hyperparameters by hundreds (seen on the UR10e data with fixed
    inducing inputs: lengthscales 1e-248 .. inf). The objective there must be finite and bad, so the line search
    backtracks, instead of a non-finite K_uu ending the fit; inside the bound the transform is exactly exp."""
    from gpmpc.gp.collapsed_objective import collapsed_objective
    from gpmpc.gp.kernels import RAW_LOG_BOUND, positive

    rng = np.random.default_rng(0)
    xs, ys, zu = (torch.as_tensor(rng.normal(size=s)) for s in ((40, 3), (40, 2), (2, 5, 3)))
    y_std, f64 = torch.ones(2, dtype=torch.float64), {"dtype": torch.float64}
    ok = constrained_hyperparameters(
        torch.zeros(2, 3, **f64), torch.zeros(2, **f64), torch.full((2,), -2.0, **f64), 1e-4, y_std
    )
    f_ok = collapsed_objective(method, xs, ys, zu, *ok, 1e-6)[0]
    raw = (
        torch.tensor([[-600.0, 0.0, 700.0], [800.0, 900.0, -1000.0]], **f64),
        torch.tensor([800.0, -700.0], **f64),
        torch.tensor([-900.0, 600.0], **f64),
    )
    far = constrained_hyperparameters(*raw, 1e-4, y_std)
    f_far = collapsed_objective(method, xs, ys, zu, *far, 1e-6)[0]
    assert torch.all(torch.isfinite(f_far)) and torch.all(f_far < f_ok)
    x = torch.linspace(-RAW_LOG_BOUND, RAW_LOG_BOUND, 11, dtype=torch.float64)
    assert torch.equal(positive(x), torch.exp(x))
    np.testing.assert_array_equal(positive_np(x.numpy()), np.exp(x.numpy()))


def test_cholesky_plain_matrix_needs_no_jitter():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(6, 6))
    S = A @ A.T + 6 * np.eye(6)
    L, jit = robust_cholesky(torch.as_tensor(S), return_jitter=True)
    np.testing.assert_allclose(L.numpy(), np.linalg.cholesky(S), rtol=1e-12)
    assert float(jit) == 0.0


def test_cholesky_jitter_escalation_on_singular_matrix():
    x = np.linspace(0, 1, 8)
    v = np.stack([x, x**2], axis=1)
    S = v @ v.T  # rank 2, 8 x 8: plain Cholesky fails
    assert np.linalg.matrix_rank(S) == 2
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(S)
    L, jit = robust_cholesky(torch.as_tensor(S), "test matrix", return_jitter=True)
    L = L.numpy()
    scale = np.mean(np.diag(S))
    assert np.all(np.isfinite(L))
    assert 0 < float(jit) <= 1e-4 * scale
    np.testing.assert_allclose(L @ L.T, S + float(jit) * np.eye(8), atol=1e-12)


def test_cholesky_batched_jitter_only_where_needed():
    good = np.eye(3) * 2.0
    bad = np.ones((3, 3))  # rank 1
    L, jit = robust_cholesky(torch.as_tensor(np.stack([good, bad])), "K_uu of output {index}", return_jitter=True)
    assert float(jit[0]) == 0.0 and float(jit[1]) > 0.0
    np.testing.assert_allclose(L[0].numpy(), np.sqrt(2.0) * np.eye(3))


def test_cholesky_hopeless_matrix_raises_with_name_and_condition():
    S = np.stack([np.eye(3), -np.eye(3)])  # second one negative definite
    with pytest.raises(NumericalError) as exc:
        robust_cholesky(torch.as_tensor(S), "K_uu of output {index}")
    err = exc.value
    assert err.what == "K_uu of output 1"
    assert "condition number estimate" in err.problem
    assert err.fix


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_cholesky_nonfinite_raises_never_nan(bad):
    S = np.eye(4)
    S[1, 1] = bad
    with pytest.raises(NumericalError) as exc:
        cholesky_np(S, "K_zz")
    assert exc.value.what == "K_zz"
    assert "non-finite" in exc.value.problem


def test_cholesky_gradient_flows_through_jitter():
    a = torch.tensor([[1.0, 1.0], [1.0, 1.0]], dtype=torch.float64, requires_grad=True)
    L = robust_cholesky(a)
    L.sum().backward()
    assert a.grad is not None and torch.all(torch.isfinite(a.grad))
