"""L-BFGS for P independent problems at once (one per GP output), evaluated together.

The P outputs of our GPs have independent objectives f_p(theta_p). One L-BFGS on the sum f = sum_p f_p couples
them: one line-search step length, one curvature memory mixing all outputs, one stopping rule dominated by the
outputs with the largest |f_p|. Here every problem p keeps its own

* curvature memory: the last m pairs (s_i, y_i), used in the compact form of Byrd, Nocedal & Schnabel (1994)
  (:class:`CurvatureMemory`), so the search direction is a few batched GEMMs and two triangular solves;
* backtracking line search: Armijo sufficient decrease from the step 1 (the first step of a fresh memory:
  ``learning_rate * min(1, 1 / ||g||_1)``, as torch's L-BFGS), shrunk by safeguarded quadratic interpolation;
  a pair enters the memory only when s^T y > 0, so the inverse-Hessian estimate stays positive definite;
* stopping rule: the mean change of its loss per iteration over the last w iterations,
  |l_k - l_(k-w)| <= w * tolerance * max(1, |l_k + offset|), or its largest gradient entry <= grad_tolerance,
  or the iteration cap. A problem that stops leaves the batch; the others go on.

Each trial point of all problems still searching is evaluated in ONE call of ``evaluate(rows, x)``, so the work
stays batched while each problem takes its own steps.
"""

from __future__ import annotations

import collections
from collections.abc import Callable
from dataclasses import dataclass

import torch

#: (rows (k,) long, x (k, n)) -> loss (k,), gradient d loss / d x (k, n), aux (k, ...) or None: whatever the caller
#: wants kept for the accepted points (e.g. the predictive mean, for logging). A non-finite loss rejects the trial.
BatchedEvaluate = Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]]
#: (iteration, x (P, n), loss (P,), aux (P, ...) or None, last call) -> None; at iteration 0 and after every iteration.
OnStep = Callable[[int, torch.Tensor, torch.Tensor, torch.Tensor | None, bool], None]

ARMIJO_C1 = 1e-4  # sufficient-decrease constant
SHRINK_MIN, SHRINK_MAX = 0.1, 0.5  # bounds of the backtracking factor per failed trial


