"""Generated C as several translation units (gpmpc/ocp/c_units.py): the same functions, compiled side by side."""

from __future__ import annotations

import ctypes
import platform
import re
import shutil

import casadi as ca
import numpy as np
import pytest

from gpmpc.errors import ConfigError
from gpmpc.ocp.c_units import split_units
from gpmpc.ocp.codegen import codegen_settings, compile_function
from gpmpc.ocp.sx_split import split_sx
from tests.ocp.test_sx_split import _evaluate, _random_function

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
_DEFINITIONS = re.compile(r"^static int casadi_f\d+\(", re.M)


def _chained() -> ca.Function:
    """An MX function calling five SX segments of a seeded random function (each a generated C function)."""
    return split_sx(_random_function(11, n_ops=400), 90)


def _source(fn: ca.Function, tmp_path) -> str:
    cg = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
    cg.add(fn)
    cg.generate(str(tmp_path) + "/")
    return (tmp_path / f"{fn.name()}.c").read_text()


def _lines_of_functions(source: str) -> list[int]:
    lines = source.split("\n")
    starts = [i for i, line in enumerate(lines) if _DEFINITIONS.match(line)]
    return [lines.index("}", i + 1) - i for i in starts]


def test_long_functions_get_units_of_their_own(tmp_path):
    fn = _chained()
    source = _source(fn, tmp_path)
    min_lines = 30
    lengths = _lines_of_functions(source)
    units = split_units(source, fn.name(), min_lines)
    # the segments are long; the MX function calling them stays in the main unit however long
    assert 1 < len(units) <= 1 + sum(n > min_lines for n in lengths)
    main, parts = units[0], units[1:]
    assert len(_DEFINITIONS.findall(main)) == len(lengths) - len(parts)
    for k, part in enumerate(parts, start=1):
        assert len(_DEFINITIONS.findall(part)) == 1  # its function, still of internal linkage
        assert not re.search(r"^CASADI_SYMBOL_EXPORT ", part, re.M)  # no exported definition
        assert f"#define CODEGEN_PREFIX rand_unit{k}_" in part
    # the exports, the entry point included, exist once: in the main unit
    assert main.count("CASADI_SYMBOL_EXPORT int rand(") == 1
    assert sum(u.count("rand_casadi_version(") for u in units) == 1


def test_files_without_the_generated_layout_are_one_unit(tmp_path):
    source = _source(_chained(), tmp_path)
    assert split_units(source, "rand", None) == [source]
    assert split_units(source, "rand", 10**9) == [source]  # nothing long enough
    plain = "int f(int x) {\n  return x;\n}\n"
    assert split_units(plain, "f", 1) == [plain]
    no_prefix_switch = source.replace("#ifdef CASADI_CODEGEN_PREFIX", "#if 1")
    assert split_units(no_prefix_switch, "rand", 30) == [no_prefix_switch]
    cut = source[: source.index("static int casadi_f1(")] + source[source.index("static int casadi_f1(") :][:300]
    assert split_units(cut, "rand", 1) == [cut]  # a function that never ends


@needs_gcc
def test_the_units_build_a_library_that_computes_the_same(tmp_path):
    fn = _chained()
    cache = str(tmp_path / "cg")
    whole = compile_function(fn, {"enabled": True, "cache_dir": cache, "unit_lines": None})
    units = compile_function(fn, {"enabled": True, "cache_dir": cache, "unit_lines": 30})
    assert whole.compiled and units.compiled and whole.path != units.path  # the layout is part of the cache key
    for seed in range(5):
        for got, want in zip(_evaluate(units.fn, seed), _evaluate(whole.fn, seed), strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)
    lib = ctypes.CDLL(str(units.path))
    assert hasattr(lib, "rand") and hasattr(lib, "rand_work")
    assert not hasattr(lib, "gpmpc_rand_casadi_f1")  # the entries between the units are hidden


@needs_gcc
@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"), reason="-mno-fma is an x86 flag")
def test_without_fused_multiply_adds_the_units_compute_bit_for_bit_the_same(tmp_path):
    """Where the compiler may not fuse multiply-adds (whose placement can follow its internal numbering), the split
    build evaluates exactly the whole file's operations."""
    fn = _chained()
    flags = ["-O2", "-march=native", "-mno-fma"]
    builds = [
        compile_function(fn, {"enabled": True, "cache_dir": str(tmp_path / "cg"), "flags": flags, "unit_lines": n})
        for n in (None, 30)
    ]
    for seed in range(5):
        for got, want in zip(_evaluate(builds[1].fn, seed), _evaluate(builds[0].fn, seed), strict=True):
            np.testing.assert_array_equal(got, want)


def test_unit_lines_setting_is_checked():
    assert codegen_settings({"unit_lines": None})["unit_lines"] is None
    assert codegen_settings({})["unit_lines"] == 5000
    for bad in (0, -1, "long", True, 1.5):
        with pytest.raises(ConfigError, match="codegen.unit_lines"):
            codegen_settings({"unit_lines": bad})
