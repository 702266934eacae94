"""Per-problem L-BFGS evaluated in batch: compact inverse-Hessian form, convergence, independence, stopping."""

from __future__ import annotations

import numpy as np
import pytest

from gpmpc.gp.lbfgs_batched import CurvatureMemory, minimise_batched


def two_loop(pairs: list[tuple[np.ndarray, np.ndarray]], v: np.ndarray) -> np.ndarray:
    """Textbook L-BFGS two-loop recursion (Nocedal & Wright, Alg. 7.4), H_0 = gamma I, pairs oldest first."""
    if not pairs:
        return v.copy()
    q, alphas = v.copy(), []
    for s, y in reversed(pairs):
        a = (s @ q) / (s @ y)
        q -= a * y
        alphas.append(a)
    s, y = pairs[-1]
    r = (s @ y) / (y @ y) * q
    for (s, y), a in zip(pairs, reversed(alphas), strict=True):
        r += s * (a - (y @ r) / (s @ y))
    return r


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compact_form_equals_two_loop_recursion(seed):
    """Ring buffer wrapping, problems with different numbers of pairs, a cleared problem (H = I)."""
    rng = np.random.default_rng(seed)
    P, n, m = 4, 6, 3
    mem = CurvatureMemory(P, n, m)
    pairs: list[list] = [[] for _ in range(P)]
    for k in range(7):
        rows = np.array([p for p in range(P) if p != 1 or k % 3 == 0])  # problem 1 gets fewer pairs
        A = rng.normal(size=(rows.size, n, n))
        s = rng.normal(size=(rows.size, n))
        y = ((A @ A.transpose(0, 2, 1) + np.eye(n)) @ s[:, :, None])[..., 0]  # s^T y > 0
        mem.push(rows, s, y)
        for i, p in enumerate(rows.tolist()):
            pairs[p] = [*pairs[p], (s[i], y[i])][-m:]
        if k == 5:
            mem.clear(np.array([3]))
            pairs[3] = []
    v = rng.normal(size=(P, n))
    hv = mem.apply(np.arange(P), v)
    for p in range(P):
        np.testing.assert_allclose(hv[p], two_loop(pairs[p], v[p]), rtol=1e-12, atol=1e-12)
    sub = np.array([1, 3])
    np.testing.assert_allclose(mem.apply(sub, v[sub]), hv[sub], rtol=1e-14, atol=1e-14)


def quadratics(P: int, n: int, seed: int = 0):
    g = np.random.default_rng(seed)
    A = g.normal(size=(P, n, n))
    Q = A @ A.transpose(0, 2, 1) + np.logspace(-1, 1, P)[:, None, None] * np.eye(n)
    c = g.normal(size=(P, n))
    calls: list[list[int]] = []

    def evaluate(rows, x):
        calls.append(rows.tolist())
        grad = (Q[rows] @ x[:, :, None])[..., 0] - c[rows]
        return 0.5 * (x * (grad - c[rows])).sum(-1), grad, None

    return evaluate, np.linalg.solve(Q, c[:, :, None])[..., 0], calls


def test_converges_on_quadratics_and_finished_problems_leave_the_batch():
    evaluate, x_star, calls = quadratics(3, 8)
    res = minimise_batched(
        evaluate, np.zeros((3, 8)), iterations=500, tolerance=0.0, grad_tolerance=1e-6, history_size=10
    )  # 1e-6: clear of the rounding floor of these losses (problem 0 stalls there at ~1e-7)
    np.testing.assert_allclose(res.x, x_star, rtol=0, atol=1e-5)
    assert res.reasons == ["grad_tolerance"] * 3
    assert len(set(res.iterations)) > 1  # each problem stops on its own
    assert max(res.iterations) < 60
    assert calls[0] == [0, 1, 2] and min(len(c) for c in calls) < 3  # stopped problems are not evaluated again


