"""OSQP adapter (osqp 1.x API: ``osqp.OSQP().setup/update/warm_start/solve``)."""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np
import osqp
import scipy.sparse as sp

from gpmpc.errors import ConfigError, SolverError
from gpmpc.ocp import qp as _qp

#: Adapter defaults; every key can be overridden through ``settings``. ``adaptive_rho_interval`` is
#: fixed (OSQP's 0 = "derive from setup time" makes iteration counts depend on machine load).
DEFAULT_OSQP_SETTINGS: dict = {
    "eps_abs": 1e-5,
    "eps_rel": 1e-5,
    "max_iter": 4000,
    "polishing": False,
    "warm_starting": True,
    "adaptive_rho": True,
    "adaptive_rho_interval": 25,
    "check_termination": 5,
    "verbose": False,
}

# Old (0.6.x) names accepted and translated to the 1.x names without a deprecation warning.
_RENAMED = {"polish": "polishing", "warm_start": "warm_starting"}

_STATUS = {
    1: _qp.SOLVED,
    2: _qp.SOLVED_INACCURATE,
    3: _qp.PRIMAL_INFEASIBLE,
    4: _qp.PRIMAL_INFEASIBLE_INACCURATE,
    5: _qp.DUAL_INFEASIBLE,
    6: _qp.DUAL_INFEASIBLE_INACCURATE,
    7: _qp.MAX_ITER_REACHED,
    8: _qp.TIME_LIMIT_REACHED,
    9: _qp.NON_CONVEX,
    10: _qp.INTERRUPTED,
    11: _qp.UNSOLVED,
}


#: OSQP's own validity rules of its numeric settings (osqp 1.x ``validate_settings``): key -> (lowest, open?, highest)
_RANGES = {
    "max_iter": (0, True, None),
    "eps_abs": (0.0, False, None),
    "eps_rel": (0.0, False, None),
    "eps_prim_inf": (0.0, False, None),
    "eps_dual_inf": (0.0, False, None),
    "rho": (0.0, True, None),
    "sigma": (0.0, True, None),
    "alpha": (0.0, True, 2.0),
    "delta": (0.0, True, None),
    "scaling": (0, False, None),
    "adaptive_rho_interval": (0, False, None),
    "check_termination": (0, False, None),
    "polish_refine_iter": (0, False, None),
    "time_limit": (0.0, False, None),
}


def _check_range(name: str, key: str, value) -> None:
    low, open_low, high = _RANGES[key]
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if not number or (value <= low if open_low else value < low) or (high is not None and value >= high):
        where = f"{'>' if open_low else '>='} {low}" + (f" and < {high}" if high is not None else "")
        raise ConfigError(name, f"must be a number {where} (OSQP refuses it otherwise), got {value!r}",
                          f"e.g. {name}={DEFAULT_OSQP_SETTINGS.get(key, 1)}")  # fmt: skip


def osqp_settings(settings: Mapping | None, field: str = "qp") -> dict:
    """Merge ``settings`` into :data:`DEFAULT_OSQP_SETTINGS`; unknown keys and values OSQP would refuse (its
    ranges, and eps_abs = eps_rel = 0) raise ConfigError naming them."""
    known = {k for k in osqp.OSQP().ext.OSQPSettings.__dict__ if not k.startswith("_")}
    out = dict(DEFAULT_OSQP_SETTINGS)
    for key, value in dict(settings or {}).items():
        key = _RENAMED.get(str(key), str(key))
        if key not in known:
            raise ConfigError(f"{field}.{key}", "not an OSQP setting", f"use one of {sorted(known | set(_RENAMED))}")
        if key in _RANGES:
            _check_range(f"{field}.{key}", key, value)
        out[key] = value
    if out["eps_abs"] == 0 and out["eps_rel"] == 0:
        raise ConfigError(f"{field}.eps_abs", "eps_abs and eps_rel are both 0: OSQP could never stop", "e.g. 1e-5")
    return out


