"""Reference solutions of the RTI OCP: SQP iterated to convergence (RTI steps without shift) and IPOPT on the same
NLP (:func:`gpmpc.ocp.reference.reference_nlp`). Called through :meth:`gpmpc.ocp.rti.RTISolver.solve_sqp` and
:meth:`~gpmpc.ocp.rti.RTISolver.solve_ipopt`.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from gpmpc.control.base import StepResult
from gpmpc.errors import SolverError
from gpmpc.ocp.reference import reference_nlp
from gpmpc.ocp.rti_results import SQPResult

if TYPE_CHECKING:  # the iteration module imports this one
    from gpmpc.ocp.rti import RTISolver


def solve_sqp(
    rti: RTISolver,
    x0: np.ndarray,
    ref: np.ndarray,
    max_iter: int = 50,
    tol: float = 1e-9,
    params: np.ndarray | None = None,
) -> SQPResult:
    """Full SQP: RTI steps without shift until max|z_k+1 - z_k| < tol or max_iter (the "sqp" mode)."""
    if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 1:
        raise SolverError("sqp", f"max_iter must be an integer >= 1, got {max_iter!r}", "pass max_iter >= 1")
    if not (isinstance(tol, int | float | np.floating) and np.isfinite(tol) and tol > 0):
        raise SolverError("sqp", f"tol must be a positive number, got {tol!r}", "e.g. tol=1e-9")
    step_norm = np.inf
    res = None
    if params is not None:
        rti.set_params(params)
    for k in range(int(max_iter)):
        z_old = rti._z.copy()
        rti.prepare(ref, shift=False)
        res = rti.feedback(x0)
        if res.failed:
            return SQPResult(res, k + 1, False, step_norm)
        step_norm = float(np.max(np.abs(rti._z - z_old)))
        if step_norm < tol:
            return SQPResult(res, k + 1, True, step_norm)
    return SQPResult(res, int(max_iter), False, step_norm)


def solve_ipopt(rti: RTISolver, x0: np.ndarray, ref: np.ndarray, params: np.ndarray | None = None) -> StepResult:
    """IPOPT on the OCP with the margins fixed at the current linearisation's values, from the current plan; the RTI
    state is unchanged (params are stored). ``t_feedback_ms`` is the IPOPT wall time."""
    t0 = time.perf_counter()
    x0 = rti._check_x0(x0)
    ref = np.asarray(ref, dtype=float)
    if ref.shape != (rti.N + 1, rti.nx):
        raise SolverError("ipopt", f"reference has shape {ref.shape}", "pass (N+1, nx)")
    if params is not None:
        rti.set_params(params)
    if rti._ipopt is None:
        rti._ipopt = reference_nlp(rti.ocp, rti._nS, rti._nSh, rti.ipopt_options)
    solver = rti._ipopt
    N, nx, nX = rti.N, rti.nx, rti._nX
    lbx = np.empty(rti._n)
    ubx = np.empty(rti._n)
    lo, hi = shrunk_bounds(rti._xmin, rti._xmax, rti._margins[1:])
    lbx[:nx] = ubx[:nx] = x0
    nU, nS = rti._nU, rti._nS
    nh, nSh = rti.nh, rti._nSh
    ng = N * nx + 2 * nS + N * nh + nSh
    lbg, ubg = np.zeros(ng), np.zeros(ng)
    if nS:  # soft bounds as constraints x + s >= lo, x - s <= hi, s >= 0
        lbx[nx:nX], ubx[nx:nX] = -np.inf, np.inf
        lbg[N * nx :], ubg[N * nx :] = (
            np.concatenate([lo.ravel(), np.full(nS, -np.inf)]),
            np.concatenate([np.full(nS, np.inf), hi.ravel()]),
        )
        lbx[nX + nU : nX + nU + nS], ubx[nX + nU : nX + nU + nS] = 0.0, np.inf
    else:
        lbx[nx:nX], ubx[nx:nX] = lo.ravel(), hi.ravel()
    if nh:  # path constraints h_lo <= h <= h_hi, soft: h + s >= lo, h - s <= hi, s >= 0
        r = N * nx + 2 * nS
        hlo, hhi = np.tile(rti.ocp.h_min, N), np.tile(rti.ocp.h_max, N)
        if nSh:
            lbg[r:], ubg[r:] = np.concatenate([hlo, np.full(nSh, -np.inf)]), np.concatenate([np.full(nSh, np.inf), hhi])
            lbx[rti._n - nSh :], ubx[rti._n - nSh :] = 0.0, np.inf
        else:
            lbg[r:], ubg[r:] = hlo, hhi
    lbx[nX : nX + nU] = np.tile(rti.ocp.u_min, N)
    ubx[nX : nX + nU] = np.tile(rti.ocp.u_max, N)
    par = np.concatenate([ref.ravel(), rti._params.ravel()])
    sol = solver(x0=rti._z, p=par, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    z = np.asarray(sol["x"]).ravel()
    x_plan = z[:nX].reshape(N + 1, nx)
    u_plan = z[nX : nX + nU].reshape(N, rti.nu)
    return StepResult(
        u=u_plan[0].copy(),
        x_plan=x_plan,
        u_plan=u_plan,
        status=str(stats["return_status"]),
        failed=not bool(stats["success"]),
        qp_iter=int(stats.get("iter_count", -1)),
        t_prep_ms=0.0,
        t_feedback_ms=(time.perf_counter() - t0) * 1e3,
        margins=rti._margins.copy() if rti.ocp.margin_fn is not None else None,
    )


def shrunk_bounds(xmin: np.ndarray, xmax: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x box [xmin, xmax] of stages 1..N shrunk by margins m (N, nx); midpoint where lo > hi."""
    lo = xmin + m
    hi = xmax - m
    bad = lo > hi
    if bad.any():
        mid = 0.5 * (xmin + xmax)
        lo[bad] = hi[bad] = mid[bad]
    return lo, hi
