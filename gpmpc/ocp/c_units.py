"""A CasADi-generated C file as several translation units, so that the compiler builds its large functions in parallel.

gcc spends nearly all of a large generated file's compile time on its one or two largest functions (register
allocation of straight-line bodies of tens of thousands of lines), and one translation unit uses one core.
:func:`split_units` moves every generated function of more than ``min_lines`` lines into a translation unit of its
own; the main unit keeps everything else and calls the moved function through a declaration.

A moved function keeps its text, its internal linkage and its one call site: the part unit holds the preamble
(macros, helpers, constant data), the function unchanged and a small hidden wrapper the main unit calls. So gcc sees
the function as in the whole file (a local function with one caller, cloned without its unused parameters; the
helpers it calls keep their default visibility, so they are called, not inlined, as there) and compiles the same
operations; with gcc 12.2 -O2 -march=native the UR10e NMPC's stage function is bit-identical to the
single-unit build (measured; ``tests/ocp/test_c_units.py`` checks agreement to rounding on any compiler).

Layout of CasADi 3.x generated C relied on (a file without it is compiled as one unit): a preamble before the first
function; functions ``static int casadi_fK(const casadi_real** arg, ...) {`` that end at a line ``}`` in column 0;
internal names spelled through ``CASADI_PREFIX``, which a part re-prefixes (``CASADI_CODEGEN_PREFIX`` /
``CODEGEN_PREFIX``) so that its copies of the helpers do not clash with the main unit's.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass

_DEFINITION = re.compile(
    r"^static int (casadi_f\d+)(\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, casadi_real\* w, "
    r"int mem\)) \{$"
)
_CALLEE = re.compile(r"\bcasadi_f\d+\b")
_PREFIX_SWITCH = "#ifdef CASADI_CODEGEN_PREFIX"
_EXPORT = "CASADI_SYMBOL_EXPORT "
_CPP_CLOSE = ["#ifdef __cplusplus", '} /* extern "C" */', "#endif", ""]
_HIDDEN = [
    "#if defined(__GNUC__)",
    '#define GPMPC_UNIT_SYMBOL __attribute__((visibility("hidden")))',
    "#else",
    "#define GPMPC_UNIT_SYMBOL",
    "#endif",
]


@dataclass(frozen=True)
class _Function:
    name: str  # casadi_fK, the macro name the file uses
    parameters: str  # "(const casadi_real** arg, ..., int mem)"
    start: int  # index of the definition line
    end: int  # index of its closing "}" line


def split_units(source: str, stem: str, min_lines: int | None) -> list[str]:
    """The C ``source`` generated for the function ``stem`` as translation units: [main, part 1, ...], one part per
    generated function of more than ``min_lines`` lines that calls no other generated function; [source] when none
    qualifies, ``min_lines`` is None or 0, or the file does not have the layout of the module docstring."""
    if not min_lines:
        return [source]
    lines = source.split("\n")
    functions = _functions(lines)
    if not functions or _PREFIX_SWITCH not in lines[: functions[0].start]:
        return [source]
    moved = [f for f in functions if f.end - f.start > min_lines and not _calls_others(lines, f)]
    if not moved:
        return [source]
    preamble = list(_without_exports(lines[: functions[0].start]))
    main: list[str] = []
    parts: list[str] = []
    cursor = 0
    for k, f in enumerate(moved, start=1):
        entry = f"gpmpc_{stem}_{f.name}"  # the hidden name the main unit calls
        main += lines[cursor : f.start] + _HIDDEN * (k == 1)
        main += [f"#undef {f.name}", f"#define {f.name} {entry}", f"GPMPC_UNIT_SYMBOL int {entry}{f.parameters};"]
        cursor = f.end + 1
        wrapper = [f"GPMPC_UNIT_SYMBOL int {entry}{f.parameters} {{", f"  return {f.name}(arg, res, iw, w, mem);", "}"]
        unit_prefix = ["#define CASADI_CODEGEN_PREFIX", f"#define CODEGEN_PREFIX {stem}_unit{k}_"]
        part = unit_prefix + preamble + lines[f.start : f.end + 1] + _HIDDEN + wrapper + _CPP_CLOSE
        parts.append("\n".join(part))
    main += lines[cursor:]
    return ["\n".join(main), *parts]


def _functions(lines: list[str]) -> list[_Function]:
    out: list[_Function] = []
    i = 0
    while i < len(lines):
        m = _DEFINITION.match(lines[i])
        if m:
            try:
                end = lines.index("}", i + 1)
            except ValueError:
                return []
            out.append(_Function(m.group(1), m.group(2), i, end))
            i = end
        i += 1
    return out


def _calls_others(lines: list[str], f: _Function) -> bool:
    return any(_CALLEE.search(line) for line in lines[f.start + 1 : f.end])


def _without_exports(preamble: list[str]) -> Iterator[str]:
    """The preamble without its exported definitions (``CASADI_SYMBOL_EXPORT ...``: the main unit keeps them)."""
    skipping = False
    for line in preamble:
        if skipping:
            skipping = line != "}"
        elif line.startswith(_EXPORT):
            skipping = not line.rstrip().endswith("}")
        else:
            yield line
