"""L-BFGS for P independent problems at once (one per GP output), evaluated together.

The P outputs of our GPs have independent objectives f_p(theta_p). One L-BFGS on the sum f = sum_p f_p couples
them: one line-search step length, one curvature memory mixing all outputs, one stopping rule dominated by the
outputs with the largest |f_p|. Here every problem p keeps its own

* curvature memory: the last m pairs (s_i, y_i), used in the compact form of Byrd, Nocedal & Schnabel (1994)
  (:class:`CurvatureMemory`), so the search direction is two matrix-vector products with the pair arrays and two
  triangular solves per problem;
* backtracking line search: Armijo sufficient decrease from the step 1 (the first step of a fresh memory:
  ``learning_rate * min(1, 1 / ||g||_1)``, as torch's L-BFGS), shrunk by safeguarded quadratic interpolation;
  a pair enters the memory only when s^T y > 0, so the inverse-Hessian estimate stays positive definite;
* stopping rule: the mean change of its loss per iteration over the last w iterations,
  |l_k - l_(k-w)| <= w * tolerance * max(1, |l_k + offset|), or its largest gradient entry <= grad_tolerance,
  or the iteration cap. A problem that stops leaves the batch; the others go on.

Each trial point of all problems still searching is evaluated in ONE call of ``evaluate(rows, x)``, so the work
stays batched while each problem takes its own steps.

The bookkeeping is numpy (float64): its arrays are small ((P, m, n) with n a few hundred), where every operation
costs its dispatch. Measured on the 2-core machine (AMD EPYC, torch 2.13 with MKL): the batched matrix-vector
product S v of (3, 50, 380) took 85 us in torch and 8.7 us in numpy, and one L-BFGS iteration's bookkeeping about
2.5 ms in torch -- as much as the VFE bound's backward pass on 2700 samples.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dtrtrs

#: (rows (k,) int, x (k, n)) -> loss (k,), gradient d loss / d x (k, n), aux (k, ...) or None: whatever the caller
#: wants kept for the accepted points (e.g. the predictive mean, for logging). A non-finite loss rejects the trial.
#: All numpy float64.
BatchedEvaluate = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray | None]]
#: (iteration, x (P, n), loss (P,), aux (P, ...) or None, last call) -> None; at iteration 0 and after every iteration.
OnStep = Callable[[int, np.ndarray, np.ndarray, np.ndarray | None, bool], None]

ARMIJO_C1 = 1e-4  # sufficient-decrease constant
SHRINK_MIN, SHRINK_MAX = 0.1, 0.5  # bounds of the backtracking factor per failed trial


class CurvatureMemory:
    """The last m curvature pairs (s_i, y_i) of each of P problems, in a ring buffer per problem.

    Inverse-Hessian product in the compact form (Byrd, Nocedal & Schnabel 1994, eq. 3.1 with H_0 = gamma I), with
    the pairs in chronological order:
        H v = gamma v + S R^-T ((D + gamma Y^T Y) t - gamma Y^T v) - gamma Y t,   t = R^-1 S^T v,
    R = upper triangle of S^T Y, D = diag(S^T Y), gamma = s^T y / y^T y of the newest pair, over the pairs stored.
    S^T Y and Y^T Y are kept up to date (one row and column per new pair); only these m x m matrices and the
    m-vectors S^T v, Y^T v are put into chronological order, never the (m, n) pair arrays.
    """

    def __init__(self, P: int, n: int, m: int) -> None:
        self.m = m
        self.S = np.zeros((P, m, n))
        self.Y = np.zeros((P, m, n))
        self.SY = np.zeros((P, m, m))  # s_i^T y_j, ring positions
        self.YY = np.zeros((P, m, m))
        self.count = np.zeros(P, dtype=np.int64)
        self.head = np.zeros(P, dtype=np.int64)  # ring position of the next pair
        self._ring = np.arange(2 * m) % m  # ring slots of the pairs oldest .. newest: a slice of it

    def push(self, rows: np.ndarray, s: np.ndarray, y: np.ndarray) -> None:
        """Add the pair (s, y) (k, n) to the memories of ``rows`` (overwriting their oldest pair when full)."""
        if rows.size == 0:
            return
        if rows.size == 1 == self.S.shape[0]:  # one problem (gpmpc.gp.lbfgs_one): the same products, no masks
            self._push_only(s, y)
            return
        h = self.head[rows]
        self.S[rows, h], self.Y[rows, h] = s, y
        s_all, y_all = self._spread(rows, s), self._spread(rows, y)
        sy_row = (self.Y @ s_all[:, :, None])[rows, :, 0]  # s_new^T y_j
        sy_col = (self.S @ y_all[:, :, None])[rows, :, 0]  # s_i^T y_new
        yy = (self.Y @ y_all[:, :, None])[rows, :, 0]
        self.SY[rows, h], self.SY[rows, :, h] = sy_row, sy_col
        self.YY[rows, h], self.YY[rows, :, h] = yy, yy
        self.head[rows] = (h + 1) % self.m
        self.count[rows] = np.minimum(self.count[rows] + 1, self.m)

    def _push_only(self, s: np.ndarray, y: np.ndarray) -> None:
        """push() of the memory of one problem (P = 1): the same batched products on the (1, m, n) arrays, with
        integer instead of fancy indices (measured: the general path with slices where it can cost one
        minimise_one iteration 181-185 us against 152-165 us, n 380, history 50)."""
        h = int(self.head[0])
        self.S[0, h], self.Y[0, h] = s[0], y[0]
        sy_row = (self.Y @ s[:, :, None])[0, :, 0]  # s_new^T y_j
        sy_col = (self.S @ y[:, :, None])[0, :, 0]  # s_i^T y_new
        yy = (self.Y @ y[:, :, None])[0, :, 0]
        self.SY[0, h], self.SY[0, :, h] = sy_row, sy_col
        self.YY[0, h], self.YY[0, :, h] = yy, yy
        self.head[0] = (h + 1) % self.m
        self.count[0] = min(int(self.count[0]) + 1, self.m)

    def _spread(self, rows: np.ndarray, v: np.ndarray) -> np.ndarray:
        """v (k, n) placed at ``rows`` of a (P, n) array of zeros: products with all P memories at once cost less
        than copying the (k, m, n) pair arrays of a subset of the problems."""
        if rows.size == self.S.shape[0]:
            return v
        out = np.zeros((self.S.shape[0], v.shape[1]))
        out[rows] = v
        return out

    def clear(self, rows: np.ndarray) -> None:
        """Forget every pair of ``rows`` (the next direction is the steepest descent)."""
        for a in (self.S, self.Y, self.SY, self.YY):
            a[rows] = 0.0
        self.count[rows] = 0
        self.head[rows] = 0

    def apply(self, rows: np.ndarray, v: np.ndarray) -> np.ndarray:
        """H v (k, n) for the problems ``rows`` and vectors v (k, n); H = I for an empty memory."""
        out = np.empty_like(v)
        for i, p in enumerate(rows):
            out[i] = self._apply_one(int(p), v[i])
        return out

    def _apply_one(self, p: int, v: np.ndarray) -> np.ndarray:
        """H v (n,) of problem p: the products with its (m, n) pair arrays in ring order, the m x m algebra over the
        used pairs in chronological order (one problem at a time: a run of one problem then rounds as a batch
        member does, and LAPACK's triangular solves cost a tenth of a batched LU here)."""
        count = int(self.count[p])
        if count == 0:
            return v.copy()
        head = int(self.head[p])
        used = self._ring[head + self.m - count : head + self.m]  # ring slots, oldest .. newest
        a, b = self.S[p] @ v, self.Y[p] @ v  # S^T v, Y^T v at ring positions
        SY, YY = self.SY[p].take(used, 0).take(used, 1), self.YY[p].take(used, 0).take(used, 1)
        gamma = SY[-1, -1] / YY[-1, -1]
        t, _ = dtrtrs(SY, a[used])  # R t = S^T v, R = upper triangle of S^T Y (LAPACK reads only that)
        u, _ = dtrtrs(SY, np.diagonal(SY) * t + gamma * (YY @ t - b[used]), trans=1)  # R^T u = ...
        coef, tr = np.zeros(self.m), np.zeros(self.m)
        coef[used], tr[used] = u, t
        return gamma * (v - tr @ self.Y[p]) + coef @ self.S[p]


@dataclass
class BatchedResult:
    """Outcome per problem: x (P, n), loss (P,), iterations (P,) run, reasons (P; "tolerance" | "grad_tolerance" |
    "iterations", as :data:`gpmpc.gp.optimise.STOP_REASONS`) and the number of
    batched ``evaluate`` calls (all problems together)."""

    x: np.ndarray
    loss: np.ndarray
    iterations: list[int]
    reasons: list[str]
    evaluations: int


def backtrack_factor(alpha: float, f0: float, f1: float, slope: float) -> float:
    """Next step / current step for a failed Armijo trial: minimiser of the quadratic through f(0), f'(0) and
    f(alpha), kept in [SHRINK_MIN, SHRINK_MAX] (SHRINK_MIN for a non-finite trial value)."""
    curv = f1 - f0 - slope * alpha
    if not (curv > 0 and math.isfinite(f1)):
        return SHRINK_MIN
    return min(max(-slope * alpha / (2.0 * curv), SHRINK_MIN), SHRINK_MAX)


def _backtrack_factor(alpha: np.ndarray, f0: np.ndarray, f1: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """:func:`backtrack_factor` of every failed trial (arrays; few per run, so a loop)."""
    trials = zip(alpha.tolist(), f0.tolist(), f1.tolist(), slope.tolist(), strict=True)
    return np.array([backtrack_factor(*t) for t in trials])


def _iteration(
    evaluate: BatchedEvaluate,
    rows: np.ndarray,
    x: np.ndarray,
    loss: np.ndarray,
    g: np.ndarray,
    aux: np.ndarray | None,
    memory: CurvatureMemory,
    learning_rate: float,
    max_line_search: int,
    stalled: list,
) -> int:
    """One iteration of the problems ``rows``: direction, backtracking line search, memory update; x, loss, g, aux
    updated in place for the problems that moved. Appends the rows without an acceptable step to ``stalled``
    (nothing when all moved). Returns the evaluate calls made."""
    whole = rows.size == x.shape[0]
    g_r = g.copy() if whole else g[rows]
    d = -memory.apply(rows, g_r)
    slope = (g_r * d).sum(-1)
    uphill = ~(slope < 0)  # not a descent direction (or NaN): forget the memory, go along -g
    if uphill.any():
        memory.clear(rows[uphill])
        d[uphill] = -g_r[uphill]
        slope = (g_r * d).sum(-1)
    fresh = memory.count[rows] == 0
    first = learning_rate * np.minimum(1.0 / np.abs(g_r).sum(-1), 1.0)
    alpha = np.where(fresh, first, learning_rate)
    f_start = loss.copy() if whole else loss[rows]
    new_loss, new_g = f_start.copy(), g_r.copy()
    accepted = np.zeros(rows.size, dtype=bool)
    pending = None  # all rows
    calls = 0
    for _ in range(max_line_search):
        if pending is None:
            lt, gt, at = evaluate(rows, (x if whole else x[rows]) + alpha[:, None] * d)
            f0, sl, a0 = f_start, slope, alpha
        else:
            lt, gt, at = evaluate(rows[pending], x[rows[pending]] + alpha[pending, None] * d[pending])
            f0, sl, a0 = f_start[pending], slope[pending], alpha[pending]
        calls += 1
        ok = np.isfinite(lt) & (lt <= f0 + ARMIJO_C1 * a0 * sl)
        if pending is None and ok.all():  # the usual case: every first trial accepted
            accepted[:], new_loss[:], new_g[:] = True, lt, gt
            if aux is not None:
                aux[rows] = at
            break
        idx = np.arange(rows.size) if pending is None else pending
        done = idx[ok]
        accepted[done], new_loss[done], new_g[done] = True, lt[ok], gt[ok]
        if aux is not None:
            aux[rows[done]] = at[ok]
        if ok.all():
            break
        alpha[idx[~ok]] *= _backtrack_factor(a0[~ok], f0[~ok], lt[~ok], sl[~ok])
        pending = idx[~ok]
    if whole and accepted.all():  # the usual case, without the masks (the same values)
        s = alpha[:, None] * d
        y = new_g - g_r
        curved = (s * y).sum(-1) > 0
        if curved.all():
            memory.push(rows, s, y)
        else:
            memory.push(rows[curved], s[curved], y[curved])
        np.add(x, s, out=x)
        loss[:], g[:] = new_loss, new_g
        return calls
    moved = rows[accepted]
    s = alpha[accepted, None] * d[accepted]
    y = new_g[accepted] - g_r[accepted]
    curved = (s * y).sum(-1) > 0
    memory.push(moved[curved], s[curved], y[curved])
    x[moved] = x[moved] + s
    loss[moved], g[moved] = new_loss[accepted], new_g[accepted]
    if not accepted.all():
        stalled.append(rows[~accepted])
    return calls


def minimise_batched(
    evaluate: BatchedEvaluate,
    x0: np.ndarray,
    *,
    iterations: int,
    tolerance: float,
    tolerance_window: int = 1,
    grad_tolerance: float = 0.0,
    history_size: int = 20,
    learning_rate: float = 1.0,
    max_line_search: int = 25,
    offset: np.ndarray | None = None,
    on_step: OnStep | None = None,
    only: np.ndarray | None = None,
) -> BatchedResult:
    """Minimise P independent losses l_p(x_p) from x0 (P, n); see the module docstring for the rules.

    ``only`` (P,) bool: minimise only these problems; the others keep x0 (0 iterations, reason "not run").

    ``offset`` (P,): added to the loss in the relative tolerance (the loss is a per-sample objective in standardised
    units; loss + offset is the per-sample objective in original units). Raises ValueError when the loss at x0 is
    not finite (the caller names the model).
    """
    x = np.array(x0, dtype=np.float64)
    P, n = x.shape
    offset = np.zeros(P) if offset is None else np.asarray(offset, dtype=np.float64)
    loss, g, aux = evaluate(np.arange(P), x)
    calls = 1
    if not np.isfinite(loss).all():
        raise ValueError(f"non-finite initial loss {loss.tolist()}")
    memory = CurvatureMemory(P, n, history_size)
    w = max(1, int(tolerance_window))
    recent: collections.deque[np.ndarray] = collections.deque([loss.copy()], maxlen=w + 1)
    active = np.ones(P, dtype=bool) if only is None else np.array(only, dtype=bool)
    restarted = np.zeros(P, dtype=bool)
    iters, reasons = [0] * P, ["iterations" if a else "not run" for a in active]

    def stop(mask: np.ndarray, reason: str) -> None:
        if not mask.any():
            return
        for p in np.flatnonzero(mask & active):
            reasons[p] = reason
        active[mask] = False

    if grad_tolerance > 0:
        stop(np.abs(g).max(-1) <= grad_tolerance, "grad_tolerance")
    if on_step is not None:
        on_step(0, x, loss, aux, not active.any())
    with np.errstate(divide="ignore", invalid="ignore"):  # 1 / |g| = inf and comparisons with nan are expected
        for it in range(1, iterations + 1):
            rows = np.flatnonzero(active)
            if rows.size == 0:
                break
            stalled: list[np.ndarray] = []
            calls += _iteration(evaluate, rows, x, loss, g, aux, memory, learning_rate, max_line_search, stalled)
            if stalled:  # no acceptable step: restart from -g once; a second time in a row ends the run
                stuck = np.zeros(P, dtype=bool)
                stuck[stalled[0]] = True
                memory.clear(stalled[0])
                stop(stuck & restarted, "tolerance")
                restarted = stuck
            else:
                restarted[:] = False
            for p in rows:
                iters[p] = it
            recent.append(loss.copy())
            if len(recent) == w + 1:
                change = np.abs(recent[-1] - recent[0])
                stop(change <= w * tolerance * np.maximum(np.abs(loss + offset), 1.0), "tolerance")
            if grad_tolerance > 0:
                stop(np.abs(g).max(-1) <= grad_tolerance, "grad_tolerance")
            if on_step is not None:
                on_step(it, x, loss, aux, not active.any() or it == iterations)
    return BatchedResult(x=x, loss=loss, iterations=iters, reasons=reasons, evaluations=calls)
