"""C code generation of CasADi functions, compiled with a C compiler and cached on disk.

A function is generated to C (``casadi.CodeGenerator``), compiled into a shared library
(``<compiler> <flags> -fPIC``, its large functions as translation units of their own compiled in parallel,
:mod:`gpmpc.ocp.c_units`) and loaded with ``casadi.external``. The library is cached
under ``cache_dir`` with a file name keyed by a SHA-256 hash of the function's serialisation, the
CasADi version, the compiler and its flags, so an unchanged OCP is compiled once (tests and CI reuse
it) and any change of the OCP (weights inside the function, horizon, dynamics) or of the flags
rebuilds it; a cached library is loaded only when verified (:mod:`gpmpc.ocp.build_cache`: owner-only
folder, digest recorded at build time, allow-listed compiler and flags). Without a compiler the CasADi
virtual machine is used, with a logged warning.
"""

from __future__ import annotations

import hashlib
import logging
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from gpmpc.errors import ConfigError
from gpmpc.ocp.build_cache import BuildSteps, build_once, cache_dir, check_toolchain, native_target
from gpmpc.ocp.c_units import split_units

log = logging.getLogger(__name__)

#: Defaults of :func:`codegen_settings`: enabled (generate C, else CasADi VM), cache_dir (library
#: cache; None = per-user, see :func:`gpmpc.ocp.build_cache.default_cache_dir`), compiler (a C compiler's
#: name or path), flags (optimisation flags; -fPIC -shared are always added; -march=native: this CPU's vector and FMA
#: instructions, with what it resolves to in the cache key), timeout_s (compiler wall-time
#: limit [s]).
DEFAULT_CODEGEN_SETTINGS: dict = {
    "enabled": False,
    "cache_dir": None,
    "compiler": "gcc",
    "flags": ["-O2", "-march=native"],
    "timeout_s": 600.0,
    # Generated code maps (loops over one copy of) every stage function whose N inlined copies would exceed this
    # many instructions; the VM path inlines up to gpmpc.ocp.stagefns.INLINE_LIMIT. Inlined C of the space
    # manipulator's NMPC (2 x 20 copies of its forward-dynamics Jacobian) took gcc 142 s.
    "inline_limit": 20_000,
    # A mapped stage function of more operations than this is generated as a chain of smaller C functions
    # (gpmpc.ocp.sx_split; the same operations, the same results): the UR10e NMPC's 52 000-operation stage took
    # gcc -O2 32.7 s whole and 17.8 s in two parts (cold cache, gpmpc bench solver), its call about 13 us slower
    # (4 %, timed alone); null = never split.
    "split_instructions": 30_000,
    # A generated C function of more lines than this is compiled as a translation unit of its own, all units at once
    # on the CPUs this process may use (gpmpc.ocp.c_units; the same operations, bit-identical here): the UR10e NMPC's
    # two 27 000-line stage parts compile side by side; null = one unit.
    "unit_lines": 5_000,
}


def codegen_settings(settings: bool | Mapping | None, field: str = "codegen") -> dict:
    """Normalise the ``codegen`` knob: a bool (enabled or not) or a mapping of
    :data:`DEFAULT_CODEGEN_SETTINGS` keys; None = defaults (disabled)."""
    out = dict(DEFAULT_CODEGEN_SETTINGS)
    out["flags"] = list(out["flags"])
    if settings is None:
        return out
    if isinstance(settings, bool):
        out["enabled"] = settings
        return out
    if not hasattr(settings, "items"):
        raise ConfigError(field, f"expected true/false or a mapping, got {settings!r}", "e.g. codegen: {enabled: true}")
    for key, value in settings.items():
        key = str(key)
        if key not in out:
            raise ConfigError(f"{field}.{key}", "unknown code-generation setting", f"use one of {sorted(out)}")
        out[key] = [str(f) for f in value] if key == "flags" else value
    out["enabled"] = bool(out["enabled"])
    for key, example in (("split_instructions", "30000"), ("unit_lines", "5000")):
        value = out[key]
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ConfigError(
                f"{field}.{key}", f"expected a positive integer or null, got {value!r}", f"e.g. {example}"
            )
    return out


