"""The RTI preparation phase in one C call (``gpmpc/ocp/qp/prepare_glue.c``) when the linearisation is generated C.

:meth:`gpmpc.ocp.rti.RTISolver.prepare` does, after checking the reference, a dozen numpy operations around the
compiled stage function: the shift, the finiteness check, the scatter of the Jacobians into A (eq. 3.13), the margins,
the cost gradient (eq. 3.14), the Gauss-Newton blocks (eq. 3.15), the path rows and the QP back end's gather. On the
planar arm each costs one to two microseconds of Python and numpy dispatch, together more than the stage function
itself. :class:`NativePrepare` does the same operations on the same arrays in C (the file's header lists them) and
calls the stage function through its generated C entry point, with work arrays of its own.

It is used when every piece is C we built: code generation is on and produced the stage function (or there is
none), the QP back end is a native one with its C gather bound (riccati, hpipm), and the margin hook, if any, is a
CasADi function. Otherwise the numpy path runs; both give the same QP data (tested).
"""

from __future__ import annotations

import ctypes
import logging
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from gpmpc.ocp.qp.hpipm_shim import dptr

if TYPE_CHECKING:
    from gpmpc.ocp.rti import RTISolver

log = logging.getLogger(__name__)
_DP, _IP = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
_I64 = ctypes.c_longlong


def _f64(a: np.ndarray | None, size: int | None = None) -> np.ndarray:
    """``a`` when C may write it in place (float64, C-contiguous); a 1-entry placeholder for an absent part."""
    if a is None:
        return np.zeros(1)
    if a.dtype != np.float64 or not a.flags.c_contiguous or (size is not None and a.size != size):
        raise ValueError("array not bindable")
    return a


def _stage_entry(lib_path: Path, name: str, n_in: int, n_out: int) -> tuple[ctypes.CDLL, int, np.ndarray]:
    """The generated C function ``name`` of the library CasADi has already loaded from ``lib_path`` (verified by
    :func:`gpmpc.ocp.build_cache.build_once` before that load; opening it again returns the same loaded copy), its
    address and its work sizes (arg, res, iw, w)."""
    lib = ctypes.CDLL(str(lib_path))
    for what, size in (("int", 8), ("real", 8)):
        fn = getattr(lib, f"{name}_casadi_{what}_size")
        fn.restype = ctypes.c_int
        if fn() != size:
            raise ValueError(f"casadi_{what} is not {size} bytes")
    n_in_fn, n_out_fn = getattr(lib, f"{name}_n_in"), getattr(lib, f"{name}_n_out")
    n_in_fn.restype = n_out_fn.restype = _I64
    if (n_in_fn(), n_out_fn()) != (n_in, n_out):
        raise ValueError("stage function signature differs")
    work = getattr(lib, f"{name}_work")
    work.restype = ctypes.c_int
    sz = (_I64 * 4)()
    if work(*(ctypes.byref(sz, 8 * k) for k in range(4))) != 0:
        raise ValueError("work sizes unavailable")
    return lib, ctypes.cast(getattr(lib, name), ctypes.c_void_p).value, np.array(list(sz), dtype=np.int64)


