"""The QP data movement of the RTI phases of the native adapters (HPIPM's C API, riccati) in one C call each.

A feedback step of :class:`gpmpc.ocp.rti.RTISolver` sends new bounds l, u (x_0 inserted) and the primal guess, solves
and reads the solution back. The numpy path does that in about a dozen array operations (``update``, ``warm_start``,
``solve``); :class:`FeedbackGlue` does the same operations in C, reading the caller's l, u and guess arrays bound once
(:meth:`gpmpc.ocp.qp.QPBackend.bind_arrays`) and writing the adapter's buffers, so the results are identical. The
preparation's data (q, P and A values) go to the stage blocks the same way.
"""

from __future__ import annotations

import ctypes
import time

import numpy as np

from gpmpc.errors import SolverError
from gpmpc.ocp.qp.hpipm_fields import _BIT
from gpmpc.ocp.qp.hpipm_shim import Handle, dptr

# the changed-input bits of the stage blocks gathered from each source (as HPIPMNativeBackend.update sets them)
_AX_BITS = _BIT["A"] | _BIT["B"] | _BIT["C"] | _BIT["D"]
_PX_BITS = _BIT["Q"] | _BIT["S"] | _BIT["R"] | _BIT["Zl"] | _BIT["Zu"]
_Q_BITS = _BIT["q"] | _BIT["r"] | _BIT["zl"] | _BIT["zu"]
_DP, _IP = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)


def bindable(a: object, size: int) -> bool:
    """True for an array the C side may read for as long as it is bound: float64, C-contiguous, ``size`` entries."""
    return (
        isinstance(a, np.ndarray)
        and a.dtype == np.float64
        and a.flags.c_contiguous
        and a.ndim == 1
        and a.size == size
        and a.flags.writeable
    )


class FeedbackGlue:
    """One C object holding pointers to every array of the two phases, in ``native_glue.c``'s order (its enums),
    kept alive with it: the caller's arrays, the adapter's buffers, int32 gather maps and the sizes."""

    def __init__(
        self,
        so: ctypes.CDLL,
        solve: ctypes._CFuncPtr,
        doubles: list[np.ndarray],
        maps: list[np.ndarray],
        sizes: list[int],
    ) -> None:
        ints = [np.ascontiguousarray(a, dtype=np.int32) for a in maps]
        d = (_DP * len(doubles))(*[dptr(a) for a in doubles])
        i = (_IP * len(ints))(*[a.ctypes.data_as(_IP) for a in ints])
        s = np.asarray(sizes, dtype=np.int32)
        create = so.gp_glue_create
        create.restype, create.argtypes = ctypes.c_void_p, [ctypes.POINTER(_DP), ctypes.POINTER(_IP), _IP]
        self._keep = (doubles, ints, d, i, s)
        so.gp_glue_free.argtypes = [ctypes.c_void_p]
        self._handle = Handle(so, create(d, i, s.ctypes.data_as(_IP)), so.gp_glue_free)
        self._prepare = so.gp_glue_prepare
        self._prepare.restype, self._prepare.argtypes = None, [ctypes.c_void_p, ctypes.c_int]
        self._solve = ctypes.cast(solve, ctypes.c_void_p)  # the adapter's C solve, called inside the feedback
        self._feedback = so.gp_glue_feedback
        self._feedback.restype = ctypes.c_int
        self._feedback.argtypes = [
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_uint,
            ctypes.c_int,
            _IP,
            _DP,
        ]

    def prepare(self, which: int) -> None:
        """Gather the changed data (bit 0 q, bit 1 Px, bit 2 Ax) into the solver's stage blocks."""
        self._prepare(self._handle.ptr, which)

    def __call__(self, solver: int, fields: int, guess: bool, iter_p, obj_p) -> int:
        """The solver's status, or -1 when some l > u (nothing was changed or solved)."""
        return int(self._feedback(self._handle.ptr, self._solve, solver, fields, int(guess), iter_p, obj_p))


class GlueFeedbackMixin:
    """:meth:`bind_arrays` / :meth:`update_bound` / :meth:`solve_feedback` of the native adapters through
    :class:`FeedbackGlue` (the numpy path of :class:`gpmpc.ocp.qp.QPBackend` when the bound arrays cannot be read
    from C). Uses the layout and buffers :meth:`gpmpc.ocp.qp.hpipm_native.HPIPMNativeBackend.setup` makes and its
    ``_solve_fields``/``_finish``."""

    _glue: FeedbackGlue | None = None

    def bind_arrays(self, q, Px, Ax, l, u, x, y) -> None:
        super().bind_arrays(q, Px, Ax, l, u, x, y)
        m, n = self._m, self._n
        self._glue = None
        sizes_in = ((q, n), (Px, self._Px.size - 1), (Ax, self._Ax.size - 1), (l, m), (u, m), (x, n))
        if not all(bindable(a, k) for a, k in sizes_in):
            return
        self._zf, self._yf = np.zeros(n), np.zeros(m)
        i1, s1, i2, s2 = self._y_maps
        b, L = self._buf, self._L
        doubles = [l, u, self._lu, b["b_group"], self._mask, x, b["x0"], b["u0"], self._outbuf, self._zf, s1, s2]
        doubles += [self._yf, Ax, self._Ax, self._mat_sign, b["A_group"], Px, self._Px, b["Q_group"], b["Zl"]]
        doubles += [self._l2, q, self._q, b["q_group"], b["zl"], self._l1]
        maps = [self._bnd_idx, self._z_idx, i1, i2, self._mat_idx, self._hess_idx, self._grad_idx]
        sizes = [m, self._bnd_idx.size, self._nb_dyn, L["nX"], L["nU"], self._z_idx.size, Ax.size]
        sizes += [self._mat_idx.size, Px.size, self._hess_idx.size, n, self._grad_idx.size, self._l1.size]
        self._glue = FeedbackGlue(self._so, self._solve, doubles, maps, sizes)

    def update_bound(self, *, q: bool = False, Px: bool = False, Ax: bool = False) -> float:
        if self._glue is None:
            return super().update_bound(q=q, Px=Px, Ax=Ax)
        t0 = time.perf_counter()
        which = 4 * bool(Ax) | 2 * bool(Px) | bool(q)
        self._glue.prepare(which)
        self.mark_gathered(which)
        return (time.perf_counter() - t0) * 1e3

    def mark_gathered(self, which: int) -> None:
        """Record that the stage blocks named by ``which`` (bit 0 q, bit 1 Px, bit 2 Ax) were gathered in C (here or
        by :class:`gpmpc.ocp.native_prepare.NativePrepare`), so the next solve sends them to the solver."""
        self._fields |= (_AX_BITS if which & 4 else 0) | (_PX_BITS if which & 2 else 0) | (_Q_BITS if which & 1 else 0)

    def solve_feedback(self):
        if self._glue is None:
            return super().solve_feedback()
        guess = int(self.options["warm_start"]) != 0
        fields = self._solve_fields(guess) | self._bound_bits
        t0 = time.perf_counter()
        status = self._glue(self._h.ptr, fields, guess, self._iter_p, self._obj_p)
        wall = (time.perf_counter() - t0) * 1e3
        if status == -1:
            raise SolverError(self.name, "vector update has l > u", "check that l <= u")
        z, y = self._zf.copy(), self._yf.copy()
        self._slack_solution(z, y)
        return self._finish(status, wall, z, y)
