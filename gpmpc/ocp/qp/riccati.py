"""Our own interior-point QP core: a Riccati recursion generated for the OCP's dimensions (back end ``riccati``).

The C solver (``riccati_ipm.c``: the interior-point method, ``riccati_lq.c``: the Riccati recursion,
``riccati_blocks.c``: the same recursion block by block for QPs whose stage variables split into independent groups
(option ``split``, :mod:`gpmpc.ocp.qp.riccati_blocks`), ``riccati_io.c``: data in and out, ``riccati_ipm.h``: shared
definitions and the dense kernels) is a primal-dual interior-point method
(Mehrotra predictor-corrector) whose Newton systems are solved by the classical Riccati recursion of the
stage-structured QP, with soft constraints eliminated row by row (the header of ``riccati_ipm.c`` has the equations).
It is compiled once per OCP shape (N, nx, nu, path rows, soft flags) with the sizes as constants, so every loop has a
fixed trip count and the compiler unrolls and vectorises it for this CPU (``-march=native`` by default; the cache key
holds the compiler's resolved target, so a cache shared between machines never loads a build for another CPU). The QP
is the one :class:`~gpmpc.ocp.qp.hpipm_native.HPIPMNativeBackend` passes to HPIPM, gathered from the generic arrays by
the same index maps, and the solution comes back in HPIPM's fields: this adapter differs from that one only in the C
layer.

Options (the ``hpipm`` settings mapping, :data:`DEFAULT_RICCATI_SETTINGS`): HPIPM's keys with the same meaning
(``mode`` speed_abs stops on the complementarity measure alone, every other mode on all four residuals, the
stationarity one relative to max(1, the largest gradient entry); ``ric_alg`` only the classical recursion, 0 or -1)
plus the start and step rules of the interior-point method (:data:`~gpmpc.ocp.qp.hpipm_options.RICCATI_ONLY`).
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from gpmpc.errors import ConfigError, SolverError
from gpmpc.ocp import qp as _qp
from gpmpc.ocp.build_cache import cache_dir, check_toolchain, native_target
from gpmpc.ocp.qp.hpipm_native import HPIPMNativeBackend
from gpmpc.ocp.qp.hpipm_options import DEFAULT_NATIVE_SETTINGS
from gpmpc.ocp.qp.hpipm_shim import GLUE_SOURCES, dptr, iptr, library_key, load_solver_library
from gpmpc.ocp.qp.riccati_blocks import StageBlocks, single_block, stage_blocks
from gpmpc.ocp.qp.riccati_split import SplitSolvers

_DIR = Path(__file__).parent
_C_FILES = ("riccati_ipm.c", "riccati_lq.c", "riccati_blocks.c", "riccati_io.c", "riccati_split.c")
_SOURCES = (*(_DIR / f for f in _C_FILES), *GLUE_SOURCES)  # compiled together
_HEADERS = (_DIR / "riccati_ipm.h",)

#: options of the riccati back end: HPIPM's (hpipm_options.DEFAULT_NATIVE_SETTINGS) plus
#: mu0: complementarity t * lam of a cold start; t_min: smallest slack of a cold start (in the constraint's units);
#: tau: fraction of the step to the boundary; sigma: centring factor without pred_corr; flags: compiler flags of
#: the solver (added to the codegen flags; -march=native: this CPU's vector instructions); split: groups of states
#: and inputs that no stage matrix couples (riccati_blocks.py): "blocks" one small Riccati recursion each inside the
#: one interior-point method (the same iterates as without), "qps" where the QP's matrices are fixed one QP per
#: group with its own iterations (riccati_split.py; elsewhere as "blocks"), "none" the full recursion.
DEFAULT_RICCATI_SETTINGS: dict = {
    **DEFAULT_NATIVE_SETTINGS,
    "mu0": 1.0,
    "t_min": 1.0,
    "tau": 0.995,
    "sigma": 0.1,
    "flags": ["-O3", "-march=native"],
    "split": "blocks",
}
SPLIT_MODES = ("blocks", "qps", "none")


def riccati_available(build: Mapping | None = None) -> bool:
    """True when a C compiler for the solver is found."""
    b = dict(build or {})
    return bool(check_toolchain(str(b.get("compiler", "gcc")), [str(f) for f in b.get("flags", [])]))


class RiccatiBackend(HPIPMNativeBackend):
    """The OCP QP solved by ``riccati_ipm.c`` (module docstring); settings as for the HPIPM C-API back end, options
    :data:`DEFAULT_RICCATI_SETTINGS`."""

    name = "riccati"
    defaults = DEFAULT_RICCATI_SETTINGS
    # riccati_ipm.c: 1 iteration limit, 2 step too small, 3 non-finite or singular, 5 one of those within 100 x every
    # tolerance (the iterate is returned as an inaccurate solution); 6 (x_0 not fixed) raises in solve()
    statuses = {1: _qp.MAX_ITER_REACHED, 2: _qp.UNSOLVED, 3: _qp.UNSOLVED, 5: _qp.SOLVED_INACCURATE}

    def _check_options(self) -> None:
        o = self.options
        if int(o["ric_alg"]) not in (-1, 0):
            raise ConfigError("hpipm.ric_alg", "the riccati back end has the classical recursion only", "use 0 or -1")
        for key, lo, hi in (("tau", 0.0, 1.0), ("sigma", 0.0, 1.0)):
            if not lo < float(o[key]) < hi:
                raise ConfigError(f"hpipm.{key}", f"must lie in ({lo}, {hi}), got {o[key]}", f"e.g. {key}: 0.995")
        for key in ("mu0", "t_min", "res_g_max", "res_b_max", "res_d_max", "res_m_max"):
            if not float(o[key]) > 0.0:
                raise ConfigError(f"hpipm.{key}", f"must be > 0, got {o[key]}", f"e.g. {key}: 1.0")
        if int(o["iter_max"]) < 1 or int(o["warm_iter_max"]) < 1:
            raise ConfigError("hpipm.iter_max", "iteration limits must be >= 1", "e.g. iter_max: 100")
        if o["split"] not in SPLIT_MODES:
            raise ConfigError("hpipm.split", f"unknown split {o['split']!r}", f"use one of {', '.join(SPLIT_MODES)}")

    def __init__(self, settings: Mapping | None = None) -> None:
        s = dict(settings or {})
        #: the QP's stage matrices are the same at every solve (RTISolver: affine dynamics, constant cost Hessian)
        self.fixed_matrices = bool(s.pop("fixed_matrices", False))
        super().__init__(s)
        self.blocks, self.split_mode, self._split = single_block(self.nx, self.nu), "none", None

    def setup(self, P, q, A, l, u) -> float:
        """As the HPIPM adapter's, with the independent blocks of the stage variables found first (they shape the
        compiled solver; :mod:`gpmpc.ocp.qp.riccati_blocks`). ``split_mode``: "qps" (option "qps" with fixed stage
        matrices: one QP per block, :mod:`gpmpc.ocp.qp.riccati_split`), "recursion" (one QP, one Riccati recursion per
        block) or "none"."""
        self.blocks, self.split_mode = single_block(self.nx, self.nu), "none"
        if self.options["split"] != "none":
            self.blocks = stage_blocks(P, A, N=self.N, nx=self.nx, nu=self.nu, nh=self.nh)
            if self.blocks.count > 1:
                self.split_mode = "qps" if self.options["split"] == "qps" and self.fixed_matrices else "recursion"
        return super().setup(P, q, A, l, u)

    def _ipm_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The C solver's integer and double options (gp_ric_create)."""
        o = self.options
        opts_i = np.array(
            [
                int(o["iter_max"]),
                int(o["warm_start"]),
                int(o["warm_iter_max"]),
                int(o["pred_corr"]),
                int(str(o["mode"]) == "speed_abs"),
            ],
            dtype=np.int32,
        )
        opts_d = np.array(
            [float(o[k]) for k in ("res_g_max", "res_b_max", "res_d_max", "res_m_max", "mu0", "t_min", "tau", "sigma")]
        )
        return opts_i, opts_d

    def _create_native(self, dims: dict) -> tuple[ctypes.CDLL, int, str]:
        opts_i, opts_d = self._ipm_arrays()
        flags = [str(f) for f in self.options["flags"]]
        if self.split_mode == "qps":
            self._split = SplitSolvers(
                lambda shape: _load(self.build, shape, flags),
                lambda so, shape: so.gp_ric_create(*shape, iptr(opts_i), dptr(opts_d)),
                N=self.N,
                nx=self.nx,
                nu=self.nu,
                soft_x=self.soft_x,
                soft_h=self.soft_h,
                blocks=self.blocks,
            )
            self.build_s = self._split.build_s
            return self._split.so, self._split.ptr, "gp_split"
        so, self.build_s = _load(self.build, self._shape(), flags, self.blocks)
        ptr = so.gp_ric_create(*self._shape(), iptr(opts_i), dptr(opts_d))
        so.gp_ric_blocked.argtypes, so.gp_ric_blocked.restype = [ctypes.c_void_p], ctypes.c_int
        return so, ptr, "gp_ric"

    @property
    def split_active(self) -> bool:
        """True when the last solve split the QP by :attr:`blocks`: one QP per block ("qps"), or one Riccati
        recursion per block (False there when the stage matrices coupled two blocks, which ran the full one)."""
        if self.split_mode == "qps":
            return True
        return self.split_mode == "recursion" and bool(self._so.gp_ric_blocked(self._h.ptr))

    def _shape(self) -> tuple[int, ...]:
        return self.N, self.nx, self.nu, self.nh, int(self.soft_x), int(self.soft_h)

    def _finish(self, status: int, wall: float, x: np.ndarray, y: np.ndarray) -> _qp.QPResult:
        res = super()._finish(status, wall, x, y)
        if res.status_raw == 7:  # riccati_split.c: nothing solved
            raise SolverError(
                self.name,
                "the stage matrices couple blocks that are solved as separate QPs (they were independent at setup)",
                "set hpipm.split: blocks, or build the QP with RTISolver (which marks only constant matrices fixed)",
            )
        if res.status_raw == 6:  # the C solver checks it: nothing solved
            raise SolverError(
                self.name, "the initial-state rows must have l == u (x_0 fixed)", "build the QP with RTISolver"
            )
        return res


