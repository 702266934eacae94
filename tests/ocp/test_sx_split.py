"""A large SX function as a chain of segments (gpmpc/ocp/sx_split.py): the same operations, the same outputs."""

from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.errors import ConfigError
from gpmpc.ocp.codegen import codegen_settings, compile_function
from gpmpc.ocp.sx_split import segment_count, split_sx


def _random_function(seed: int, n_ops: int = 60) -> ca.Function:
    """A seeded random SX function with a dense, a sparse, an empty and a constant output and one that is an input."""
    rng = np.random.default_rng(seed)
    x, y = ca.SX.sym("x", 4), ca.SX.sym("y", ca.Sparsity.lower(3))
    pool = [x[i] for i in range(4)] + [y.nz[i] for i in range(y.nnz())]
    for _ in range(n_ops):
        a, b = (pool[int(i)] for i in rng.integers(0, len(pool), 2))
        kind = int(rng.integers(0, 8))
        new = [
            a + b,
            a * b,
            a - 0.5 * b,
            a / (1.5 + ca.sin(b)),
            ca.cos(a) * b,
            ca.fmax(a, b),
            ca.if_else(a > b, a, -b),
            ca.tanh(a) + ca.sqrt(1 + b * b),
        ][kind]
        pool.append(new)
    late = pool[-12:]
    lower = ca.SX(ca.Sparsity.lower(3), ca.vertcat(*late[:6]))
    return ca.Function(
        "rand",
        [x, y],
        [ca.vertcat(*late[6:]), lower, ca.SX(2, 0), ca.SX(ca.DM([1.5, -2.0])), x[2]],
        ["x", "y"],
        ["dense", "lower", "empty", "const", "copy"],
    )


def _operations(fn: ca.Function) -> int:
    skip = (ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST)
    return sum(fn.instruction_id(i) not in skip for i in range(fn.n_instructions()))


def _evaluate(fn: ca.Function, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    args = [ca.DM(fn.sparsity_in(j), rng.uniform(-2, 2, fn.nnz_in(j))) for j in range(fn.n_in())]
    return [np.asarray(ca.densify(o)) for o in fn.call(args)]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), max_instructions=st.integers(1, 80))
def test_the_chain_computes_what_the_function_computes(seed, max_instructions):
    fn = _random_function(seed)
    chained = split_sx(fn, max_instructions)
    k = segment_count(fn, max_instructions)
    assert k == max(1, -(-_operations(fn) // max_instructions))
    if k > 1:
        assert chained.is_a("MXFunction") and chained.name() == fn.name()
        assert chained.name_in() == fn.name_in() and chained.name_out() == fn.name_out()
        segments = [
            chained.instruction_MX(i).which_function()
            for i in range(chained.n_instructions())
            if chained.instruction_id(i) == ca.OP_CALL
        ]
        assert len(segments) == k
        assert all(_operations(s) <= max_instructions + 1 for s in segments)
        # the same operations, each once: no re-association, no duplicated work
        assert sum(_operations(s) for s in segments) == _operations(fn)
    for j in range(fn.n_out()):
        assert chained.sparsity_out(j) == fn.sparsity_out(j)
    for got, want in zip(_evaluate(chained, seed), _evaluate(fn, seed), strict=True):
        np.testing.assert_array_equal(got, want)


def test_functions_it_cannot_rebuild_are_returned_unchanged():
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p")
    free = ca.Function("free", [x], [ca.sin(x) * p + x * x * x], {"allow_free": True})
    assert split_sx(free, 1) is free
    mx = ca.MX.sym("x", 2)
    f_mx = ca.Function("m", [mx], [ca.sin(mx) * 2])
    assert split_sx(f_mx, 1) is f_mx
    small = _random_function(0)
    assert split_sx(small, 10_000) is small and split_sx(small, None) is small


def test_split_instructions_setting_is_checked():
    assert codegen_settings({"split_instructions": None})["split_instructions"] is None
    assert codegen_settings({"split_instructions": 500})["split_instructions"] == 500
    for bad in (0, -3, "many", True, 2.5):
        with pytest.raises(ConfigError, match="codegen.split_instructions"):
            codegen_settings({"split_instructions": bad})


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_the_generated_chain_equals_the_function(tmp_path):
    """The chain in generated C (segments as separate C functions in one library) gives the VM's outputs."""
    fn = _random_function(7, n_ops=200)
    chained = split_sx(fn, 40)
    built = compile_function(chained, {"enabled": True, "cache_dir": str(tmp_path / "cg")})
    assert built.compiled
    for got, want in zip(_evaluate(built.fn, 3), _evaluate(fn, 3), strict=True):
        np.testing.assert_array_equal(got, want)
