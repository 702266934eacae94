"""gpmpc.gp.conditioning: effective rank, jitter used and the report a trained sparse GP carries."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.gp import GPDataset, fit_gp
from gpmpc.gp.conditioning import (
    closest_pair,
    effective_rank,
    jitter_used,
    kernel_of_inducing,
    pivoted_conditional_variances,
)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(1, 12))
def test_pivots_multiply_to_the_determinant(seed, m):
    """The conditional variances of a full pivoted Cholesky are its squared pivots: their product is det K."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(m, m))
    k = a @ a.T + 0.5 * np.eye(m)
    piv = pivoted_conditional_variances(k)
    assert np.all(np.diff(piv) <= 1e-12 * piv[0])  # greedy: non-increasing
    np.testing.assert_allclose(np.prod(piv), np.linalg.det(k), rtol=1e-9)


def test_collapsed_inducing_inputs_lower_the_effective_rank_and_need_jitter():
    rng = np.random.default_rng(0)
    zu = rng.normal(size=(2, 6, 3)) * 3.0
    zu[1, 5] = zu[1, 4]  # output 1: two inducing inputs on top of each other
    ls, sf2 = np.ones((2, 3)), np.array([1.0, 4.0])
    assert effective_rank(zu, ls) == [6, 5]
    pair = closest_pair(zu, ls)
    assert pair[0] > 0.1 and pair[1] < 1e-8
    used = jitter_used(zu, ls, sf2, 0.0)
    assert used[0] == 0.0  # a well-conditioned K_uu gets none
    # the collapsed one gets jitter exactly where its plain Cholesky fails (whether it does is rounding)
    k1 = torch.as_tensor(sf2[1] * kernel_of_inducing(zu, ls)[1])
    assert (used[1] > 0.0) == bool(torch.linalg.cholesky_ex(k1).info != 0)
    np.testing.assert_array_equal(jitter_used(zu[:1], ls[:1], sf2[:1], 1e-6), [1e-6])
    np.testing.assert_allclose(np.diagonal(kernel_of_inducing(zu, ls), axis1=1, axis2=2), 1.0)


@pytest.mark.parametrize("method", ["vfe", "svgp"])
def test_a_trained_sparse_gp_records_its_conditioning(method):
    rng = np.random.default_rng(1)
    Z = rng.normal(size=(200, 2))
    data = GPDataset(Z, np.stack([np.sin(Z[:, 0]), np.cos(Z[:, 1])], 1) + 0.05 * rng.normal(size=(200, 2)))
    model, _ = fit_gp(data, method, num_inducing=8, iterations=40, jitter=1e-8)
    rep = model.metadata["conditioning"]
    assert len(rep["effective_rank"]) == 2 and all(1 <= r <= 8 for r in rep["effective_rank"])
    assert all(j >= 1e-8 for j in rep["jitter_used"])
    if method == "vfe":  # the bound as optimised (the model's own objective) and jitter-free
        np.testing.assert_allclose(rep["objective"], model.objective(), rtol=1e-12)
        np.testing.assert_allclose(rep["objective_jitter_free"], model.objective(0.0), rtol=1e-12)
        assert np.all(np.abs(np.subtract(rep["objective"], rep["objective_jitter_free"])) < 1.0)


def test_the_recorded_jitter_is_the_one_predict_and_the_export_factorise_with():
    """K_uu + jitter_used sf2 I reproduces predict()'s Cholesky factor (the export is built from it), also where
    K_uu needed more than the configured jitter (two inducing inputs on top of each other, jitter 0)."""
    from gpmpc.gp.collapsed import VFE

    rng = np.random.default_rng(4)
    Z = rng.normal(size=(60, 2))
    data = GPDataset(Z, np.stack([np.sin(Z[:, 0]), Z[:, 1] ** 2], 1))
    zu = Z[:6].copy()
    zu[5] = zu[4]
    model = VFE.from_hyperparameters(data, zu, [[1.0, 1.5], [0.8, 1.2]], [1.0, 2.0], [0.01, 0.02], jitter=0.0)
    used = np.asarray(model.conditioning()["jitter_used"])
    ls, sf2, _ = (t.numpy() for t in model.torch_hyperparameters())
    kuu = kernel_of_inducing(model.inducing, ls) * sf2[:, None, None]
    chol = model.predictive_terms().chol
    for p in range(2):
        want = np.linalg.cholesky(kuu[p] + used[p] * sf2[p] * np.eye(6))
        np.testing.assert_allclose(chol[p], want, rtol=1e-9, atol=1e-10 * np.sqrt(sf2[p]))  # a tiny pivot: rounding