class OSQPBackend(_qp.QPBackend):
    """OSQP behind the :class:`~gpmpc.ocp.qp.QPBackend` interface.

    ``settings``: OSQP solver settings (eps_abs, eps_rel, max_iter, polishing/polish, warm_starting,
    adaptive_rho, check_termination, verbose, ...), merged into :data:`DEFAULT_OSQP_SETTINGS`.

    The problem is set up through the public ``osqp.OSQP`` object. In the hot path (update /
    warm_start / solve) the adapter calls the compiled solver object that ``osqp.OSQP`` wraps (same
    calls, without the wrapper's per-call bookkeeping for derivatives, ~40 us per step); it falls
    back to the public methods when that object is not available.
    """

    name = "osqp"

    def __init__(self, settings: Mapping | None = None) -> None:
        self.settings = osqp_settings(settings)
        self._solver: osqp.OSQP | None = None
        self._ext = None
        self._inf = 1e30
        self._l = np.empty(0)
        self._u = np.empty(0)

    def setup(self, P: sp.csc_matrix, q: np.ndarray, A: sp.csc_matrix, l: np.ndarray, u: np.ndarray) -> float:
        t0 = time.perf_counter()
        self._solver = osqp.OSQP()
        try:
            self._solver.setup(
                sp.csc_matrix(P),
                np.asarray(q, float),
                sp.csc_matrix(A),
                np.asarray(l, float),
                np.asarray(u, float),
                **self.settings,
            )
        except (ValueError, osqp.OSQPException) as exc:  # pragma: no cover - malformed data only
            raise SolverError("osqp", f"setup failed: {exc}", "check the QP dimensions and that P is PSD") from exc
        ext = getattr(self._solver, "_solver", None)
        needed = ("update_data_vec", "update_data_mat", "warm_start", "solve", "solution", "info")
        self._ext = ext if ext is not None and all(hasattr(ext, a) for a in needed) else None
        self._inf = float(self._solver.constant("OSQP_INFTY"))
        self._l = np.empty(A.shape[0])
        self._u = np.empty(A.shape[0])
        return (time.perf_counter() - t0) * 1e3

    def update(self, *, q=None, l=None, u=None, Px=None, Ax=None) -> float:
        t0 = time.perf_counter()
        if self._ext is None:
            kwargs = {k: v for k, v in (("q", q), ("l", l), ("u", u), ("Px", Px), ("Ax", Ax)) if v is not None}
            self._solver.update(**kwargs)
            return (time.perf_counter() - t0) * 1e3
        if l is not None:
            l = np.maximum(l, -self._inf, out=self._l)
        if u is not None:
            u = np.minimum(u, self._inf, out=self._u)
        if q is not None or l is not None or u is not None:
            code = self._ext.update_data_vec(q, l, u)
            if code:
                raise SolverError("osqp", f"vector update failed (code {code})", "check that l <= u")
        if Px is not None or Ax is not None:
            code = self._ext.update_data_mat(Px, None, Ax, None)
            if code:
                raise SolverError("osqp", f"matrix update failed (code {code})", "keep the sparsity of setup()")
        return (time.perf_counter() - t0) * 1e3

    def warm_start(self, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        if self._ext is None:
            self._solver.warm_start(x=x, y=y)
        else:
            self._ext.warm_start(x, y)

    def solve(self) -> _qp.QPResult:
        t0 = time.perf_counter()
        if self._ext is None:
            res = self._solver.solve(raise_error=False)
            x, y, info = np.array(res.x, dtype=float), np.array(res.y, dtype=float), res.info
        else:
            self._ext.solve()
            sol, info = self._ext.solution, self._ext.info
            x, y = sol.x, sol.y  # fresh arrays owned by the caller
        wall = (time.perf_counter() - t0) * 1e3
        status = _STATUS.get(int(info.status_val), _qp.UNSOLVED)
        return _qp.QPResult(
            x=x,
            y=y,
            status=status,
            status_raw=int(info.status_val),
            iterations=int(info.iter),
            solve_ms=float(info.solve_time) * 1e3,
            setup_ms=float(info.setup_time) * 1e3,
            update_ms=float(info.update_time) * 1e3,
            wall_ms=wall,
            obj=float(info.obj_val) if status in (_qp.SOLVED, _qp.SOLVED_INACCURATE) else float("nan"),
        )