class NativePrepare:
    """The C preparation of one :class:`~gpmpc.ocp.rti.RTISolver` (see the module docstring); ``ref`` is the
    (N+1, nx) buffer the caller copies the reference into before each call."""

    def __init__(self, s: RTISolver, stage: tuple[Path, str] | None) -> None:
        N, nx = s.N, s.nx
        self.ref = np.zeros((N + 1, nx))
        qp = s.qp
        so = qp._so
        hmin = np.ascontiguousarray(np.broadcast_to(s._hlo, (N, s.nh)), dtype=float) if s.nh else None
        hmax = np.ascontiguousarray(np.broadcast_to(s._hhi, (N, s.nh)), dtype=float) if s.nh else None
        lin, margin = not s.ocp.affine, s._margin_call is not None
        gn, path = s._gn is not None, s._hcall is not None
        part = lambda present, a: _f64(a) if present else _f64(None)  # noqa: E731
        doubles = [
            _f64(s._z),
            _f64(s._zb),
            _f64(s._y),
            _f64(s._yb),
            self.ref,
            np.ascontiguousarray(s._negQ, dtype=float),
            np.ascontiguousarray(s._negP, dtype=float),
            _f64(s._qx),
            _f64(s._qN),
            _f64(s._qu),
            _f64(s._prep),
            _f64(s._Ax),
            part(lin, s._lin_jac),
            part(lin, s._lin_c),
            part(lin, s._l_dyn),
            part(lin, s._u_dyn),
            part(gn, getattr(s, "_Px", None)),
            part(gn, getattr(s, "_gn_base", None)),
            part(gn, s._gn_Hall),
            part(gn, s._gn_g),
            part(gn, s._gn_gN),
            part(margin, s._margins),
            part(margin, s._margin_cap),
            part(margin, s._xmin),
            part(margin, s._xmax),
            part(margin, s._l_xb),
            part(margin, s._u_xb),
            part(path, s._h_d),
            part(path, s._h_J),
            part(path, hmin),
            part(path, hmax),
            part(path, s._l_h),
            part(path, s._u_h),
        ]
        if s._negQ.shape != (nx, nx) or s._negP.shape != (nx, nx):
            raise ValueError("cost weights are not nx x nx")
        pos_h = np.concatenate(s._pos_h) if path else np.zeros(1)
        ints = [
            s._perm_z,
            s._perm_y,
            s._pos_jac,
            getattr(s, "_gn_pos", np.zeros(1)),
            getattr(s, "_gn_src", np.zeros(1)),
            pos_h,
        ]
        ints = [np.ascontiguousarray(a, dtype=np.int32) for a in ints]
        sizes = [s._n, s._m, N, nx, s.nu, s._prep.size, s._pos_jac.size, ints[3].size if gn else 0, s.nh]
        sizes += [len(s._pos_h) if path else 0, s._qp_bits, int(lin), int(margin), int(gn), int(path)]
        sizes = np.array(sizes, dtype=np.int32)
        fn_ptr, stage_keep, sz = None, None, np.zeros(4, dtype=np.int64)
        args: list[np.ndarray] = []
        res: list[np.ndarray] = []
        if stage is not None:
            call = s._fused
            args, res = [_f64(a) for a in call.args], [_f64(r) for r in call.results]
            stage_keep, fn_ptr, sz = _stage_entry(stage[0], stage[1], len(args), len(res))
        d = (_DP * len(doubles))(*[dptr(a) for a in doubles])
        i = (_IP * len(ints))(*[a.ctypes.data_as(_IP) for a in ints])
        fa = (_DP * max(1, len(args)))(*[dptr(a) for a in args])
        fr = (_DP * max(1, len(res)))(*[dptr(r) for r in res])
        create = so.gp_prep_create
        create.restype = ctypes.c_void_p
        create.argtypes = [ctypes.POINTER(_DP), ctypes.POINTER(_IP), _IP, ctypes.c_void_p, ctypes.POINTER(_DP)]
        create.argtypes += [ctypes.c_int, ctypes.POINTER(_DP), ctypes.c_int, ctypes.POINTER(_I64), ctypes.c_void_p]
        ptr = create(
            d,
            i,
            sizes.ctypes.data_as(_IP),
            fn_ptr,
            fa,
            len(args),
            fr,
            len(res),
            sz.ctypes.data_as(ctypes.POINTER(_I64)),
            qp._glue._handle.ptr,
        )
        if not ptr:
            raise MemoryError("gp_prep_create")
        self._keep = (doubles, ints, sizes, args, res, d, i, fa, fr, sz, stage_keep, qp._glue)
        self._free = so.gp_prep_free
        self._free.argtypes = [ctypes.c_void_p]
        self._ptr = ptr
        run = so.gp_prep_run
        run.restype, run.argtypes = ctypes.c_int, [ctypes.c_void_p, ctypes.c_int]
        self._run, self._so = run, so

    def __call__(self, shift: bool) -> bool:
        """Run the preparation on ``ref``; True when the stage outputs are not finite (the cost gradient is written,
        nothing after it)."""
        return self._run(self._ptr, 1 if shift else 0) == 1

    def __del__(self) -> None:
        if getattr(self, "_ptr", None):
            self._free(self._ptr)
            self._ptr = None


def native_prepare(s: RTISolver) -> NativePrepare | None:
    """The C preparation of the RTI solver ``s`` when it applies (module docstring), else None; it gathers the QP
    data ``s._qp_bits`` names (bit 0 q, bit 1 Px, bit 2 Ax) and finds the generated functions in ``s._libraries``."""
    if getattr(s.qp, "_glue", None) is None or not hasattr(s.qp._so, "gp_prep_run"):
        return None
    if s.ocp.margin_fn is not None and not isinstance(s.ocp.margin_fn, ca.Function):
        return None
    stage = None
    if s._fused is not None:
        name = s.functions["fused"].name()
        if name not in s._libraries:
            return None  # the CasADi VM runs it (no compiler)
        stage = (s._libraries[name], name)
    try:
        return NativePrepare(s, stage)
    except (ValueError, AttributeError) as exc:  # an array or symbol C cannot use: the numpy path, same results
        log.debug("native prepare not used: %s", exc)
        return None
