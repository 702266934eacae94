"""Redundant inducing inputs (gpmpc.gp.conditioning.redundant_inducing) and their replacement by greedy
conditional-variance picks during collapsed training (gp.reinit_rounds)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gpmpc.errors import ConfigError
from gpmpc.gp import GPDataset, fit_gp
from gpmpc.gp.conditioning import redundant_inducing
from gpmpc.gp.inducing import conditional_variance_picks


def _se(a: np.ndarray, b: np.ndarray, ls: np.ndarray, sf2: float) -> np.ndarray:
    d = (a[:, None, :] - b[None, :, :]) / ls
    return sf2 * np.exp(-0.5 * (d * d).sum(-1))


@pytest.mark.parametrize("kept", [0, 3])
def test_picks_maximise_the_dense_conditional_variance_one_after_another(kept):
    """Each pick is the training input of largest k(x,x) - k_S(x)^T (K_SS + eps I)^-1 k_S(x) given the kept inputs and
    the earlier picks, computed densely with a linear solve."""
    rng = np.random.default_rng(7)
    xs, ls, sf2, jitter = rng.normal(size=(60, 3)), np.array([0.7, 1.3, 2.0]), 1.7, 1e-8
    z = rng.normal(size=(kept, 3))
    picks = conditional_variance_picks(
        torch.as_tensor(xs), torch.as_tensor(z), torch.as_tensor(ls), torch.tensor(sf2), 6, jitter
    ).numpy()
    chosen = z
    for p in picks:
        K = _se(chosen, chosen, ls, sf2) + jitter * sf2 * np.eye(len(chosen))
        kx = _se(chosen, xs, ls, sf2)
        var = sf2 - (kx * np.linalg.solve(K, kx)).sum(0) if len(chosen) else np.full(len(xs), sf2)
        best = xs[np.argmax(var)]
        np.testing.assert_array_equal(p, best)
        chosen = np.vstack([chosen, p])
    assert len({tuple(p) for p in picks}) == 6  # never the same input twice


def test_a_duplicated_inducing_input_is_the_only_redundant_one():
    rng = np.random.default_rng(0)
    zu = rng.normal(size=(2, 6, 3)) * 3.0
    zu[1, 4] = zu[1, 1]
    red = redundant_inducing(zu, np.ones((2, 3)))
    assert red[0].size == 0
    assert red[1].tolist() in ([1], [4])


@pytest.fixture(scope="module")
def duplicated():
    """Two outputs on 1-D inputs; the initial inducing inputs hold 3 exact duplicates."""
    rng = np.random.default_rng(5)
    X = np.sort(rng.uniform(-3, 3, size=(120, 1)), axis=0)
    Y = np.stack([np.sin(2 * X[:, 0]), np.cos(3 * X[:, 0]) * X[:, 0]], axis=1) + 0.02 * rng.normal(size=(120, 2))
    z = np.array([[-2.0], [-1.0], [0.0], [1.0], [-1.0], [0.0], [1.0], [2.5]])
    return GPDataset(X, Y, ["x"], ["a", "b"]), z


def test_replacing_duplicates_raises_the_vfe_bound_and_restores_the_rank(duplicated):
    """With no L-BFGS iterations a round is the replacement alone: a duplicate adds nothing to the VFE bound and a
    new inducing input cannot lower it (the bound grows with the inducing set), so both outputs keep the round."""
    ds, z = duplicated
    common = dict(num_inducing=len(z), init_inducing=z, iterations=0, seed=0, init_lengthscale=0.3, num_threads=1)
    plain, _ = fit_gp(ds, "vfe", **common)
    fixed, _ = fit_gp(ds, "vfe", reinit_rounds=1, **common)
    assert plain.metadata["conditioning"]["effective_rank"] == [5, 5]
    assert fixed.metadata["conditioning"]["effective_rank"] == [8, 8]
    (record,) = fixed.metadata["reinit"]
    assert record["outputs"] == [0, 1] and record["replaced"] == [3, 3] and record["kept"] == [True, True]
    gain = fixed.objective() - plain.objective()
    assert np.all(gain > 1.0)
    np.testing.assert_allclose(gain, record["gain"], rtol=1e-6)
    np.testing.assert_array_equal(fixed.raw_lengthscale, plain.raw_lengthscale)  # only inducing inputs moved


@pytest.mark.parametrize("method", ["vfe", "fitc"])
def test_rounds_never_lower_an_output_below_the_plain_fit(duplicated, method):
    """A round is kept per output only where it raised the objective; otherwise that output is restored exactly."""
    ds, z = duplicated
    common = dict(num_inducing=len(z), init_inducing=z, iterations=25, tolerance=1e-9, seed=0, num_threads=1)
    plain, _ = fit_gp(ds, method, **common)
    fixed, _ = fit_gp(ds, method, reinit_rounds=2, reinit_tolerance=0.05, **common)
    assert np.all(fixed.objective() >= plain.objective() - 1e-9)
    for p in range(2):
        if not any(p in r["outputs"] and r["kept"][r["outputs"].index(p)] for r in fixed.metadata["reinit"]):
            np.testing.assert_array_equal(fixed.inducing[p], plain.inducing[p])


def test_reinit_settings_are_checked(duplicated):
    ds, z = duplicated
    common = dict(num_inducing=len(z), init_inducing=z, iterations=5)
    with pytest.raises(ConfigError, match="gp.reinit_rounds"):
        fit_gp(ds, "vfe", reinit_rounds=1, lbfgs_outputs="summed", **common)
    with pytest.raises(ConfigError, match="gp.reinit_rounds"):
        fit_gp(ds, "vfe", reinit_rounds=1, optimizer="adam", **common)
    with pytest.raises(ConfigError, match="gp.reinit_rounds"):
        fit_gp(ds, "vfe", reinit_rounds=-1, **common)
    with pytest.raises(ConfigError, match="gp.reinit_tolerance"):
        fit_gp(ds, "vfe", reinit_rounds=1, reinit_tolerance=2.0, **common)


def test_greedy_initialisation_is_the_conditional_variance_picks_of_the_data(duplicated):
    """init_inducing=greedy: distinct training inputs, the same for every output and seed, equal to the picks from an
    empty set at the initial lengthscale (standardised units)."""
    from gpmpc.gp import VFE

    ds, _ = duplicated
    a = VFE.initial(ds, 6, init_inducing="greedy", seed=0, init_lengthscale=0.5)
    b = VFE.initial(ds, 6, init_inducing="greedy", seed=9, init_lengthscale=0.5)
    np.testing.assert_array_equal(a.inducing, b.inducing)
    s = a.standardisation
    xs = torch.as_tensor((ds.Z - s.z_mean) / s.z_std)
    want = conditional_variance_picks(xs, xs[:0], torch.tensor([0.5]), torch.tensor(1.0), 6, 1e-10).numpy()
    np.testing.assert_array_equal(a.inducing[0], want)
    np.testing.assert_array_equal(a.inducing[1], want)
    assert len(np.unique(want[:, 0])) == 6
    with pytest.raises(ConfigError, match="greedy"):
        VFE.initial(ds, 6, init_inducing="farthest")