def rosenbrock(scales: np.ndarray):
    """Scaled 2-D Rosenbrock functions l_p(x) = s_p ((1 - x0)^2 + 100 (x1 - x0^2)^2), minimum at (1, 1)."""

    def evaluate(rows, x):
        s, a, b = scales[rows], x[:, 0], x[:, 1]
        loss = s * ((1 - a) ** 2 + 100 * (b - a * a) ** 2)
        grad = np.stack([s * (-2 * (1 - a) - 400 * a * (b - a * a)), s * 200 * (b - a * a)], -1)
        return loss, grad, x.copy()

    return evaluate


def test_batched_run_equals_each_problem_alone():
    scales = np.array([1.0, 30.0, 0.01])
    x0 = np.array([[-1.2, 1.0], [0.5, -0.5], [2.0, 2.0]])
    kw = dict(iterations=400, tolerance=1e-12, tolerance_window=3, history_size=5)
    together = minimise_batched(rosenbrock(scales), x0, **kw)
    for p in range(3):
        alone = minimise_batched(rosenbrock(scales[[p]]), x0[[p]], **kw)
        np.testing.assert_allclose(together.x[p], alone.x[0], rtol=0, atol=1e-12)
        assert together.iterations[p] == alone.iterations[0] and together.reasons[p] == alone.reasons[0]
    np.testing.assert_allclose(together.x, np.ones((3, 2)), rtol=0, atol=1e-4)


def test_on_step_sees_monotone_losses_and_the_aux_of_accepted_points():
    scales = np.array([1.0, 5.0])
    seen = []
    res = minimise_batched(
        rosenbrock(scales),
        np.array([[-1.2, 1.0], [0.0, 0.0]]),
        iterations=200,
        tolerance=1e-10,
        on_step=lambda it, x, loss, aux, last: seen.append((it, loss.copy(), x.copy(), aux.copy(), last)),
    )
    assert [s[0] for s in seen] == list(range(len(seen))) and seen[-1][4] and not any(s[4] for s in seen[:-1])
    losses = np.stack([s[1] for s in seen])
    assert bool((losses[1:] <= losses[:-1]).all())  # Armijo: every accepted step decreases the loss
    for _, _, x, aux, _ in seen:
        np.testing.assert_array_equal(aux, x)  # the aux kept is the accepted point's
    assert res.evaluations >= max(res.iterations)


def test_non_finite_trial_points_are_rejected_and_a_non_finite_start_raises():
    def evaluate(rows, x):  # (x - 2)^2, undefined (NaN) beyond x > 3: the first full step lands there
        loss = np.where(x[:, 0] > 3, np.nan, (x[:, 0] - 2) ** 2)
        return loss, 2 * (x - 2), None

    res = minimise_batched(
        evaluate, np.array([[-40.0]]), iterations=100, tolerance=0.0, grad_tolerance=1e-9, learning_rate=2.0
    )
    assert abs(float(res.x[0, 0]) - 2.0) < 1e-6 and res.reasons == ["grad_tolerance"]
    with pytest.raises(ValueError, match="non-finite"):
        minimise_batched(evaluate, np.array([[5.0]]), iterations=5, tolerance=0.0)


def test_relative_tolerance_uses_the_offset_objective():
    """|l_k - l_(k-w)| <= w tol max(1, |l + offset|): a large offset makes the same run stop earlier."""
    evaluate, _, _ = quadratics(2, 5, seed=3)
    x0 = np.full((2, 5), 3.0)
    base = minimise_batched(evaluate, x0, iterations=200, tolerance=1e-6)
    early = minimise_batched(evaluate, x0, iterations=200, tolerance=1e-6, offset=np.array([0.0, 1e6]))
    assert base.reasons == early.reasons == ["tolerance"] * 2
    assert early.iterations[0] == base.iterations[0] and early.iterations[1] < base.iterations[1]
    np.testing.assert_allclose(early.x[0], base.x[0], rtol=1e-12, atol=1e-12)
