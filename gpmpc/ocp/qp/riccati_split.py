"""Independent blocks of a riccati QP solved as separate QPs (``riccati_split.c``).

When the blocks of :mod:`gpmpc.ocp.qp.riccati_blocks` share no variable and no constraint and the QP's stage
matrices never change (``fixed_matrices``: RTISolver says so for affine dynamics with constant cost Hessians, e.g.
the joint-space linear MPC), each block is its own OCP QP: one riccati solver per block, compiled for the block's
sizes, with its own interior-point iterations and warm start. A joint whose bounds are inactive then converges in
its own few iterations instead of iterating as long as the slowest joint. The full QP's HPIPM-layout fields are
gathered into the blocks' fields by index maps built here, and the solutions scattered back, inside the one C solve
call.

Glossary: N horizon, nx/nu the full QP's states/inputs per stage, (xs, us) one block's states and inputs, K blocks.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable

import numpy as np

from gpmpc.errors import SolverError
from gpmpc.ocp.qp.hpipm_fields import _IN, _OUT
from gpmpc.ocp.qp.hpipm_shim import Handle, dptr, iptr
from gpmpc.ocp.qp.riccati_blocks import StageBlocks

_VP, _IP, _DP = ctypes.c_void_p, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)
_MATRICES = ("A", "B", "S", "Q", "R")  # the stage matrices whose entries between blocks must stay 0


def _matrix(stages: int, rows: np.ndarray, cols: np.ndarray, nr: int, nc: int) -> np.ndarray:
    """Positions of the (rows, cols) sub-block of column-major (nr, nc) stage matrices, block-column-major per stage."""
    k = np.arange(stages)[:, None, None]
    return (k * nr * nc + rows[None, None, :] + cols[None, :, None] * nr).ravel()


def field_maps(
    N: int, nx: int, nu: int, soft_x: bool, xs: tuple[int, ...], us: tuple[int, ...]
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Per input field and per output field: the full-field position of every entry of the block (xs, us)'s field
    (HPIPM's layout, hpipm_shim.c; no path rows)."""
    ix, iu = np.asarray(xs, dtype=np.int64), np.asarray(us, dtype=np.int64)

    def vec(stages: int, n: int, idx: np.ndarray) -> np.ndarray:
        return (np.arange(stages)[:, None] * n + idx[None, :]).ravel()

    none = np.zeros(0, dtype=np.int64)
    X1, X, U = vec(N + 1, nx, ix), vec(N, nx, ix), vec(N, nu, iu)
    soft = vec(N, nx, ix) if soft_x else none  # slacks of the x box of stages 1..N, stage by stage
    inputs = {
        "A": _matrix(N, ix, ix, nx, nx),
        "B": _matrix(N, ix, iu, nx, nu),
        "b": X,
        "Q": _matrix(N + 1, ix, ix, nx, nx),
        "S": _matrix(N, iu, ix, nu, nx),
        "R": _matrix(N, iu, iu, nu, nu),
        "q": X1,
        "r": U,
        "lbx": X1,
        "ubx": X1,
        "lbu": U,
        "ubu": U,
        "x0": X1,
        "u0": U,
    }
    for f in ("Zl", "Zu", "zl", "zu"):
        inputs[f] = soft
    for f in ("lbx", "ubx", "lbu", "ubu"):
        inputs[f + "_mask"] = inputs[f]
    outputs = {"x": X1, "u": U, "sl": soft, "su": soft, "pi": X, "lam_ls": soft, "lam_us": soft}
    outputs.update({"lam_lbx": X1, "lam_ubx": X1, "lam_lbu": U, "lam_ubu": U})
    return ({f: inputs.get(f, none) for f in _IN}, {o: outputs.get(o, none) for o in _OUT})


def coupling_entries(
    N: int, nx: int, nu: int, block_maps: list[dict[str, np.ndarray]]
) -> tuple[np.ndarray, np.ndarray]:
    """(field index, position) of every stage-matrix entry between two blocks (they must be 0), from the blocks'
    input maps (:func:`field_maps`)."""
    sizes = {"A": N * nx * nx, "B": N * nx * nu, "S": N * nu * nx, "Q": (N + 1) * nx * nx, "R": N * nu * nu}
    inside = {f: np.zeros(n, dtype=bool) for f, n in sizes.items()}
    for maps in block_maps:
        for f in _MATRICES:
            inside[f][maps[f]] = True
    fields, positions = [], []
    for f in _MATRICES:
        pos = np.flatnonzero(~inside[f])
        fields.append(np.full(pos.size, _IN.index(f)))
        positions.append(pos)
    return np.concatenate(fields).astype(np.int32), np.concatenate(positions).astype(np.int32)


