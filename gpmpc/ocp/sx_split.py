"""One large SX function as a chain of smaller ones, so that its generated C compiles in a fraction of the time.

gcc's register allocation grows faster than linearly with the length of one straight-line C function: the UR10e
NMPC's fused stage function (52 000 instructions) takes 33 s at -O2, its two halves 17 s together. :func:`split_sx`
cuts the function's algorithm (its instruction list, in evaluation order) into consecutive segments of at most
``max_instructions`` operations. Segment j is an SX function of the original inputs and of the values that segments
0..j-1 pass on (one vector each, handed over by pointer in the generated code); the last segment writes every
output. Each instruction is rebuilt with the same operation on the same operands, so the segments evaluate exactly
the operations of the original, in the same order.

Symbols: n (instructions of the function), K (segments), E_j (values segment j computes that later segments read).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

_NO_OPERANDS = (ca.OP_INPUT, ca.OP_CONST)


def segment_count(fn: ca.Function, max_instructions: int | None) -> int:
    """K: the number of segments of at most ``max_instructions`` operations (1 = no split; None or 0 = never)."""
    if not max_instructions or not fn.is_a("SXFunction"):
        return 1
    return _count(_op_codes(fn), max_instructions)


def split_sx(fn: ca.Function, max_instructions: int | None) -> ca.Function:
    """An MX function equal to the SX function ``fn`` (same inputs, outputs and names) that calls K segment
    functions in sequence (see the module docstring); ``fn`` itself when K = 1 or it holds calls or free
    parameters, which a segment could not rebuild."""
    if not max_instructions or not fn.is_a("SXFunction") or fn.has_free():
        return fn
    ops = _op_codes(fn)
    k = _count(ops, max_instructions)
    if k == 1 or ca.OP_CALL in ops:
        return fn
    segments = _build_segments(fn, ops, k)
    args = [ca.MX.sym(fn.name_in(j), fn.sparsity_in(j)) for j in range(fn.n_in())]
    passed: list[ca.MX] = []
    for seg in segments[:-1]:
        passed.append(seg(*args, *passed))
    outs = segments[-1].call([*args, *passed])
    return ca.Function(fn.name(), args, outs, fn.name_in(), fn.name_out())


def _op_codes(fn: ca.Function) -> list[int]:
    return [fn.instruction_id(i) for i in range(fn.n_instructions())]


def _is_operation(op: int) -> bool:
    return op not in (*_NO_OPERANDS, ca.OP_OUTPUT)


def _count(ops: list[int], max_instructions: int) -> int:
    return max(1, math.ceil(sum(map(_is_operation, ops)) / int(max_instructions)))


def _build_segments(fn: ca.Function, ops: list[int], k: int) -> list[ca.Function]:
    n = len(ops)
    operands = [fn.instruction_input(i) for i in range(n)]
    targets = [fn.instruction_output(i) for i in range(n)]
    # each instruction's segment: K equal shares of the operations; every output is written by the last segment
    op_at = [i for i in range(n) if _is_operation(ops[i])]
    starts = [op_at[len(op_at) * j // k] for j in range(1, k)]
    seg_of, j = [], 0
    for i in range(n):
        while j < k - 1 and i >= starts[j]:
            j += 1
        seg_of.append(k - 1 if ops[i] == ca.OP_OUTPUT else j)
    # the instruction whose value each operand reads (work slots are reused, so resolve them in order)
    current: dict[int, int] = {}
    reads: list[list[int]] = []
    for i in range(n):
        reads.append([] if ops[i] in _NO_OPERANDS else [current[s] for s in operands[i]])
        if ops[i] != ca.OP_OUTPUT:
            current[targets[i][0]] = i
    passed_on: list[dict[int, int]] = [{} for _ in range(k)]  # E_j: instruction -> position in segment j's vector
    for i in range(n):
        for v in reads[i]:
            if seg_of[v] != seg_of[i] and ops[v] not in _NO_OPERANDS:
                passed_on[seg_of[v]].setdefault(v, len(passed_on[seg_of[v]]))
    inputs = [ca.SX.sym(fn.name_in(j), fn.sparsity_in(j)) for j in range(fn.n_in())]
    plan = _Plan(fn, ops, operands, targets, seg_of, reads, passed_on)
    return [_segment(plan, inputs, j, k) for j in range(k)]


@dataclass
class _Plan:
    """The algorithm of ``fn`` by instruction: op code, operands (work slots), targets, segment, the instructions
    whose values it reads, and per segment the values it passes on (E_j: instruction -> position)."""

    fn: ca.Function
    ops: list[int]
    operands: list[list[int]]
    targets: list[list[int]]
    seg_of: list[int]
    reads: list[list[int]]
    passed_on: list[dict[int, int]]


def _segment(plan: _Plan, inputs: list[ca.SX], j: int, k: int) -> ca.Function:
    """Segment j: (inputs, E_0, .., E_{j-1}) -> E_j, or -> the outputs of ``fn`` for the last one."""
    fn, ops, operands = plan.fn, plan.ops, plan.operands
    received = [ca.SX.sym(f"e{b}", len(plan.passed_on[b])) for b in range(j)]
    value = {v: received[b][p] for b in range(j) for v, p in plan.passed_on[b].items()}

    def leaf(v: int) -> ca.SX:
        if v not in value:  # an input or constant, read (made) where it is first used
            if ops[v] == ca.OP_INPUT:
                value[v] = inputs[operands[v][0]].nz[operands[v][1]]
            else:
                value[v] = ca.SX(fn.instruction_constant(v))
        return value[v]

    out_nz = [[ca.SX(0)] * fn.nnz_out(o) for o in range(fn.n_out())]
    for i in (i for i in range(len(ops)) if plan.seg_of[i] == j and ops[i] not in _NO_OPERANDS):
        if ops[i] == ca.OP_OUTPUT:
            out_nz[plan.targets[i][0]][plan.targets[i][1]] = leaf(plan.reads[i][0])
        else:
            a = [leaf(v) for v in plan.reads[i]]
            value[i] = ca.SX.binary(ops[i], a[0], a[1]) if len(a) == 2 else ca.SX.unary(ops[i], a[0])
    if j < k - 1:
        outs = [ca.vertcat(*[value[v] for v in plan.passed_on[j]])]  # positions are in insertion order
    else:
        outs = [ca.SX(fn.sparsity_out(o), ca.vertcat(*out_nz[o])) for o in range(fn.n_out())]
    return ca.Function(f"{fn.name()}_part{j}", [*inputs, *received], outs)
