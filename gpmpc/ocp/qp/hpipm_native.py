"""HPIPM through its own C API (the libhpipm that ships with CasADi), with native soft constraints.

The generic QP must have the layout of :class:`gpmpc.ocp.rti.RTISolver` (its module docstring), described by
``settings``: ``N``, ``nx``, ``nu``, ``soft_x`` (x box of stages 1..N softened by one slack per state), ``nh`` (path
constraints per stage 0..N-1) and ``soft_h`` (path constraints softened). Every stage block is gathered from the
generic data arrays with index maps built once at setup, and a small C layer (``hpipm_shim.c``, compiled once with
the codegen cache) passes all stages to HPIPM and reads the solution back in ONE call per solve.

Against :mod:`gpmpc.ocp.qp.hpipm_` (CasADi's conic interface) this skips CasADi's per-call sparse-to-dense copies,
and the slacks of soft constraints are HPIPM's own (sl, su, eliminated inside the Riccati recursion) instead of extra
stage inputs: the generic single slack s >= 0 with x + s >= lo, x - s <= hi and cost l1 s + 0.5 l2 s^2 equals
HPIPM's pair (sl, su) with Zl = Zu = l2, zl = zu = l1 (at most one side is violated when lo <= hi); s = max(sl, su).

Multipliers follow the OSQP convention (y > 0 at an active upper bound); those of the s >= 0 rows come from the
slack stationarity condition l2 s + l1 + y_lo - y_hi + y_s = 0.
"""

from __future__ import annotations

import ctypes
import time
from collections.abc import Mapping

import numpy as np
import scipy.sparse as sp

from gpmpc.errors import ConfigError, SolverError
from gpmpc.ocp import qp as _qp
from gpmpc.ocp.qp.csc_maps import _block_gather, _positions
from gpmpc.ocp.qp.hpipm_fields import (
    _BIT,
    _BOUNDS,
    _GRAD,
    _GUESS_BIT,
    _HESS,
    _IN,
    _INDEX_BIT,
    _MATS,
    _OUT,
    _PRIMAL_ONLY_BIT,
)
from gpmpc.ocp.qp.hpipm_options import DEFAULT_NATIVE_SETTINGS, check_inf, check_warm_start, ipm_options, shim_options
from gpmpc.ocp.qp.hpipm_shim import BUILD_KEYS, Handle, dptr, iptr, load_shim, native_available
from gpmpc.ocp.qp.hpipm_solution import NativeSolutionMixin
from gpmpc.ocp.qp.native_glue import GlueFeedbackMixin

__all__ = ["DEFAULT_NATIVE_SETTINGS", "HPIPMNativeBackend", "check_warm_start", "load_shim", "native_available"]
_STRUCTURE = ("N", "nx", "nu", "soft_x", "nh", "soft_h")


