"""HPIPM adapter through CasADi's conic interface, exploiting the OCP stage structure.

The generic QP (see :mod:`gpmpc.ocp.qp`) is mapped onto HPIPM's OCP form. The variables must be
STAGE-STACKED, z = [x_0, ..., x_N, u_0, ..., u_{N-1}] (the layout of :class:`gpmpc.ocp.rti.RTISolver`),
and the constraint rows must be of two kinds only:

* bound rows: one structural non-zero ``a`` on one variable -> HPIPM box bounds (l/a <= z_j <= u/a);
* dynamics rows: equality rows with a +-1 on exactly one component of the next state x_{i+1} and
  otherwise entries of stage i only -> HPIPM "gap" rows A_i x_i + B_i u_i - x_{i+1} = -c_i;
* general rows: two or more entries, all of one stage i -> HPIPM general constraints (``ng``) of stage
  i, lg <= C_i x_i + D_i u_i <= ug (e.g. linearised path constraints, soft-constraint rows).

Optional slack variables (``ns`` per stage 0..N-1, stored after the inputs in the generic layout, z = [x_0
.. x_N, u_0 .. u_{N-1}, s_0 .. s_{N-1}]) are appended to the inputs of their stage, so the OCP structure is
kept (casadi's interface allows no inputs at stage N, hence no slacks there). HPIPM wants the variable
order [x_0 u_0 s_0 x_1 ... x_N] and per stage the gap rows (ordered by the component of x_{i+1}) followed
by the general rows; the adapter permutes data once per update (index maps built at setup) and maps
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
from gpmpc.ocp.qp.hpipm_options import DEFAULT_HPIPM_SETTINGS, STRUCTURE_KEYS, hpipm_settings, status_of
from gpmpc.ocp.qp.hpipm_rows import classify_rows

__all__ = ["DEFAULT_HPIPM_SETTINGS", "HPIPMBackend", "hpipm_settings"]  # options re-exported from hpipm_options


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
        for k in STRUCTURE_KEYS:
            if k not in self.settings:
                raise ConfigError(
                    f"qp.{k}",
                    "the HPIPM back end needs the OCP structure",
                    "create it through RTISolver (which passes N, nx, nu)",
                )
        self.N, self.nx, self.nu = (int(self.settings[k]) for k in STRUCTURE_KEYS)
        self.slack_stage = np.asarray(self.settings.get("slack_stage", []), dtype=np.int64).reshape(-1)
        if self.slack_stage.size and (self.slack_stage.min() < 0 or self.slack_stage.max() > self.N):
            raise ConfigError("qp.slack_stage", "stages must lie in 0..N", "pass the stage of every slack")
        self._fn: ca.Function | None = None

    # ------------------------------------------------------------------ setup
    def setup(self, P, q, A, l, u) -> float:
        t0 = time.perf_counter()
        N, nx, nu = self.N, self.nx, self.nu
        slack_stage = self.slack_stage
        n = (N + 1) * nx + N * nu + slack_stage.size
        P = sp.csc_matrix(P)
        A = sp.csc_matrix(A)
        P.sort_indices()
        A.sort_indices()
        if P.shape != (n, n) or A.shape[1] != n:
            raise SolverError(
                "hpipm",
                f"QP has {A.shape[1]} variables, the structure needs {n}",
                "pass N, nx, nu (and slack_stage) matching the stage-stacked variables",
            )
        # HPIPM stage sizes: slacks of stages < N extend the inputs; those of stage N become extra
        # terminal states sigma = v_{N-1} (v: adapter-internal inputs of stage N-1, casadi has no nu[N])
        ns = np.bincount(slack_stage, minlength=N + 1).astype(np.int64)
        n_sig = int(ns[N])
        nx_h = [nx] * N + [nx + n_sig]
        nu_h = [nu + int(ns[k]) for k in range(N)]
        nu_h[N - 1] += n_sig
        start = np.concatenate([[0], np.cumsum([nx_h[k] + nu_h[k] for k in range(N)])])  # stage offsets
        n_h = int(start[N] + nx_h[N])
        stage_x = np.repeat(np.arange(N + 1), nx)
        stage_u = np.repeat(np.arange(N), nu)
        stage = np.concatenate([stage_x, stage_u, slack_stage])
        rank = np.zeros(slack_stage.size, dtype=np.int64)  # index of each slack within its stage
        for k in range(N + 1):
            sel = np.flatnonzero(slack_stage == k)
            rank[sel] = np.arange(sel.size)
        s_off = np.where(slack_stage < N, nx + nu, nx)  # inputs: [u, s]; terminal states: [x, sigma]
        pos = np.concatenate(
            [
                start[stage_x] + np.tile(np.arange(nx), N + 1),
                start[stage_u] + nx + np.tile(np.arange(nu), N),
                start[slack_stage] + s_off + rank,
            ]
        ).astype(np.int64)
        v_pos = start[N - 1] + nx + nu + ns[N - 1] + np.arange(n_sig)  # internal inputs v
        sig_pos = start[N] + nx + np.arange(n_sig)
        is_x = np.arange(n) < (N + 1) * nx
        comp = np.concatenate([np.tile(np.arange(nx), N + 1), np.tile(np.arange(nu), N), rank])

        Ar = sp.csr_matrix(A)
        m = A.shape[0]
        bound_rows, bvar, gen_rows, gen_stage, gap_rows, gap_key, gap_next = classify_rows(Ar, stage, is_x, comp, N, nx)
        # HPIPM row order: per stage k the nx_h[k+1] gap rows, then the ng[k] general rows
        ng = np.bincount(gen_stage, minlength=N + 1).astype(np.int64)
        first = np.concatenate([[0], np.cumsum([nx_h[k + 1] + ng[k] for k in range(N)])])
        gap_hp = first[gap_key // nx] + gap_key % nx
        gen_order = np.argsort(gen_stage, kind="stable")
        gen_hp = np.empty(gen_rows.size, dtype=np.int64)
        gs = gen_stage[gen_order]
        gen_hp[gen_order] = (
            first[gs]
            + np.where(gs < N, np.take(nx_h, np.minimum(gs + 1, N)), 0)
            + (np.arange(gen_rows.size) - np.concatenate([[0], np.cumsum(ng)])[gs])
        )
        na = int(first[N] + ng[N])
        sig_rows = first[N - 1] + nx + np.arange(n_sig)  # internal rows v - sigma = 0
        self._arow = np.concatenate([gap_rows, gen_rows])  # generic rows sent to HPIPM ...
        self._ahp = np.concatenate([gap_hp, gen_hp])  # ... and their HPIPM row index
        self._na, self._ng, self._n_h = na, ng, n_h
        self._bound_rows, self._bvar = bound_rows, bvar
        self._bvar_pos = pos[bvar]  # interleaved positions of the bounded variables
        self._pos, self._m, self._n = pos, m, n
        new_row_of = np.full(m, -1, dtype=np.int64)
        new_row_of[self._arow] = self._ahp
        # CSC data order of A: columns, then rows
        cols_of_data = np.repeat(np.arange(n), np.diff(A.indptr))
        rows_of_data = A.indices
        in_gap = new_row_of[rows_of_data] >= 0
        a_src = np.flatnonzero(in_gap)
        nnz = A.nnz
        # internal entries of the sigma rows: +1 on v, -1 on sigma (HPIPM's "-I"), read from the tail
        e_rows = np.concatenate([new_row_of[rows_of_data[in_gap]], sig_rows, sig_rows])
        e_cols = np.concatenate([pos[cols_of_data[in_gap]], v_pos, sig_pos])
        e_src = np.concatenate([a_src, nnz + np.arange(2 * n_sig)])
        Ah, idx = _data_map(A, e_rows, e_cols, (na, n_h))
        self._a_idx = e_src[idx]  # Ah.data = sign * Ax_ext[_a_idx]
        # coefficient of x_{i+1} in each original gap row (from the setup values)
        coef = np.asarray(Ar[gap_rows, gap_next]).ravel()
        if np.any(np.abs(np.abs(coef) - 1.0) > 1e-12):
            raise SolverError("hpipm", "next-state coefficient is not +-1", "scale the row")
        self._row_sign = np.concatenate([-np.sign(coef), np.ones(gen_rows.size)])  # per row of _arow
        hp_sign = np.ones(na)
        hp_sign[self._ahp] = self._row_sign
        self._a_sign = hp_sign[Ah.indices]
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
        Hh, hidx = _data_map(P, pos[r_all], pos[c_all], (n_h, n_h))
        self._h_idx = src[hidx]
        self._Px = np.asarray(P.data, float).copy()
        self._Ax = np.concatenate([np.asarray(A.data, float), np.ones(n_sig), -np.ones(n_sig)])
        self._Ax_gen = self._Ax[:nnz]
        opts = {
            "N": N,
            "nx": nx_h,
            "nu": nu_h + [0],
            "ng": [int(k) for k in ng],
            "inf": float(self.settings["inf"]),
            "hpipm": dict(self.settings["hpipm"]),
            "error_on_fail": False,
        }
        try:
            self._fn = ca.conic("gpmpc_hpipm", "hpipm", {"h": _casadi_sparsity(Hh), "a": _casadi_sparsity(Ah)}, opts)
        except RuntimeError as exc:
            raise SolverError("hpipm", f"setup failed: {exc}", "check the OCP structure") from exc
        # ---- numeric buffers (interleaved order) and gather maps: every per-step data move is one
        # take() from a stacked source (indices valid by construction, so mode="clip" skips checks)
        self._h = np.empty(Hh.nnz)
        self._g = np.zeros(n_h)
        self._lba = np.zeros(na)
        self._uba = np.zeros(na)
        self._lbx = np.full(n_h, -np.inf)
        self._ubx = np.full(n_h, np.inf)
        self._x0 = np.zeros(n_h)
        self._lam0 = np.zeros(na + n_h)  # [lam_a0, lam_x0]
        self._lam = np.zeros(na + n_h)  # [lam_a, lam_x]
        self._xs = np.zeros(n_h)
        self._cost = np.zeros(1)
        hp_src = np.full(n_h, n, dtype=np.int64)  # HPIPM position <- generic variable (n: padding zero)
        hp_src[pos] = np.arange(n)
        self._hp_src = hp_src
        self._q_ext = np.zeros(n + 1)
        self._q = self._q_ext[:n]
        self._q[:] = np.asarray(q, float)
        self._z_ext = np.zeros(n + 1)
        self._y_ext = np.zeros(m + 1)
        # bounds source [lo, hi, -lo, -hi, -inf, +inf, 0]
        self._bnd = np.zeros(4 * m + 3)
        self._bnd[4 * m : 4 * m + 2] = (-np.inf, np.inf)
        self._lo, self._hi = self._bnd[:m], self._bnd[m : 2 * m]
        NEG, POS, ZERO = 4 * m, 4 * m + 1, 4 * m + 2
        pos_sign = self._row_sign > 0
        self._i_lba = np.full(na, ZERO, dtype=np.int64)
        self._i_uba = np.full(na, ZERO, dtype=np.int64)
        self._i_lba[self._ahp] = np.where(pos_sign, self._arow, 3 * m + self._arow)  # lo or -hi
        self._i_uba[self._ahp] = np.where(pos_sign, m + self._arow, 2 * m + self._arow)  # hi or -lo
        b0 = np.asarray(A.data, float)[self._b_pos]
        if np.any(b0 == 0.0):
            raise SolverError("hpipm", "zero coefficient in a bound row", "keep box rows non-zero")
        self._b_sign = np.sign(b0)
        bp = b0 > 0
        br = bound_rows
        self._i_lbx = np.full(n_h, NEG, dtype=np.int64)
        self._i_ubx = np.full(n_h, POS, dtype=np.int64)
        self._i_lbx[self._bvar_pos] = np.where(bp, br, 3 * m + br)  # lo/a or -hi/|a|
        self._i_ubx[self._bvar_pos] = np.where(bp, m + br, 2 * m + br)  # hi/a or -lo/|a|
        self._scale_x = np.ones(n_h)  # 1/|a| on bounded positions
        # solution maps: y = lam[_i_y] * _s_y; warm start: lam0 = y_ext[_i_lam0] * _s_lam0
        self._i_y = np.empty(m, dtype=np.int64)
        self._i_y[self._arow] = self._ahp
        self._i_y[br] = na + self._bvar_pos
        self._s_y = np.empty(m)
        self._s_y[self._arow] = self._row_sign
        self._i_lam0 = np.full(na + n_h, m, dtype=np.int64)
        self._i_lam0[self._ahp] = self._arow
        self._i_lam0[na + self._bvar_pos] = br
        self._s_lam0 = np.zeros(na + n_h)
        self._s_lam0[self._ahp] = self._row_sign
        self._lo[:] = np.asarray(l, float)
        self._hi[:] = np.asarray(u, float)
        args = {
            "h": self._h,
            "g": self._g,
            "a": self._a_data,
            "lba": self._lba,
            "uba": self._uba,
            "lbx": self._lbx,
            "ubx": self._ubx,
            "x0": self._x0,
            "lam_x0": self._lam0[na:],
            "lam_a0": self._lam0[:na],
        }
        res = {"x": self._xs, "cost": self._cost, "lam_a": self._lam[:na], "lam_x": self._lam[na:]}
        # zero-copy calls on the fixed arrays above (the arrays must outlive the buffer)
        self._buf, self._trigger = self._fn.buffer()
        for name, arr in args.items():
            self._buf.set_arg(self._fn.index_in(name), memoryview(arr))
        # the conic buffer forgets its result pointers after each call: re-set them per solve
        self._res_views = [(self._fn.index_out(k), memoryview(a)) for k, a in res.items()]
        self._use_guess = int(self.settings["hpipm"].get("warm_start", 0)) != 0
        self._bcoef = None
        self._stale = False
        self._refresh_matrices()
        self._refresh_vectors()
        return (time.perf_counter() - t0) * 1e3

    # ------------------------------------------------------------------ data
    def _refresh_matrices(self) -> None:
        self._Px.take(self._h_idx, out=self._h, mode="clip")
        self._Ax.take(self._a_idx, out=self._a_data, mode="clip")  # generic data + constant sigma-row tail
        self._a_data *= self._a_sign
        b = self._Ax_gen.take(self._b_pos, mode="clip")
        if getattr(self, "_bcoef", None) is not None and np.array_equal(b, self._bcoef):
            return  # bound-row coefficients unchanged (the usual case): scalings still valid
        if (b * self._b_sign).min(initial=np.inf) <= 0.0:
            raise SolverError(
                "hpipm", "a bound-row coefficient is zero or changed sign", "keep box rows non-zero with a fixed sign"
            )
        self._bcoef = b
        inv = 1.0 / b
        self._scale_x[self._bvar_pos] = np.abs(inv)
        self._s_y[self._bound_rows] = inv
        self._s_lam0[self._na + self._bvar_pos] = b

    def _refresh_vectors(self, q: bool = True, bounds: bool = True) -> None:
        if q:
            self._q_ext.take(self._hp_src, out=self._g, mode="clip")
        if not bounds:
            return
        m = self._m
        bnd = self._bnd
        np.negative(self._lo, out=bnd[2 * m : 3 * m])
        np.negative(self._hi, out=bnd[3 * m : 4 * m])
        bnd.take(self._i_lba, out=self._lba, mode="clip")
        bnd.take(self._i_uba, out=self._uba, mode="clip")
        bnd.take(self._i_lbx, out=self._lbx, mode="clip")
        bnd.take(self._i_ubx, out=self._ubx, mode="clip")
        self._lbx *= self._scale_x
        self._ubx *= self._scale_x

    def update(self, *, q=None, l=None, u=None, Px=None, Ax=None) -> float:
        t0 = time.perf_counter()
        if Px is not None:
            self._Px[:] = Px
        if Ax is not None:
            self._Ax_gen[:] = Ax
        if Px is not None or Ax is not None:
            self._refresh_matrices()
        if q is not None:
            self._q[:] = q
        if l is not None:
            self._lo[:] = l
        if u is not None:
            self._hi[:] = u
        bounds = l is not None or u is not None
        if bounds and (self._lo > self._hi).any():
            raise SolverError("hpipm", "vector update has l > u", "check that l <= u")
        # a matrix-only update changes the bound scaling: refreshed with the next bounds or at solve()
        self._stale = (self._stale or Ax is not None) and not bounds
        self._refresh_vectors(q=q is not None, bounds=bounds)
        return (time.perf_counter() - t0) * 1e3

    def warm_start(self, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        if not self._use_guess:  # HPIPM warm_start 0 computes its own initial point
            return
        if x is not None:
            self._z_ext[: self._n] = x
            self._z_ext.take(self._hp_src, out=self._x0, mode="clip")
        if y is not None:
            self._y_ext[: self._m] = y
            self._y_ext.take(self._i_lam0, out=self._lam0, mode="clip")
            self._lam0 *= self._s_lam0

    def solve(self) -> _qp.QPResult:
        if self._stale:
            self._refresh_vectors(q=False, bounds=True)
            self._stale = False
        t0 = time.perf_counter()
        for k, view in self._res_views:
            self._buf.set_res(k, view)
        self._trigger()
        wall = (time.perf_counter() - t0) * 1e3
        stats = self._buf.stats()
        x = self._xs.take(self._pos, mode="clip")
        y = self._lam.take(self._i_y, mode="clip")
        y *= self._s_y
        ok = bool(stats.get("success", False))
        raw = (
            int(stats.get("return_status", -1))
            if isinstance(stats.get("return_status"), int | np.integer)
            else (0 if ok else -1)
        )
        iters = int(stats.get("iter_count", stats.get("iter", -1)))
        status = _qp.SOLVED if ok and np.isfinite(x).all() else status_of(stats)
        return _qp.QPResult(
            x=x,
            y=y,
            status=status,
            status_raw=raw,
            iterations=iters,
            solve_ms=wall,
            setup_ms=0.0,
            update_ms=0.0,
            wall_ms=wall,
            obj=float(self._cost[0]) if status == _qp.SOLVED else float("nan"),
        )


def _casadi_sparsity(M: sp.csc_matrix) -> ca.Sparsity:
    M = sp.csc_matrix(M)
    M.sort_indices()
    return ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist())
