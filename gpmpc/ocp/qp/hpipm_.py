"""HPIPM adapter through CasADi's conic interface, exploiting the OCP stage structure.

The generic QP (see :mod:`gpmpc.ocp.qp`) is mapped onto HPIPM's OCP form. The variables must be
STAGE-STACKED, z = [x_0, ..., x_N, u_0, ..., u_{N-1}] (the layout of :class:`gpmpc.ocp.rti.RTISolver`),
and the constraint rows must be of two kinds only:

* bound rows: one structural non-zero ``a`` on one variable -> HPIPM box bounds (l/a <= z_j <= u/a);
* dynamics rows: equality rows with a +-1 on exactly one component of the next state x_{i+1} and
  otherwise entries of stage i only -> HPIPM "gap" rows A_i x_i + B_i u_i - x_{i+1} = -c_i.

HPIPM wants the variable order [x_0 u_0 x_1 u_1 ... x_N] and the gap rows of stage i ordered by the
component of x_{i+1}; the adapter permutes data once per update (index maps built at setup) and maps
the solution and the multipliers back (multipliers in the OSQP sign convention: y > 0 at an active
upper bound).
"""

from __future__ import annotations

import time
from collections.abc import Mapping

import casadi as ca
import numpy as np
import scipy.sparse as sp

from gpmpc.errors import ConfigError, SolverError
from gpmpc.ocp import qp as _qp

#: Adapter defaults (keys of CasADi's hpipm plugin: ``inf`` plus the ``hpipm`` dict of HPIPM
#: options); ``N``, ``nx``, ``nu`` are the OCP structure and must be given (RTISolver does).
DEFAULT_HPIPM_SETTINGS: dict = {
    "inf": 1e8,  # the CasADi interface replaces infinite bounds by +-inf (keep it above finite ones)
    "hpipm": {
        "mode": "speed",  # HPIPM preset: speed_abs | speed | balance | robust (speed_abs: faster, less accurate)
        "iter_max": 100,
        "res_g_max": 1e-8,  # stationarity tolerance
        "res_b_max": 1e-8,  # equality (dynamics) tolerance
        "res_d_max": 1e-8,  # inequality tolerance
        "res_m_max": 1e-8,  # complementarity tolerance
        "warm_start": 0,  # interior point: a warm start can stop it early at the old point
        "pred_corr": 1,
    },
}

_STRUCTURE_KEYS = ("N", "nx", "nu")


def hpipm_settings(settings: Mapping | None, field: str = "qp") -> dict:
    """Merge ``settings`` (keys N, nx, nu, inf, hpipm) into :data:`DEFAULT_HPIPM_SETTINGS`."""
    out = {"inf": DEFAULT_HPIPM_SETTINGS["inf"], "hpipm": dict(DEFAULT_HPIPM_SETTINGS["hpipm"])}
    for key, value in dict(settings or {}).items():
        key = str(key)
        if key == "hpipm":
            out["hpipm"].update({str(k): v for k, v in dict(value).items()})
        elif key in ("inf", *_STRUCTURE_KEYS):
            out[key] = value
        else:
            raise ConfigError(
                f"{field}.{key}",
                "not an HPIPM adapter setting",
                "use N, nx, nu, inf or hpipm: {mode: speed, iter_max: 100, res_g_max: 1e-8, ...}",
            )
    return out


def _data_map(M: sp.csc_matrix, rows: np.ndarray, cols: np.ndarray, shape) -> tuple[sp.csc_matrix, np.ndarray]:
    """Rebuild the entries (rows, cols) of M's data array (in data order) as a new CSC matrix;
    return it and the index map new_data = M.data[idx]."""
    ids = np.arange(rows.size, dtype=float) + 1.0
    out = sp.csc_matrix((ids, (rows, cols)), shape=shape)
    out.sort_indices()
    if out.nnz != rows.size:  # pragma: no cover - duplicates cannot happen for valid input
        raise SolverError("hpipm", "duplicate matrix entries", "report this bug")
    idx = out.data.astype(np.int64) - 1
    out.data[:] = 0.0
    return out, idx


