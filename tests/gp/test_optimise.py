"""The shared full-batch loop: L-BFGS stopping rules, Adam step count, log_every, fused kernel and Gram paths."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.errors import ConfigError, NumericalError
from gpmpc.gp import GPDataset, fit_gp
from gpmpc.gp.kernels import available_cores, resolve_threads, se_ard, se_ard_cross, torch_threads
from gpmpc.gp.optimise import maximise_full_batch


def _quadratic(dim: int = 5, scale: float = 1.0):
    """Concave quadratic objective per 'output' (P=1) with maximum at 1: f = -scale * sum (x - 1)^2 * w."""
    x = torch.zeros(dim, dtype=torch.float64, requires_grad=True)
    w = torch.linspace(1.0, 3.0, dim, dtype=torch.float64)
    calls = {"grad": 0, "nograd": 0}

    def evaluate(grad: bool):
        calls["grad" if grad else "nograd"] += 1
        with torch.set_grad_enabled(grad):
            obj = -scale * (w * (x - 1.0) ** 2).sum()[None]
        return obj, lambda: torch.zeros(1, 3, dtype=torch.float64)

    return x, evaluate, calls


def _run(x, evaluate, logged, **kw):
    args = dict(
        n_samples=1,
        log_y_std=np.zeros(1),
        optimizer="lbfgs",
        learning_rate=1.0,
        iterations=100,
        tolerance=0.0,
        log_every=1,
        history_size=10,
        max_line_search=25,
        cache_size=8,
        what="test",
    )
    args.update(kw)
    return maximise_full_batch([x], evaluate, lambda it, o, m: logged.append(it) or float(o.sum()), **args)


def test_lbfgs_tolerance_stops_early_on_an_easy_problem():
    x, evaluate, _ = _quadratic()
    logged: list[int] = []
    it, f, reason = _run(x, evaluate, logged, tolerance=1e-12)
    assert reason == "tolerance" and it < 30  # 100 is only the cap
    assert f == pytest.approx(0.0, abs=1e-10)
    np.testing.assert_allclose(x.detach().numpy(), 1.0, atol=1e-6)
    assert logged[-1] == it


def test_lbfgs_grad_tolerance_and_cap():
    x, evaluate, _ = _quadratic()
    it, _, reason = _run(x, evaluate, [], grad_tolerance=1e-3)
    assert reason == "grad_tolerance" and it < 30
    # the gradient of the quadratic at the stop is small, but not yet at the optimum's rounding level
    assert float((2 * torch.linspace(1, 3, 5, dtype=torch.float64) * (x.detach() - 1)).abs().max()) <= 1e-3
    x2, evaluate2, _ = _quadratic()
    it2, _, reason2 = _run(x2, evaluate2, [], iterations=2)
    assert (it2, reason2) == (2, "iterations")


def test_tolerance_window_needs_w_iterations_of_small_progress():
    x, evaluate, _ = _quadratic(scale=1e-3)
    # a huge tolerance stops as soon as the window is full: after exactly w iterations
    for w in (1, 4):
        x.data.zero_()
        it, _, reason = _run(x, evaluate, [], tolerance=1e9, tolerance_window=w)
        assert (it, reason) == (w, "tolerance")


@pytest.mark.parametrize("log_every", [1, 3, 7])
def test_log_every_is_respected_for_lbfgs(log_every):
    x, evaluate, _ = _quadratic()
    logged: list[int] = []
    it, _, _ = _run(x, evaluate, logged, iterations=10, log_every=log_every, tolerance=-1.0)  # never converges
    assert it == 10
    assert logged == sorted({0, *range(log_every, 11, log_every), 10})


def test_adam_runs_exactly_the_iterations_and_logs_every_k():
    x, evaluate, calls = _quadratic()
    logged: list[int] = []
    it, _, reason = _run(
        x, evaluate, logged, optimizer="adam", learning_rate=0.1, iterations=25, log_every=10, tolerance=1.0
    )  # tolerance is an L-BFGS rule: Adam ignores it
    assert (it, reason) == (25, "iterations")
    assert logged == [0, 10, 20, 25]
    assert calls["grad"] == 25  # one gradient per step, nothing more
    assert calls["nograd"] == len(logged)  # diagnostics only at the logged steps


def test_nonfinite_objective_is_a_numerical_error():
    x = torch.zeros(2, dtype=torch.float64, requires_grad=True)

    def evaluate(grad: bool):
        with torch.set_grad_enabled(grad):
            return (x.sum() * float("nan"))[None], lambda: torch.zeros(1, 1)

    with pytest.raises(NumericalError, match="test training objective"):
        _run(x, evaluate, [])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**16), m=st.integers(1, 7), n=st.integers(1, 30), d=st.integers(1, 5))
def test_fused_cross_kernel_matches_se_ard(seed, m, n, d):
    rng = np.random.default_rng(seed)
    z = torch.as_tensor(rng.normal(size=(2, m, d)))
    x = torch.as_tensor(rng.normal(size=(n, d)) * 2)
    ls = torch.as_tensor(rng.uniform(0.3, 3.0, size=(2, d)))
    sf2 = torch.as_tensor(rng.uniform(0.1, 2.0, size=2))
    np.testing.assert_allclose(
        se_ard_cross(z, x, ls, sf2).numpy(), se_ard(z, x, ls, sf2).numpy(), rtol=1e-11, atol=1e-13
    )


def test_threads_default_to_all_cores_and_are_restored():
    assert resolve_threads(None) == resolve_threads(0) == available_cores() >= 1
    assert resolve_threads(3) == 3
    before = torch.get_num_threads()
    with torch_threads(None):
        assert torch.get_num_threads() == available_cores()
    assert torch.get_num_threads() == before


def test_fit_gp_records_stop_reason_and_log_every():
    rng = np.random.default_rng(3)
    X = rng.uniform(-2, 2, size=(60, 2))
    ds = GPDataset(X, np.sin(X[:, :1]) + 0.05 * rng.normal(size=(60, 1)))
    model, hist = fit_gp(ds, "vfe", num_inducing=6, iterations=500, tolerance=1e-7, tolerance_window=5, log_every=10)
    last = int(hist.iteration[-1])
    assert model.metadata["stop_reason"] == "tolerance" and last < 500
    assert hist.iteration.tolist() == [*range(0, last, 10), last] or hist.iteration.tolist() == [
        *range(0, last + 1, 10)
    ]
    with pytest.raises(ConfigError, match="tolerance_window"):
        fit_gp(ds, "vfe", num_inducing=6, tolerance_window=0)
