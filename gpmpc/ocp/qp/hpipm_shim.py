"""The C layer of the HPIPM back end (``hpipm_shim.c``): built once into the codegen cache against the libhpipm that
ships with CasADi, loaded with ctypes (:func:`load_shim`), and the owner of its solver object (:class:`Handle`)."""

from __future__ import annotations

import ctypes
import hashlib
import time
from collections.abc import Callable, Mapping
from pathlib import Path

import casadi as ca
import numpy as np

from gpmpc.errors import SolverError
from gpmpc.ocp.build_cache import build_once, cache_dir, check_toolchain, verified

BUILD_KEYS = ("cache_dir", "compiler", "flags")  # shim build (from RTISolver's codegen settings)
_SHIM = Path(__file__).with_name("hpipm_shim.c")
#: the one-call RTI phases (gpmpc.ocp.qp.native_glue: the feedback and the QP gather; gpmpc.ocp.native_prepare: the
#: whole preparation), compiled into this layer and into the riccati solver
GLUE_SOURCES = (Path(__file__).with_name("native_glue.c"), Path(__file__).with_name("prepare_glue.c"))


def native_available(build: Mapping | None = None) -> bool:
    """True when the C layer can be built (a compiler is found) or is cached and verified."""
    cfg = _build_settings(build)
    return bool(check_toolchain(str(cfg["compiler"]), cfg["flags"])) or verified(_library_path(cfg))


def _build_settings(build: Mapping | None) -> dict:
    out = {"cache_dir": None, "compiler": "gcc", "flags": ["-O2"]}
    out.update({k: v for k, v in dict(build or {}).items() if k in BUILD_KEYS})
    out["flags"] = [str(f) for f in out["flags"]]
    return out


def _casadi_lib_dir() -> Path:
    return Path(ca.__file__).parent


def library_key(*parts: str) -> str:
    """24 hex digits of the SHA-256 of ``parts`` (NUL-separated): the cache key of a compiled C layer."""
    h = hashlib.sha256()
    for part in parts:
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


def _library_path(cfg: dict) -> Path:
    flags = " ".join(cfg["flags"])
    sources = _SHIM.read_text() + "".join(f.read_text() for f in GLUE_SOURCES)
    key = library_key(sources, ca.__version__, str(cfg["compiler"]), flags, str(_casadi_lib_dir()))
    return cache_dir(cfg["cache_dir"]) / f"hpipm_shim_{key}.so"


def load_solver_library(
    lib: Path,
    compiler: str,
    compiler_name: str,
    command: Callable[[Path], list[str]],
    *,
    solver: str,
    what: str,
    fix: str,
    no_compiler_fix: str,
    prefix: str,
    create_argtypes: list,
) -> tuple[ctypes.CDLL, float]:
    """A C solver layer with the shim interface (``<prefix>_create`` returning the solver object, ``_bind``,
    ``_solve``, ``_free`` as in hpipm_shim.c): built into ``lib`` by ``command`` unless the cache holds a verified
    build, loaded, its functions declared (``compiler``: the resolved compiler, empty when ``compiler_name`` was not
    found). Returns (library, build time [s], 0 when cached)."""
    t0 = time.perf_counter()
    built = 0.0
    if not verified(lib):
        if not compiler:
            raise SolverError(solver, f"compiler {compiler_name!r} not found for {what}", no_compiler_fix)
        if build_once(lib, command, timeout_s=120.0, what=what, fix=fix):
            built = time.perf_counter() - t0
    so = ctypes.CDLL(str(lib))
    vp, ip, dp = ctypes.c_void_p, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)
    create, bind, solve, free = (getattr(so, f"{prefix}_{f}") for f in ("create", "bind", "solve", "free"))
    create.restype, create.argtypes = vp, create_argtypes
    bind.argtypes = [vp, ctypes.POINTER(dp), ctypes.POINTER(ip), ctypes.POINTER(dp)]
    solve.restype, solve.argtypes = ctypes.c_int, [vp, ctypes.c_uint, ip, dp]
    free.argtypes = [vp]
    return so, built


def load_shim(build: Mapping | None = None) -> tuple[ctypes.CDLL, float]:
    """The compiled C layer (built into the codegen cache on first use) and the build time [s] (0 when cached)."""
    cfg = _build_settings(build)
    libdir = _casadi_lib_dir()

    def command(tmp: Path) -> list[str]:
        return [
            compiler,
            *cfg["flags"],
            "-fPIC",
            "-shared",
            str(_SHIM),
            *[str(f) for f in GLUE_SOURCES],
            "-o",
            str(tmp / "out.so"),
            f"-L{libdir}",
            "-lhpipm",
            "-lblasfeo",
            f"-Wl,-rpath,{libdir}",
            "-lm",
        ]

    compiler = check_toolchain(str(cfg["compiler"]), cfg["flags"])
    ip, dp = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)
    return load_solver_library(
        _library_path(cfg),
        compiler,
        str(cfg["compiler"]),
        command,
        solver="hpipm",
        what="the HPIPM C layer",
        fix="check codegen.compiler/flags or use qp_solver: hpipm_casadi",
        no_compiler_fix="install gcc or use qp_solver: hpipm_casadi",
        prefix="gp_hpipm",
        create_argtypes=[ctypes.c_int, *[ip] * 8, dp],
    )


def iptr(a: np.ndarray) -> ctypes._Pointer:
    """``int *`` to the data of an int32 array (the array must outlive the pointer)."""
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_int))


def dptr(a: np.ndarray) -> ctypes._Pointer:
    """``double *`` to the data of a float64 array (the array must outlive the pointer)."""
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class Handle:
    """Owns a C solver object, freed with the adapter by ``free`` (a ctypes function of the library ``so``, which
    this handle keeps loaded)."""

    def __init__(self, so: ctypes.CDLL, ptr: int, free) -> None:
        self.so, self.ptr, self.free = so, ptr, free

    def __del__(self) -> None:
        if self.ptr:
            self.free(self.ptr)
            self.ptr = None