class HPIPMNativeBackend(GlueFeedbackMixin, NativeSolutionMixin, _qp.QPBackend):
    """HPIPM's OCP QP solver called directly (see the module docstring); ``settings``: the structure keys N, nx, nu,
    soft_x, nh, soft_h (RTISolver passes them), ``hpipm`` (options, :data:`DEFAULT_NATIVE_SETTINGS`), ``inf``
    (accepted for compatibility and unused: infinite bounds are masked out) and the shim build keys cache_dir,
    compiler, flags."""

    name = "hpipm"
    defaults: dict = DEFAULT_NATIVE_SETTINGS  # the options and their defaults (the ``hpipm`` settings mapping)
    statuses = {1: _qp.MAX_ITER_REACHED, 4: _qp.PRIMAL_INFEASIBLE}  # return codes but 0 (solved) -> status

    def _check_options(self) -> None:
        """Back-end specific option checks (HPIPM checks its own)."""

    def __init__(self, settings: Mapping | None = None) -> None:
        s = dict(settings or {})
        self.options = ipm_options(self.defaults, s.pop("hpipm", {}), self.name)
        self._check_options()
        if "inf" in s:  # unused here (infinite bounds are masked out), but a bad value is still refused
            check_inf(s.pop("inf"))
        self.build = {k: s.pop(k) for k in BUILD_KEYS if k in s}
        missing = [k for k in _STRUCTURE if k not in s]
        if missing:
            raise ConfigError(
                f"qp.{missing[0]}",
                "the HPIPM back end needs the OCP layout",
                "create it through RTISolver (which passes N, nx, nu, soft_x, nh, soft_h)",
            )
        self.N, self.nx, self.nu, self.nh = (int(s.pop(k)) for k in ("N", "nx", "nu", "nh"))
        self.soft_x, self.soft_h = bool(s.pop("soft_x")), bool(s.pop("soft_h"))
        if s:
            raise ConfigError(f"qp.{next(iter(s))}", "not an HPIPM adapter setting", "see DEFAULT_NATIVE_SETTINGS")
        self.build_s = 0.0

    # ------------------------------------------------------------------ layout
    def _layout(self) -> dict:
        """Generic variable and row offsets of the RTISolver layout."""
        N, nx, nu, nh = self.N, self.nx, self.nu, self.nh
        nX, nU = (N + 1) * nx, N * nu
        nS, nSh = (N * nx if self.soft_x else 0), (N * nh if self.soft_h else 0)
        r_xb, r_ub = (N + 1) * nx, (2 * N + 1) * nx
        r_xu = r_ub + N * nu
        m_box = r_xu + 2 * nS
        return dict(
            nX=nX,
            nU=nU,
            nS=nS,
            nSh=nSh,
            n=nX + nU + nS + nSh,
            r_xb=r_xb,
            r_ub=r_ub,
            r_xu=r_xu,
            m_box=m_box,
            m=m_box + N * nh + 2 * nSh,
        )

    def setup(self, P, q, A, l, u) -> float:
        t0 = time.perf_counter()
        N, nx, nu, nh = self.N, self.nx, self.nu, self.nh
        L = self._layout()
        n, m, nX = L["n"], L["m"], L["nX"]
        P, A = sp.csc_matrix(P), sp.csc_matrix(A)
        P.sort_indices()
        A.sort_indices()
        if P.shape != (n, n) or A.shape != (m, n):
            raise SolverError(
                "hpipm",
                f"QP of shape P {P.shape}, A {A.shape} does not match the OCP layout (n = {n}, m = {m})",
                "build the QP with RTISolver",
            )
        self._n, self._m, self._L = n, m, L
        xcol = lambda k: k * nx + np.arange(nx)  # noqa: E731 - generic columns of x_k, u_k
        ucol = lambda k: nX + k * nu + np.arange(nu)  # noqa: E731
        nsx, nsh = (nx if self.soft_x else 0), (nh if self.soft_h else 0)
        dims = {
            "nx": np.full(N + 1, nx),
            "nu": np.r_[np.full(N, nu), 0],
            "nbx": np.full(N + 1, nx),
            "nbu": np.r_[np.full(N, nu), 0],
            "ng": np.r_[np.full(N, nh), 0],
            "nsbx": np.r_[0, np.full(N, nsx)],
            "nsg": np.r_[np.full(N, nsh), 0],
        }
        dims = {k: v.astype(np.int32) for k, v in dims.items()}
        self._dims = dims
        ns = dims["nsbx"] + dims["nsg"]
        sizes = {
            "A": N * nx * nx,
            "B": N * nx * nu,
            "b": N * nx,
            "Q": (N + 1) * nx * nx,
            "S": N * nu * nx,
            "R": N * nu * nu,
            "q": (N + 1) * nx,
            "r": N * nu,
            "lbx": (N + 1) * nx,
            "ubx": (N + 1) * nx,
            "lbu": N * nu,
            "ubu": N * nu,
            "C": N * nh * nx,
            "D": N * nh * nu,
            "lg": N * nh,
            "ug": N * nh,
            "Zl": int(ns.sum()),
            "Zu": int(ns.sum()),
            "zl": int(ns.sum()),
            "zu": int(ns.sum()),
            "x0": (N + 1) * nx,
            "u0": N * nu,
        }
        for f in ("lbx", "ubx", "lbu", "ubu", "lg", "ug"):
            sizes[f + "_mask"] = sizes[f]
        # one buffer per data source (one take() each): matrices from A.data, Hessian blocks from P.data, gradient
        # from q, bounds from [l, u]; fields are views
        self._buf = {}
        for group in (_MATS, _HESS, _GRAD, _BOUNDS):
            arr = np.zeros(sum(sizes[f] for f in group))
            off = 0
            for f in group:
                self._buf[f] = arr[off : off + sizes[f]]
                off += sizes[f]
            self._buf[group[0] + "_group"] = arr
        masks = ("lbx_mask", "ubx_mask", "lbu_mask", "ubu_mask", "lg_mask", "ug_mask")  # same order as _BOUNDS[1:]
        self._mask = np.ones(sum(sizes[f] for f in masks))
        off = 0
        for f in masks:
            self._buf[f] = self._mask[off : off + sizes[f]]
            off += sizes[f]
        for f in ("x0", "u0"):
            self._buf[f] = np.zeros(sizes[f])

        # ---- gather maps
        posA = _positions(A)
        posP = _positions(P)
        stage = np.arange(N)
        mats = []
        for k in stage:  # A_k (nx, nx), B_k (nx, nu): -entries of the dynamics rows, column-major
            rows = (k + 1) * nx + np.arange(nx)
            mats.append(("A", rows, xcol(k), -1.0))
        for k in stage:
            mats.append(("B", (k + 1) * nx + np.arange(nx), ucol(k), -1.0))
        for k in stage:
            mats.append(("C", L["m_box"] + k * nh + np.arange(nh), xcol(k), 1.0))
        for k in stage:
            mats.append(("D", L["m_box"] + k * nh + np.arange(nh), ucol(k), 1.0))
        self._mat_idx, self._mat_sign = _block_gather(posA, mats, A.nnz)
        hess = []
        for k in range(N + 1):
            hess.append(("Q", xcol(k), xcol(k), 1.0))
        for k in stage:  # S_k (nu, nx): entry (u_k b, x_k a)
            hess.append(("S", ucol(k), xcol(k), 1.0))
        for k in stage:
            hess.append(("R", ucol(k), ucol(k), 1.0))
        self._hess_idx, _ = _block_gather(posP, hess, P.nnz, symmetric=True)
        sx = nX + L["nU"] + np.arange(L["nS"]).reshape(N, nx) if L["nS"] else np.zeros((N, 0), int)
        sh = nX + L["nU"] + L["nS"] + np.arange(L["nSh"]).reshape(N, nh) if L["nSh"] else np.zeros((N, 0), int)
        slack_vars = []  # generic slack variable of every HPIPM slack, stage order (bx then g), stages 0..N
        for k in range(N + 1):
            if k >= 1 and nsx:
                slack_vars.append(sx[k - 1])
            if k < N and nsh:
                slack_vars.append(sh[k])
        self._slack_var = np.concatenate(slack_vars) if slack_vars else np.zeros(0, np.int64)
        diag = np.array([posP.get((j, j), P.nnz) for j in self._slack_var], dtype=np.int64)
        # per HPIPM slack: its generic s >= 0 row and its position in the concatenated soft-row blocks (lower = upper)
        s_rows, s_lo = [], []
        for k in range(N + 1):
            if k >= 1 and nsx:
                j = (k - 1) * nx + np.arange(nx)
                s_rows.append(L["r_xu"] + L["nS"] + j)
                s_lo.append(j)
            if k < N and nsh:
                j = k * nh + np.arange(nh)
                s_rows.append(L["m_box"] + 2 * N * nh + j)
                s_lo.append(L["nS"] + j)
        self._s_rows = np.concatenate(s_rows) if s_rows else np.zeros(0, np.int64)
        self._s_lo = np.concatenate(s_lo) if s_lo else np.zeros(0, np.int64)
        self._hess_idx = np.concatenate([self._hess_idx, diag, diag])
        covered = np.zeros(P.nnz + 1, dtype=bool)
        covered[self._hess_idx] = True
        if np.any(P.data[~covered[:-1]] != 0.0):  # explicit zeros (e.g. of dense diagonal blocks) are harmless
            raise SolverError(
                "hpipm",
                "the Hessian couples variables of different stages",
                "keep the cost stage-wise (x_k, u_k) as RTISolver builds it",
            )
        qx = np.arange(nX)
        ru = nX + np.arange(L["nU"])
        self._grad_idx = np.concatenate([qx, ru, self._slack_var, self._slack_var])
        # bounds: source [l (m), u (m)]; b = c_k (dynamics rows), x box rows (stage 0: the x0 rows), u rows, path rows
        dyn = nx + np.arange(N * nx)
        xlo = np.r_[np.arange(nx), L["r_xb"] + np.arange(N * nx)]
        xhi = np.r_[np.arange(nx), (L["r_xu"] if self.soft_x else L["r_xb"]) + np.arange(N * nx)]
        ulo = L["r_ub"] + np.arange(N * nu)
        hlo = L["m_box"] + np.arange(N * nh)
        hhi = hlo + (N * nh if self.soft_h else 0)
        self._bnd_idx = np.concatenate([dyn, xlo, m + xhi, ulo, m + ulo, hlo, m + hhi])
        self._lu = np.zeros(2 * m)
        self._nb_dyn = dyn.size  # the b entries lead the bounds group
        self._bound_bits = _BIT["b"] | sum(_BIT[f] | _BIT[f + "_mask"] for f in _BOUNDS[1:])
        # box-row coefficients must be +1 (RTISolver writes them so)
        Ar = sp.csr_matrix(A)
        for rows, cols in ((xlo, np.r_[xcol(0), nx + np.arange(N * nx)]), (ulo, nX + np.arange(N * nu))):
            coef = np.asarray(Ar[rows, cols]).ravel()
            if not np.allclose(coef, 1.0):
                raise SolverError("hpipm", "box rows must have coefficient 1", "build the QP with RTISolver")

        # ---- index arrays, outputs, C object
        idxbx = np.tile(np.arange(nx), N + 1)
        idxbu = np.tile(np.arange(nu), N)
        idxs = []
        for k in range(N + 1):
            nbu_k = nu if k < N else 0
            if dims["nsbx"][k]:
                idxs.append(nbu_k + np.arange(nx))
            if dims["nsg"][k]:
                idxs.append(nbu_k + nx + np.arange(nh))
        self._idx = [
            idxbx.astype(np.int32),
            idxbu.astype(np.int32),
            (np.concatenate(idxs) if idxs else np.zeros(1)).astype(np.int32),
        ]
        nsum = int(ns.sum())
        osz = {
            "x": (N + 1) * nx,
            "u": N * nu,
            "sl": nsum,
            "su": nsum,
            "pi": N * nx,
            "lam_lbx": (N + 1) * nx,
            "lam_ubx": (N + 1) * nx,
            "lam_lbu": N * nu,
            "lam_ubu": N * nu,
            "lam_lg": N * nh,
            "lam_ug": N * nh,
            "lam_ls": nsum,
            "lam_us": nsum,
        }
        ooff = np.cumsum([0] + [max(osz[f], 1) for f in _OUT])
        self._outbuf = np.zeros(int(ooff[-1]) + 1)  # + a zero read by absent entries
        self._out = {f: self._outbuf[ooff[k] : ooff[k + 1]] for k, f in enumerate(_OUT)}
        self._solution_maps({f: int(ooff[k]) for k, f in enumerate(_OUT)}, int(ooff[-1]))
        self._l1 = np.zeros(nsum)
        self._l2 = np.zeros(nsum)
        so, ptr, prefix = self._create_native(dims)
        if not ptr:
            raise SolverError(self.name, "solver workspace allocation failed", "reduce the problem size")
        self._so, self._h = so, Handle(so, ptr, getattr(so, prefix + "_free"))
        self._in_arrays = [self._buf[f] if self._buf[f].size else np.zeros(1) for f in _IN]
        in_p = (ctypes.POINTER(ctypes.c_double) * len(_IN))(*[dptr(a) for a in self._in_arrays])
        idx_p = (ctypes.POINTER(ctypes.c_int) * 3)(*[iptr(a) for a in self._idx])
        out_p = (ctypes.POINTER(ctypes.c_double) * len(_OUT))(*[dptr(self._out[f]) for f in _OUT])
        self._keep = (in_p, idx_p, out_p)
        getattr(so, prefix + "_bind")(ptr, in_p, idx_p, out_p)
        self._iter = ctypes.c_int(0)
        self._obj = ctypes.c_double(0.0)
        self._iter_p, self._obj_p = ctypes.byref(self._iter), ctypes.byref(self._obj)
        self._solve = getattr(so, prefix + "_solve")
        self._Ax = np.zeros(A.nnz + 1)
        self._Px = np.zeros(P.nnz + 1)
        self._q = np.zeros(n)
        self._guess = False
        self._duals_ok = False  # no solve yet: warm_start 2 starts without a multiplier guess
        self._fields = _INDEX_BIT
        self.update(q=q, l=l, u=u, Px=P.data, Ax=A.data)
        return (time.perf_counter() - t0) * 1e3

    def _create_native(self, dims: dict) -> tuple[ctypes.CDLL, int, str]:
        """(C library, solver object or 0 on allocation failure, symbol prefix of its create/bind/solve/free)."""
        so, self.build_s = load_shim(self.build)
        opts_i, opts_d = shim_options(self.options)
        ptr = so.gp_hpipm_create(
            self.N,
            *(iptr(dims[k]) for k in ("nx", "nu", "nbx", "nbu", "ng", "nsbx", "nsg")),
            iptr(opts_i),
            dptr(opts_d),
        )
        return so, ptr, "gp_hpipm"

    # ------------------------------------------------------------------ data
    def update(self, *, q=None, l=None, u=None, Px=None, Ax=None) -> float:
        t0 = time.perf_counter()
        b = self._buf
        if Ax is not None:
            self._Ax[:-1] = Ax
            self._Ax.take(self._mat_idx, out=b["A_group"], mode="clip")
            b["A_group"] *= self._mat_sign
            self._fields |= _BIT["A"] | _BIT["B"] | _BIT["C"] | _BIT["D"]
        if Px is not None:
            self._Px[:-1] = Px
            self._Px.take(self._hess_idx, out=b["Q_group"], mode="clip")
            np.copyto(self._l2, b["Zl"])
            self._fields |= _BIT["Q"] | _BIT["S"] | _BIT["R"] | _BIT["Zl"] | _BIT["Zu"]
        if q is not None:
            self._q[:] = q
            self._q.take(self._grad_idx, out=b["q_group"], mode="clip")
            np.copyto(self._l1, b["zl"])
            self._fields |= _BIT["q"] | _BIT["r"] | _BIT["zl"] | _BIT["zu"]
        if l is not None or u is not None:
            m = self._m
            if l is not None:
                self._lu[:m] = l
            if u is not None:
                self._lu[m:] = u
            if (self._lu[:m] > self._lu[m:]).any():
                raise SolverError("hpipm", "vector update has l > u", "check that l <= u")
            g = b["b_group"]
            self._lu.take(self._bnd_idx, out=g, mode="clip")
            fin = np.isfinite(g)
            if not fin.all():  # infinite bounds: value 0, masked out
                g[~fin] = 0.0
            np.copyto(self._mask, fin[self._nb_dyn :])
            self._fields |= self._bound_bits
        return (time.perf_counter() - t0) * 1e3

    def warm_start(self, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        if x is None or int(self.options["warm_start"]) == 0:
            return
        L = self._L
        self._buf["x0"][:] = x[: L["nX"]]
        self._buf["u0"][:] = x[L["nX"] : L["nX"] + L["nU"]]
        self._guess = True

    def solve(self) -> _qp.QPResult:
        t0 = time.perf_counter()
        status = int(self._solve(self._h.ptr, self._solve_fields(self._guess), self._iter_p, self._obj_p))
        wall = (time.perf_counter() - t0) * 1e3
        return self._finish(status, wall, *self._solution())

    def _solve_fields(self, guess: bool) -> int:
        """The changed-inputs bits of the next solve, with the primal-guess and no-multiplier-guess bits."""
        return self._fields | (_GUESS_BIT if guess else 0) | (0 if self._duals_ok else _PRIMAL_ONLY_BIT)

    def _finish(self, status: int, wall: float, x: np.ndarray, y: np.ndarray) -> _qp.QPResult:
        """After a solve with return code ``status`` (``wall`` ms): nothing pending, and the result."""
        self._fields, self._guess = 0, False
        self._duals_ok = status == 0  # the next warm_start 2 may start from these multipliers
        st = _qp.SOLVED if status == 0 else self.statuses.get(status, _qp.UNSOLVED)  # non-finite iterates: 3
        ok = st in (_qp.SOLVED, _qp.SOLVED_INACCURATE)
        return _qp.QPResult(
            x=x,
            y=y,
            status=st,
            status_raw=status,
            iterations=int(self._iter.value),
            solve_ms=wall,
            setup_ms=0.0,
            update_ms=0.0,
            wall_ms=wall,
            obj=float(self._obj.value) if ok else float("nan"),
        )