def _load(
    build: Mapping, shape: tuple[int, ...], own_flags: list[str], blocks: StageBlocks | None = None
) -> tuple[ctypes.CDLL, float]:
    """The solver compiled for ``shape`` (N, nx, nu, ng, soft_x, soft_g) and ``blocks`` (None: one), built into the
    codegen cache on first use, and the build time [s] (0 when cached)."""
    b = dict(build or {})
    compiler_name = str(b.get("compiler", "gcc"))
    check_toolchain(compiler_name, own_flags, flags_field="hpipm.hpipm.flags")  # the solver's own flags, by name
    flags = [*[str(f) for f in b.get("flags", [])], *own_flags]
    compiler = check_toolchain(compiler_name, flags)
    macros = [f"-D{k}={v}" for k, v in zip(("NN", "NX", "NU", "NG", "SOFTX", "SOFTG"), shape, strict=True)]
    macros += blocks.macros() if blocks is not None else []
    native = native_target(compiler, flags)
    texts = [f.read_text() for f in (*_SOURCES, *_HEADERS)]
    key = library_key(*texts, compiler_name, " ".join(flags), " ".join(macros), native)

    def command(tmp: Path) -> list[str]:
        src = [str(f) for f in _SOURCES]
        return [compiler, *flags, *macros, f"-I{_DIR}", "-fPIC", "-shared", *src, "-o", str(tmp / "out.so"), "-lm"]

    ip, dp = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)
    return load_solver_library(
        cache_dir(b.get("cache_dir")) / f"riccati_ipm_{key}.so",
        compiler,
        compiler_name,
        command,
        solver="riccati",
        what="the riccati QP solver",
        fix="check codegen.compiler/flags and hpipm.flags, or use qp_solver: hpipm",
        no_compiler_fix="install gcc or use qp_solver: hpipm or osqp",
        prefix="gp_ric",
        create_argtypes=[ctypes.c_int] * 6 + [ip, dp],
    )