def unit_layout(unit_lines: int | None) -> str:
    """The translation-unit layout of a build (``codegen.unit_lines``) as it enters :func:`cache_key`."""
    return f"unit_lines={unit_lines}"


@dataclass
class CompiledFunction:
    """Result of :func:`compile_function`: fn (the external function, or the input function on the
    VM fallback), compiled (True when fn runs generated C), cached (library reused from the cache),
    compile_s (generation + compilation wall time of THIS call [s], 0 when cached), path (library
    path, None on the fallback)."""

    fn: ca.Function
    compiled: bool
    cached: bool
    compile_s: float
    path: Path | None


def cache_key(fn: ca.Function, compiler: str, flags: list[str], native: str = "", layout: str = "") -> str:
    """Hex SHA-256 over the function's serialisation, the CasADi version, compiler, flags, ``native`` (what
    -march=native means on this machine, :func:`gpmpc.ocp.build_cache.native_target`) and ``layout`` (how the C
    file is cut into translation units)."""
    h = hashlib.sha256()
    for part in (fn.serialize(), ca.__version__, compiler, " ".join(flags), native, layout):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


def compile_function(fn: ca.Function, settings: bool | Mapping | None = True) -> CompiledFunction:
    """Generate, compile and load ``fn`` (see the module docstring); returns the VM function
    unchanged when code generation is disabled or no compiler is found (warning logged)."""
    cfg = codegen_settings(settings)
    if not cfg["enabled"]:
        return CompiledFunction(fn, False, False, 0.0, None)
    flags = list(cfg["flags"])
    compiler = check_toolchain(str(cfg["compiler"]), flags)
    if not compiler:
        log.warning(
            "codegen: compiler %r not found; using the CasADi virtual machine for %s", cfg["compiler"], fn.name()
        )
        return CompiledFunction(fn, False, False, 0.0, None)
    cache = cache_dir(cfg["cache_dir"])
    key = cache_key(fn, str(cfg["compiler"]), flags, native_target(compiler, flags), unit_layout(cfg["unit_lines"]))
    lib = cache / f"{fn.name()}_{key}.so"
    t0 = time.perf_counter()
    src = f"{fn.name()}.c"

    def command(tmp: Path) -> BuildSteps:
        cg = ca.CodeGenerator(src, {"with_header": False})
        cg.add(fn)
        cg.generate(str(tmp) + os.sep)
        units = split_units((tmp / src).read_text(), fn.name(), cfg["unit_lines"])
        sources = [tmp / src] if len(units) == 1 else [tmp / f"unit{k}.c" for k in range(len(units))]
        if len(units) > 1:  # one unit is the generated file itself
            for path, text in zip(sources, units, strict=True):
                path.write_text(text)
        objects = [str(path.with_suffix(".o")) for path in sources]
        longest_first = sorted(range(len(units)), key=lambda k: -len(units[k]))
        compiles = tuple((compiler, *flags, "-fPIC", "-c", str(sources[k]), "-o", objects[k]) for k in longest_first)
        link = (compiler, *flags, "-fPIC", "-shared", *objects, "-o", str(tmp / "out.so"), "-lm")
        return BuildSteps(compiles, link)

    cached = not build_once(
        lib,
        command,
        timeout_s=float(cfg["timeout_s"]),
        what=fn.name(),
        fix="check codegen.compiler/flags or set codegen.enabled: false",
    )
    ext = ca.external(fn.name(), str(lib))
    dt = 0.0 if cached else time.perf_counter() - t0
    log.debug("codegen: %s %s (%.2f s)", fn.name(), "reused" if cached else "compiled", dt)
    return CompiledFunction(ext, True, cached, dt, lib)
