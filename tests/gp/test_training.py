"""fit_gp: dispatch, validation, history, progress, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gpmpc.errors import ConfigError
from gpmpc.gp import SVGP, ExactGP, GPDataset, TrainingHistory, fit_gp


@pytest.fixture(scope="module")
def ds():
    rng = np.random.default_rng(0)
    Z = rng.normal(size=(80, 3))
    Y = np.stack([np.sin(Z[:, 0]), 0.5 * Z[:, 1]], axis=1) + 0.05 * rng.normal(size=(80, 2))
    return GPDataset(Z, Y)


def test_unknown_method_and_bad_arguments(ds):
    with pytest.raises(ConfigError) as exc:
        fit_gp(ds, "sparse_spectrum")
    assert exc.value.field == "gp.method" and "exact" in exc.value.fix
    with pytest.raises(ConfigError, match="gp.dataset"):
        fit_gp((ds.Z, ds.Y), "exact")
    for kw, field in (
        ({"iterations": -1}, "gp.iterations"),
        ({"learning_rate": 0.0}, "gp.learning_rate"),
        ({"batch_size": 0}, "gp.batch_size"),
        ({"noise_std_floor": -1e-4}, "gp.noise_std_floor"),
        ({"num_inducing": 0}, "gp.num_inducing"),
        ({"log_every": 0}, "gp.log_every"),
        ({"device": "tpu"}, "gp.device"),
        ({"q_update": "sgd"}, "gp.q_update"),
        ({"final_q": "x"}, "gp.final_q"),
        ({"natgrad_step": 1.5}, "gp.natgrad_step"),
        ({"num_threads": -2}, "gp.num_threads"),
        ({"output_workers": -3}, "gp.output_workers"),
        ({"output_workers": 1.5}, "gp.output_workers"),
    ):
        with pytest.raises(ConfigError) as exc:
            fit_gp(ds, "svgp", **{"iterations": 2, **kw})
        assert exc.value.field == field, kw
    with pytest.raises(ConfigError, match="gp.optimizer"):
        fit_gp(ds, "exact", optimizer="newton")


@pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA present")
def test_cuda_unavailable_is_a_config_error(ds):
    with pytest.raises(ConfigError) as exc:
        fit_gp(ds, "svgp", device="cuda")
    assert exc.value.field == "gp.device" and "cpu" in exc.value.fix


@pytest.mark.parametrize(
    "method, iterations, log_every, expected", [("svgp", 60, 25, [0, 25, 50, 60]), ("exact", 4, 2, [0, 2, 4])]
)
def test_history_shapes_records_and_progress(ds, method, iterations, log_every, expected):
    calls = []
    threads = torch.get_num_threads()
    model, hist = fit_gp(
        ds,
        method,
        iterations=iterations,
        log_every=log_every,
        num_inducing=10,
        progress=lambda it, total, obj: calls.append((it, total, obj)),
        tolerance=0.0,
    )
    assert torch.get_num_threads() == threads  # restored
    assert isinstance(model, SVGP if method == "svgp" else ExactGP)
    assert isinstance(hist, TrainingHistory)
    K = len(expected)
    np.testing.assert_array_equal(hist.iteration, expected)
    assert hist.objective.shape == (K,) and hist.wall_s.shape == (K,)
    for name in ("objective_per_output", "rmse", "noise_var", "signal_var"):
        assert getattr(hist, name).shape == (K, 2), name
    assert hist.lengthscales.shape == (K, 2, 3)
    np.testing.assert_allclose(hist.objective, hist.objective_per_output.sum(1))
    assert np.all(np.diff(hist.wall_s) >= 0)
    np.testing.assert_allclose(hist.noise_var[-1], model.noise_variance)
    np.testing.assert_allclose(hist.lengthscales[-1], model.lengthscales)
    assert [c[0] for c in calls] == expected and all(c[1] == iterations for c in calls)
    np.testing.assert_allclose([c[2] for c in calls], hist.objective)
    recs = hist.records()
    assert len(recs) == K
    json.dumps(recs)  # plain floats / lists only
    assert recs[-1]["iteration"] == float(expected[-1]) and len(recs[-1]["lengthscales"]) == 2
    # rmse is the training-set RMSE of the mean in original units
    mu, _ = model.predict(ds.Z)
    np.testing.assert_allclose(hist.rmse[-1], np.sqrt(np.mean((mu - ds.Y) ** 2, axis=0)), rtol=1e-6)
    assert model.metadata["iterations_run"] == expected[-1] and model.metadata["method"] == method


def test_exact_training_deterministic(ds):
    a, ha = fit_gp(ds, "exact", iterations=5)
    b, hb = fit_gp(ds, "exact", iterations=5)
    for k, v in a.raw_parameters().items():
        np.testing.assert_array_equal(v, b.raw_parameters()[k])
    np.testing.assert_array_equal(ha.objective, hb.objective)


def test_zero_iterations_returns_initial_model(ds):
    model, hist = fit_gp(ds, "svgp", iterations=0, num_inducing=5)
    np.testing.assert_array_equal(hist.iteration, [0])
    np.testing.assert_allclose(model.lengthscales, 3.0 * ds.Z.std(0)[None].repeat(2, 0))


@pytest.mark.parametrize("method", ["vfe", "fitc"])
def test_restarts_keep_the_best_objective_per_output(method):
    rng = np.random.default_rng(3)
    Z = rng.uniform(-3, 3, size=(150, 2))
    Y = np.column_stack([np.sin(2 * Z[:, 0]) * np.cos(Z[:, 1]), np.tanh(Z[:, 1] * Z[:, 0])])
    Y += 0.05 * rng.standard_normal(Y.shape)
    data = GPDataset(Z, Y)
    kw = dict(num_inducing=4, iterations=60, seed=0)
    one, _ = fit_gp(data, method, **kw)
    three, _ = fit_gp(data, method, restarts=3, **kw)
    obj = np.asarray(three.metadata["restart_objectives"])
    assert obj.shape == (3, 2)
    np.testing.assert_allclose(obj[0], one.objective(), rtol=1e-9)  # restart 0 is the plain fit
    np.testing.assert_allclose(three.objective(), obj.max(axis=0), rtol=1e-9)  # each output: the best fit
    assert np.all(three.objective() >= one.objective() - 1e-9)
    with pytest.raises(ConfigError, match="gp.restarts"):
        fit_gp(data, method, restarts=0, **kw)
