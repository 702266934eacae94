"""minimise_one (gpmpc/gp/lbfgs_one.py) is minimise_batched for one problem, bit for bit: iterates, losses, the
on_step sequence, iteration and evaluation counts and stop reasons, through rejected (non-finite) trials, stalled line
searches, the gradient rule and the iteration cap."""

from __future__ import annotations

import numpy as np
import pytest

from gpmpc.gp.lbfgs_batched import CurvatureMemory, backtrack_factor, minimise_batched
from gpmpc.gp.lbfgs_one import minimise_one


def rosenbrock(rows: np.ndarray, x: np.ndarray):
    """Rosenbrock in n dimensions, not finite where x_0 > 3 (trials there are rejected); aux: 2 x."""
    a, b = x[:, :-1], x[:, 1:]
    f = (100.0 * (b - a * a) ** 2 + (1.0 - a) ** 2).sum(-1)
    f = np.where(x[:, 0] > 3.0, np.nan, f)
    g = np.zeros_like(x)
    g[:, :-1] = -400.0 * a * (b - a * a) - 2.0 * (1.0 - a)
    g[:, 1:] += 200.0 * (b - a * a)
    return f, g, 2.0 * x


def _recorder(log: list):
    return lambda it, x, loss, aux, last: log.append((it, x.copy(), loss.copy(), aux.copy(), last))


@pytest.mark.parametrize("seed", range(24))
def test_one_problem_runs_exactly_as_the_batched_driver(seed):
    rng = np.random.default_rng(seed)
    x0 = 2.0 * rng.normal(size=(1, 12))
    x0[0, 0] = min(x0[0, 0], 2.5)
    rules = dict(
        iterations=20 if seed % 4 == 0 else 300,
        tolerance=1e-10,
        tolerance_window=3,
        grad_tolerance=1e-1 if seed % 5 == 0 else 1e-8,
        history_size=7,
        max_line_search=(6, 1, 2)[seed % 3],  # 1: many stalled line searches
        offset=np.array([0.5]),
    )
    log_b, log_o = [], []
    b = minimise_batched(rosenbrock, x0, on_step=_recorder(log_b), **rules)
    o = minimise_one(rosenbrock, x0, on_step=_recorder(log_o), **rules)
    np.testing.assert_array_equal(o.x, b.x)
    np.testing.assert_array_equal(o.loss, b.loss)
    assert (o.iterations, o.reasons, o.evaluations) == (b.iterations, b.reasons, b.evaluations)
    assert len(log_o) == len(log_b)
    for rec_o, rec_b in zip(log_o, log_b, strict=True):
        assert rec_o[0] == rec_b[0] and rec_o[4] == rec_b[4]
        for u, v in zip(rec_o[1:4], rec_b[1:4], strict=True):
            np.testing.assert_array_equal(u, v)


def test_every_stop_reason_is_reached_above():
    reasons = set()
    for seed in range(24):
        rng = np.random.default_rng(seed)
        x0 = 2.0 * rng.normal(size=(1, 12))
        x0[0, 0] = min(x0[0, 0], 2.5)
        res = minimise_one(
            rosenbrock,
            x0,
            iterations=20 if seed % 4 == 0 else 300,
            tolerance=1e-10,
            tolerance_window=3,
            grad_tolerance=1e-1 if seed % 5 == 0 else 1e-8,
            history_size=7,
            max_line_search=(6, 1, 2)[seed % 3],
        )
        reasons.update(res.reasons)
    assert reasons == {"tolerance", "grad_tolerance", "iterations"}


def test_backtrack_factor_equals_the_batched_rule():
    from gpmpc.gp.lbfgs_batched import _backtrack_factor

    rng = np.random.default_rng(3)
    alpha, f0, slope = rng.uniform(0.01, 2, 200), rng.normal(size=200), -rng.uniform(0.1, 5, 200)
    f1 = f0 + rng.normal(scale=3, size=200)
    f1[::17], f1[::23] = np.nan, np.inf
    want = _backtrack_factor(alpha, f0, f1, slope)
    got = [backtrack_factor(*args) for args in zip(alpha, f0, f1, slope, strict=True)]
    np.testing.assert_array_equal(got, want)


def test_one_problem_push_is_the_pair_products():
    rng = np.random.default_rng(5)
    mem = CurvatureMemory(1, 30, 4)
    pairs = [(rng.normal(size=(1, 30)), rng.normal(size=(1, 30))) for _ in range(6)]
    for s, y in pairs:
        mem.push(np.array([0]), s, y)
    S, Y = np.vstack([s for s, _ in pairs[-4:]]), np.vstack([y for _, y in pairs[-4:]])
    order = (mem.head[0] + np.arange(4)) % 4
    np.testing.assert_allclose(mem.SY[0][np.ix_(order, order)], S @ Y.T, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(mem.YY[0][np.ix_(order, order)], Y @ Y.T, rtol=1e-13, atol=1e-13)
    assert (mem.count[0], mem.head[0]) == (4, 2)


def test_more_than_one_problem_is_refused():
    with pytest.raises(ValueError, match="one problem"):
        minimise_one(rosenbrock, np.zeros((2, 3)), iterations=3, tolerance=1e-9)