class HPIPMBackend(_qp.QPBackend):
    """HPIPM (interior point, Riccati-based, what acados uses) behind the QPBackend interface.

    ``settings``: ``N``, ``nx``, ``nu`` (OCP structure, required), ``inf`` and ``hpipm`` (HPIPM
    options, merged into :data:`DEFAULT_HPIPM_SETTINGS`).
    """

    name = "hpipm"

    def __init__(self, settings: Mapping | None = None) -> None:
        self.settings = hpipm_settings(settings)
        for k in _STRUCTURE_KEYS:
            if k not in self.settings:
                raise ConfigError(
                    f"qp.{k}", "the HPIPM back end needs the OCP structure",
                    "create it through RTISolver (which passes N, nx, nu)",
                )
        self.N, self.nx, self.nu = (int(self.settings[k]) for k in _STRUCTURE_KEYS)
        self._fn: ca.Function | None = None

    # ------------------------------------------------------------------ setup
    def setup(self, P, q, A, l, u) -> float:
        t0 = time.perf_counter()
        N, nx, nu = self.N, self.nx, self.nu
        n = (N + 1) * nx + N * nu
        P = sp.csc_matrix(P)
        A = sp.csc_matrix(A)
        P.sort_indices()
        A.sort_indices()
        if P.shape != (n, n) or A.shape[1] != n:
            raise SolverError(
                "hpipm", f"QP has {A.shape[1]} variables, the structure needs {n}",
                "pass N, nx, nu matching the stage-stacked variables",
            )
        # interleaved position of every stage-stacked variable
        stage_x = np.repeat(np.arange(N + 1), nx)
        stage_u = np.repeat(np.arange(N), nu)
        stage = np.concatenate([stage_x, stage_u])
        pos = np.empty(n, dtype=np.int64)
        pos[: (N + 1) * nx] = stage_x * (nx + nu) + np.tile(np.arange(nx), N + 1)
        pos[(N + 1) * nx :] = stage_u * (nx + nu) + nx + np.tile(np.arange(nu), N)
        is_x = np.arange(n) < (N + 1) * nx
        comp = np.concatenate([np.tile(np.arange(nx), N + 1), np.tile(np.arange(nu), N)])

        Ar = sp.csr_matrix(A)
        m = A.shape[0]
        counts = np.diff(Ar.indptr)
        bound_rows = np.flatnonzero(counts == 1)
        gap_rows = np.flatnonzero(counts > 1)
        if np.any(counts == 0):
            raise SolverError("hpipm", "empty constraint rows", "drop rows without entries")
        bvar = Ar.indices[Ar.indptr[bound_rows]]
        if np.unique(bvar).size != bvar.size:
            raise SolverError(
                "hpipm", "several bound rows on one variable", "merge them into one box row"
            )
        # dynamics rows: the variable of the highest stage must be one x_{i+1} component
        gap_key = np.empty(gap_rows.size, dtype=np.int64)  # row position in HPIPM order
        gap_next = np.empty(gap_rows.size, dtype=np.int64)  # column of the x_{i+1} entry
        for k, r in enumerate(gap_rows):
            cols = Ar.indices[Ar.indptr[r] : Ar.indptr[r + 1]]
            st = stage[cols]
            top = st.max()
            nxt = cols[(st == top) & is_x[cols]]
            if top < 1 or nxt.size != 1 or np.any(st[st != top] != top - 1) or np.any(
                (st == top) & ~is_x[cols] | ((st == top) & (cols != nxt[0]))
            ):
                raise SolverError(
                    "hpipm", f"constraint row {r} is neither a box nor a dynamics row",
                    "HPIPM needs rows x_{i+1} - A_i x_i - B_i u_i = c_i and box rows only",
                )
            gap_next[k] = nxt[0]
            gap_key[k] = (top - 1) * nx + comp[nxt[0]]
        if np.unique(gap_key).size != N * nx or gap_rows.size != N * nx:
            raise SolverError(
                "hpipm", "dynamics rows do not define every next state exactly once",
                "give nx dynamics rows per stage",
            )
        self._gap_rows = gap_rows[np.argsort(gap_key)]  # HPIPM row k <- original row
        self._gap_next = gap_next[np.argsort(gap_key)]
        self._bound_rows, self._bvar = bound_rows, bvar
        self._bvar_pos = pos[bvar]  # interleaved positions of the bounded variables
        self._pos, self._m, self._n = pos, m, n
        # sign so that the x_{i+1} coefficient is -1 (HPIPM's "-I")
        new_row_of = np.full(m, -1, dtype=np.int64)
        new_row_of[self._gap_rows] = np.arange(N * nx)
        # CSC data order of A: columns, then rows
        cols_of_data = np.repeat(np.arange(n), np.diff(A.indptr))
        rows_of_data = A.indices
        in_gap = new_row_of[rows_of_data] >= 0
        self._a_src = np.flatnonzero(in_gap)
        Ah, idx = _data_map(A, new_row_of[rows_of_data[in_gap]], pos[cols_of_data[in_gap]],
                            (N * nx, n))
        self._a_idx = self._a_src[idx]  # Ah.data = sign * A.data[_a_idx]
        # coefficient of x_{i+1} in each original gap row (from the setup values)
        coef = np.asarray(Ar[self._gap_rows, self._gap_next]).ravel()
        if np.any(np.abs(np.abs(coef) - 1.0) > 1e-12):
            raise SolverError("hpipm", "next-state coefficient is not +-1", "scale the row")
        self._row_sign = -np.sign(coef)  # per HPIPM gap row
        self._a_sign = self._row_sign[Ah.indices]
        self._a_data = np.empty(Ah.nnz)
        # bound-row coefficient positions in A.data (CSC): one entry per bound row
        brow_pos = np.empty(m, dtype=np.int64)
        brow_pos[rows_of_data[~in_gap]] = np.flatnonzero(~in_gap)
        self._b_pos = brow_pos[bound_rows]
        # Hessian: full symmetric pattern from the upper triangle
        Pc = P.tocoo()
        off = Pc.row != Pc.col
        r_all = np.concatenate([Pc.row, Pc.col[off]])
        c_all = np.concatenate([Pc.col, Pc.row[off]])
        src = np.concatenate([np.arange(P.nnz), np.arange(P.nnz)[off]])
        # Pc (COO from sorted CSC) keeps the data order of P
        Hh, hidx = _data_map(P, pos[r_all], pos[c_all], (n, n))
        self._h_idx = src[hidx]
        self._Px = np.asarray(P.data, float).copy()
        self._Ax = np.asarray(A.data, float).copy()
        opts = {
            "N": N, "nx": [nx] * (N + 1), "nu": [nu] * N + [0], "ng": [0] * (N + 1),
            "inf": float(self.settings["inf"]), "hpipm": dict(self.settings["hpipm"]),
            "error_on_fail": False,
        }
        try:
            self._fn = ca.conic(
                "gpmpc_hpipm", "hpipm", {"h": _casadi_sparsity(Hh), "a": _casadi_sparsity(Ah)}, opts
            )
        except RuntimeError as exc:
            raise SolverError("hpipm", f"setup failed: {exc}", "check the OCP structure") from exc
        # numeric buffers (interleaved order)
        self._h = np.empty(Hh.nnz)
        self._g = np.zeros(n)
        self._lba = np.zeros(N * nx)
        self._uba = np.zeros(N * nx)
        self._lbx = np.empty(n)
        self._ubx = np.empty(n)
        self._x0 = np.zeros(n)
        self._lam_x0 = np.zeros(n)
        self._lam_a0 = np.zeros(N * nx)
        self._lo = np.asarray(l, float).copy()
        self._hi = np.asarray(u, float).copy()
        self._q = np.asarray(q, float).copy()
        self._xs = np.zeros(n)
        self._cost = np.zeros(1)
        self._lam_a = np.zeros(N * nx)
        self._lam_x = np.zeros(n)
        args = {"h": self._h, "g": self._g, "a": self._a_data, "lba": self._lba, "uba": self._uba,
                "lbx": self._lbx, "ubx": self._ubx, "x0": self._x0, "lam_x0": self._lam_x0,
                "lam_a0": self._lam_a0}
        res = {"x": self._xs, "cost": self._cost, "lam_a": self._lam_a, "lam_x": self._lam_x}
        # zero-copy calls on the fixed arrays above (the arrays must outlive the buffer)
        self._buf, self._trigger = self._fn.buffer()
        for name, arr in args.items():
            self._buf.set_arg(self._fn.index_in(name), memoryview(arr))
        # the conic buffer forgets its result pointers after each call: re-set them per solve
        self._res_views = [(self._fn.index_out(k), memoryview(a)) for k, a in res.items()]
        self._refresh_matrices()
        self._refresh_vectors()
        return (time.perf_counter() - t0) * 1e3

    # ------------------------------------------------------------------ data
    def _refresh_matrices(self) -> None:
        np.take(self._Px, self._h_idx, out=self._h)
        np.take(self._Ax, self._a_idx, out=self._a_data)
        self._a_data *= self._a_sign
        self._bcoef = self._Ax[self._b_pos]
        if np.any(self._bcoef == 0.0):
            raise SolverError("hpipm", "zero coefficient in a bound row", "keep box rows non-zero")
        if hasattr(self, "_bp") and (np.any(self._bcoef[self._bp] < 0) or np.any(self._bcoef[self._bn] > 0)):
            raise SolverError("hpipm", "a bound-row coefficient changed sign", "keep the sign of box rows")

    def _refresh_vectors(self, q: bool = True, bounds: bool = True) -> None:
        if q:
            self._g[self._pos] = self._q
        if not bounds:
            return
        if not hasattr(self, "_sp"):  # index sets by sign, built once (coefficient signs are fixed)
            s = self._row_sign > 0
            self._sp, self._sn = np.flatnonzero(s), np.flatnonzero(~s)
            self._rp, self._rn = self._gap_rows[s], self._gap_rows[~s]
            a = self._bcoef > 0
            self._bp, self._bn = np.flatnonzero(a), np.flatnonzero(~a)
            self._lbx[:] = -np.inf
            self._ubx[:] = np.inf
        lo, hi = self._lo, self._hi
        self._lba[self._sp] = lo[self._rp]
        self._uba[self._sp] = hi[self._rp]
        self._lba[self._sn] = -hi[self._rn]
        self._uba[self._sn] = -lo[self._rn]
        a = self._bcoef
        lb = lo[self._bound_rows] / a
        ub = hi[self._bound_rows] / a
        p = self._bvar_pos
        self._lbx[p[self._bp]] = lb[self._bp]
        self._ubx[p[self._bp]] = ub[self._bp]
        self._lbx[p[self._bn]] = ub[self._bn]
        self._ubx[p[self._bn]] = lb[self._bn]

    def update(self, *, q=None, l=None, u=None, Px=None, Ax=None) -> float:
        t0 = time.perf_counter()
        if Px is not None:
            self._Px[:] = Px
        if Ax is not None:
            self._Ax[:] = Ax
        if Px is not None or Ax is not None:
            self._refresh_matrices()
        if q is not None:
            self._q[:] = q
        if l is not None:
            self._lo[:] = l
        if u is not None:
            self._hi[:] = u
        bounds = l is not None or u is not None or Ax is not None
        if bounds and np.any(self._lo > self._hi):
            raise SolverError("hpipm", "vector update has l > u", "check that l <= u")
        self._refresh_vectors(q=q is not None, bounds=bounds)
        return (time.perf_counter() - t0) * 1e3

    def warm_start(self, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        if x is not None:
            self._x0[self._pos] = x
        if y is not None:
            y = np.asarray(y, float)
            self._lam_a0[:] = self._row_sign * y[self._gap_rows]
            self._lam_x0[:] = 0.0
            self._lam_x0[self._bvar_pos] = y[self._bound_rows] * self._bcoef

    def solve(self) -> _qp.QPResult:
        t0 = time.perf_counter()
        for k, view in self._res_views:
            self._buf.set_res(k, view)
        self._trigger()
        wall = (time.perf_counter() - t0) * 1e3
        stats = self._buf.stats()
        lam_x, lam_a = self._lam_x, self._lam_a
        x = self._xs[self._pos]
        y = np.zeros(self._m)
        y[self._gap_rows] = self._row_sign * lam_a
        y[self._bound_rows] = lam_x[self._bvar_pos] / self._bcoef
        ok = bool(stats.get("success", False))
        raw = int(stats.get("return_status", -1)) if isinstance(
            stats.get("return_status"), int | np.integer) else (0 if ok else -1)
        iters = int(stats.get("iter_count", stats.get("iter", -1)))
        status = _qp.SOLVED if ok and np.isfinite(x).all() else _status_of(stats)
        return _qp.QPResult(
            x=x, y=y, status=status, status_raw=raw, iterations=iters,
            solve_ms=wall, setup_ms=0.0, update_ms=0.0, wall_ms=wall,
            obj=float(self._cost[0]) if status == _qp.SOLVED else float("nan"),
        )


#: HPIPM's integer return codes (hpipm_common.h) -> canonical status
_HPIPM_STATUS = {1: _qp.MAX_ITER_REACHED, 2: _qp.UNSOLVED, 3: _qp.UNSOLVED, 4: _qp.PRIMAL_INFEASIBLE}


def _status_of(stats: dict) -> str:
    raw = stats.get("return_status")
    if isinstance(raw, int | np.integer):
        return _HPIPM_STATUS.get(int(raw), _qp.UNSOLVED)
    text = str(raw or stats.get("unified_return_status", "")).lower()
    if "max" in text and "iter" in text:
        return _qp.MAX_ITER_REACHED
    if "infeas" in text:
        return _qp.PRIMAL_INFEASIBLE
    return _qp.UNSOLVED


def _casadi_sparsity(M: sp.csc_matrix) -> ca.Sparsity:
    M = sp.csc_matrix(M)
    M.sort_indices()
    return ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist())