def _take(a: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
    """a[rows]; a itself (no copy) when ``rows`` (sorted, unique) are all of a's rows."""
    return a if rows.numel() == a.shape[0] else a[rows]


class CurvatureMemory:
    """The last m curvature pairs (s_i, y_i) of each of P problems, in a ring buffer per problem.

    Inverse-Hessian product in the compact form (Byrd, Nocedal & Schnabel 1994, eq. 3.1 with H_0 = gamma I), with
    the pairs in chronological order:
        H v = gamma v + S R^-T ((D + gamma Y^T Y) t - gamma Y^T v) - gamma Y t,   t = R^-1 S^T v,
    R = upper triangle of S^T Y (unit diagonal on unused slots), D = diag(S^T Y), gamma = s^T y / y^T y of the
    newest pair. S^T Y and Y^T Y are kept up to date (one row and column per new pair); only these m x m matrices and
    the m-vectors S^T v, Y^T v are put into chronological order, never the (m, n) pair arrays.
    """

    def __init__(self, P: int, n: int, m: int, dtype: torch.dtype, device: torch.device | str) -> None:
        self.m = m
        self.S = torch.zeros(P, m, n, dtype=dtype, device=device)
        self.Y = torch.zeros(P, m, n, dtype=dtype, device=device)
        self.SY = torch.zeros(P, m, m, dtype=dtype, device=device)  # s_i^T y_j, ring positions
        self.YY = torch.zeros(P, m, m, dtype=dtype, device=device)
        self.count = torch.zeros(P, dtype=torch.long, device=device)
        self.head = torch.zeros(P, dtype=torch.long, device=device)  # ring position of the next pair

    def push(self, rows: torch.Tensor, s: torch.Tensor, y: torch.Tensor) -> None:
        """Add the pair (s, y) (k, n) to the memories of ``rows`` (overwriting their oldest pair when full)."""
        if rows.numel() == 0:
            return
        h = self.head[rows]
        self.S[rows, h], self.Y[rows, h] = s, y
        S, Y = _take(self.S, rows), _take(self.Y, rows)
        sy_row = (Y @ s[:, :, None])[..., 0]  # s_new^T y_j
        sy_col = (S @ y[:, :, None])[..., 0]  # s_i^T y_new
        yy = (Y @ y[:, :, None])[..., 0]
        self.SY[rows, h], self.SY[rows, :, h] = sy_row, sy_col
        self.YY[rows, h], self.YY[rows, :, h] = yy, yy
        self.head[rows] = (h + 1) % self.m
        self.count[rows] = (self.count[rows] + 1).clamp_max(self.m)

    def clear(self, rows: torch.Tensor) -> None:
        """Forget every pair of ``rows`` (the next direction is the steepest descent)."""
        for a in (self.S, self.Y, self.SY, self.YY):
            a[rows] = 0.0
        self.count[rows] = 0
        self.head[rows] = 0

    def apply(self, rows: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """H v (k, n) for the problems ``rows`` and vectors v (k, n); H = I for an empty memory."""
        m = self.m
        S, Y, count = _take(self.S, rows), _take(self.Y, rows), self.count[rows]
        order = (self.head[rows][:, None] + torch.arange(m, device=v.device)[None, :]) % m  # oldest .. newest
        SY = self.SY[rows].gather(1, order[:, :, None].expand(-1, -1, m)).gather(2, order[:, None, :].expand(-1, m, -1))
        YY = self.YY[rows].gather(1, order[:, :, None].expand(-1, -1, m)).gather(2, order[:, None, :].expand(-1, m, -1))
        used = torch.arange(m, device=v.device)[None, :] >= (m - count)[:, None]  # (k, m), chronological
        diag = torch.diagonal(SY, dim1=-2, dim2=-1)
        sy, yy = diag[:, -1], YY[:, -1, -1]
        gamma = torch.where(count > 0, sy / torch.where(count > 0, yy, 1.0), 1.0)
        R = torch.triu(SY) + torch.diag_embed((~used).to(v.dtype))
        a = (S @ v[:, :, None]).gather(1, order[:, :, None])  # S^T v, Y^T v (k, m, 1), chronological
        b = (Y @ v[:, :, None]).gather(1, order[:, :, None])
        t = torch.linalg.solve_triangular(R, a, upper=True)
        rhs = (diag * used)[:, :, None] * t + gamma[:, None, None] * (YY @ t - b)
        u = torch.linalg.solve_triangular(R.transpose(-1, -2), rhs, upper=False)
        coef = torch.empty_like(u).scatter_(1, order[:, :, None], u)  # back to ring positions
        tr = torch.empty_like(t).scatter_(1, order[:, :, None], t)
        s_part = (S.transpose(-1, -2) @ coef)[..., 0]
        y_part = (Y.transpose(-1, -2) @ tr)[..., 0]
        return gamma[:, None] * (v - y_part) + s_part


@dataclass
class BatchedResult:
    """Outcome per problem: x (P, n), loss (P,), iterations (P,) run, reasons (P; "tolerance" | "grad_tolerance" |
    "iterations", as :data:`gpmpc.gp.optimise.STOP_REASONS`) and the number of
    batched ``evaluate`` calls (all problems together)."""

    x: torch.Tensor
    loss: torch.Tensor
    iterations: list[int]
    reasons: list[str]
    evaluations: int


def _backtrack_factor(alpha: torch.Tensor, f0: torch.Tensor, f1: torch.Tensor, slope: torch.Tensor) -> torch.Tensor:
    """Next step / current step for failed Armijo trials: minimiser of the quadratic through f(0), f'(0) and
    f(alpha), kept in [SHRINK_MIN, SHRINK_MAX] (SHRINK_MIN for a non-finite trial value)."""
    curv = f1 - f0 - slope * alpha
    q = -slope * alpha / (2.0 * torch.where(curv > 0, curv, 1.0))
    q = torch.where((curv > 0) & torch.isfinite(f1), q, SHRINK_MIN)
    return q.clamp(SHRINK_MIN, SHRINK_MAX)


def minimise_batched(
    evaluate: BatchedEvaluate,
    x0: torch.Tensor,
    *,
    iterations: int,
    tolerance: float,
    tolerance_window: int = 1,
    grad_tolerance: float = 0.0,
    history_size: int = 20,
    learning_rate: float = 1.0,
    max_line_search: int = 25,
    offset: torch.Tensor | None = None,
    on_step: OnStep | None = None,
    only: torch.Tensor | None = None,
) -> BatchedResult:
    """Minimise P independent losses l_p(x_p) from x0 (P, n); see the module docstring for the rules.

    ``only`` (P,) bool: minimise only these problems; the others keep x0 (0 iterations, reason "not run").

    ``offset`` (P,): added to the loss in the relative tolerance (the loss is a per-sample objective in standardised
    units; loss + offset is the per-sample objective in original units). Raises ValueError when the loss at x0 is
    not finite (the caller names the model).
    """
    P, n = x0.shape
    dev = x0.device
    x = x0.detach().clone()
    offset = torch.zeros(P, dtype=x.dtype, device=dev) if offset is None else offset.to(x)
    loss, g, aux = evaluate(torch.arange(P, device=dev), x)
    calls = 1
    if not bool(torch.isfinite(loss).all()):
        raise ValueError(f"non-finite initial loss {loss.tolist()}")
    memory = CurvatureMemory(P, n, history_size, x.dtype, dev)
    w = max(1, int(tolerance_window))
    recent: collections.deque[torch.Tensor] = collections.deque([loss.clone()], maxlen=w + 1)
    active = torch.ones(P, dtype=torch.bool, device=dev) if only is None else only.to(dev, torch.bool).clone()
    restarted = torch.zeros(P, dtype=torch.bool, device=dev)
    iters, reasons = [0] * P, ["iterations" if bool(a) else "not run" for a in active]

    def stop(mask: torch.Tensor, reason: str) -> None:
        for p in torch.nonzero(mask & active).flatten().tolist():
            reasons[p] = reason
        active.logical_and_(~mask)

    if grad_tolerance > 0:
        stop(g.abs().amax(-1) <= grad_tolerance, "grad_tolerance")
    if on_step is not None:
        on_step(0, x, loss, aux, not bool(active.any()))
    for it in range(1, iterations + 1):
        rows = torch.nonzero(active).flatten()
        if rows.numel() == 0:
            break
        g_r = g[rows]
        d = -memory.apply(rows, g_r)
        slope = (g_r * d).sum(-1)
        uphill = ~(slope < 0)  # not a descent direction (or NaN): forget the memory, go along -g
        if bool(uphill.any()):
            memory.clear(rows[uphill])
            d[uphill] = -g_r[uphill]
            slope = (g_r * d).sum(-1)
        fresh = memory.count[rows] == 0
        alpha = torch.where(
            fresh, learning_rate * torch.clamp(1.0 / g_r.abs().sum(-1), max=1.0), torch.full_like(slope, learning_rate)
        )
        accepted = torch.zeros(rows.numel(), dtype=torch.bool, device=dev)
        new_loss, new_g = loss[rows].clone(), g_r.clone()
        pending = torch.arange(rows.numel(), device=dev)
        for _ in range(max_line_search):
            lt, gt, at = evaluate(rows[pending], x[rows[pending]] + alpha[pending, None] * d[pending])
            calls += 1
            f0, sl = loss[rows[pending]], slope[pending]
            ok = torch.isfinite(lt) & (lt <= f0 + ARMIJO_C1 * alpha[pending] * sl)
            done = pending[ok]
            accepted[done], new_loss[done], new_g[done] = True, lt[ok], gt[ok]
            if aux is not None:
                aux[rows[done]] = at[ok]
            alpha[pending[~ok]] *= _backtrack_factor(alpha[pending[~ok]], f0[~ok], lt[~ok], sl[~ok])
            pending = pending[~ok]
            if pending.numel() == 0:
                break
        moved = rows[accepted]
        s = alpha[accepted, None] * d[accepted]
        y = new_g[accepted] - g_r[accepted]
        curved = (s * y).sum(-1) > 0
        memory.push(moved[curved], s[curved], y[curved])
        x[moved] = x[moved] + s
        loss[moved], g[moved] = new_loss[accepted], new_g[accepted]
        stuck = rows[~accepted]  # no acceptable step: restart from -g once; a second time in a row ends the run
        memory.clear(stuck)
        stalled = torch.zeros(P, dtype=torch.bool, device=dev)
        stalled[stuck] = True
        for p in rows.tolist():
            iters[p] = it
        recent.append(loss.clone())
        stop(stalled & restarted, "tolerance")
        restarted = stalled
        if len(recent) == w + 1:
            change = (recent[-1] - recent[0]).abs()
            stop(change <= w * tolerance * torch.clamp((loss + offset).abs(), min=1.0), "tolerance")
        if grad_tolerance > 0:
            stop(g.abs().amax(-1) <= grad_tolerance, "grad_tolerance")
        if on_step is not None:
            on_step(it, x, loss, aux, not bool(active.any()) or it == iterations)
    return BatchedResult(x=x, loss=loss, iterations=iters, reasons=reasons, evaluations=calls)