class SplitSolvers:
    """K block solvers and the C object that gathers their QPs, solves them and scatters the solutions
    (``riccati_split.c``); it owns every array the C side reads.

    load(shape) -> (library, build time [s]) of the riccati solver for shape (N, nx_b, nu_b, 0, soft_x, soft_h);
    create(library, shape) -> a solver object of that library (0 on allocation failure)."""

    def __init__(
        self,
        load: Callable[[tuple[int, ...]], tuple[ctypes.CDLL, float]],
        create: Callable[[ctypes.CDLL, tuple[int, ...]], int],
        *,
        N: int,
        nx: int,
        nu: int,
        soft_x: bool,
        soft_h: bool,
        blocks: StageBlocks,
    ) -> None:
        self.build_s, libraries, self.subs = 0.0, {}, []
        K = blocks.count
        bin_arrays, gmaps, block_maps = [[] for _ in _IN], [[] for _ in _IN], []
        bout_arrays, smaps = [[] for _ in _OUT], [[] for _ in _OUT]
        for xs, us in zip(blocks.x, blocks.u, strict=True):
            shape = (N, len(xs), len(us), 0, int(soft_x), int(soft_h))
            if shape not in libraries:
                libraries[shape], built = load(shape)
                self.build_s += built
            so = libraries[shape]
            ptr = create(so, shape)
            if not ptr:
                raise SolverError("riccati", "block solver allocation failed", "reduce the problem size")
            self.subs.append((so, Handle(so, ptr, so.gp_ric_free)))
            maps_in, maps_out = field_maps(N, nx, nu, soft_x, xs, us)
            block_maps.append(maps_in)
            ins = [np.zeros(max(1, maps_in[f].size)) for f in _IN]
            outs = [np.zeros(max(1, maps_out[o].size)) for o in _OUT]
            for f, a in enumerate(ins):
                bin_arrays[f].append(a)
                gmaps[f].append(maps_in[_IN[f]].astype(np.int32))
            for o, a in enumerate(outs):
                bout_arrays[o].append(a)
                smaps[o].append(maps_out[_OUT[o]].astype(np.int32))
            idx = [np.zeros(1, dtype=np.int32) for _ in range(3)]  # riccati reads no index arrays
            keep = (
                (_DP * len(ins))(*[dptr(a) for a in ins]),
                (_IP * 3)(*[iptr(a) for a in idx]),
                (_DP * len(outs))(*[dptr(a) for a in outs]),
            )
            so.gp_ric_bind(ptr, *keep)
            self.subs[-1] += (ins, outs, idx, keep)
        self.so = so = next(iter(libraries.values()))
        flat = lambda lists: [a for per_field in lists for a in per_field]  # noqa: E731 - [f * K + b]
        self._arrays = (flat(bin_arrays), flat(gmaps), flat(bout_arrays), flat(smaps))
        bin_p = (_DP * (len(_IN) * K))(*[dptr(a) for a in self._arrays[0]])
        gmap_p = (_IP * (len(_IN) * K))(*[iptr(a) for a in self._arrays[1]])
        glen = np.array([a.size for a in self._arrays[1]], dtype=np.int32)
        bout_p = (_DP * (len(_OUT) * K))(*[dptr(a) for a in self._arrays[2]])
        smap_p = (_IP * (len(_OUT) * K))(*[iptr(a) for a in self._arrays[3]])
        slen = np.array([a.size for a in self._arrays[3]], dtype=np.int32)
        sub_p = (_VP * K)(*[h.ptr for _, h, *_ in self.subs])
        solve_p = (_VP * K)(*[ctypes.cast(s.gp_ric_solve, _VP) for s, *_ in self.subs])
        check_f, check_pos = coupling_entries(N, nx, nu, block_maps)
        self._keep = (bin_p, gmap_p, glen, bout_p, smap_p, slen, sub_p, solve_p, check_f, check_pos)
        create_split = so.gp_split_create
        create_split.restype = _VP
        create_split.argtypes = [ctypes.c_int, _VP, _VP, _VP, _VP, _IP, _VP, _VP, _IP, ctypes.c_int, _IP, _IP]
        self.ptr = create_split(
            K,
            ctypes.cast(sub_p, _VP),
            ctypes.cast(solve_p, _VP),
            ctypes.cast(bin_p, _VP),
            ctypes.cast(gmap_p, _VP),
            iptr(glen),
            ctypes.cast(bout_p, _VP),
            ctypes.cast(smap_p, _VP),
            iptr(slen),
            int(check_f.size),
            iptr(check_f),
            iptr(check_pos),
        )
        if not self.ptr:
            raise SolverError("riccati", "split solver allocation failed", "reduce the problem size")
        so.gp_split_bind.argtypes = [_VP, ctypes.POINTER(_DP), ctypes.POINTER(_IP), ctypes.POINTER(_DP)]
        so.gp_split_solve.restype, so.gp_split_solve.argtypes = ctypes.c_int, [_VP, ctypes.c_uint, _IP, _DP]
        so.gp_split_free.argtypes = [_VP]
