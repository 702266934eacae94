"""The CasADi calls of the preparation phase, evaluated at the linearisation point (xb, ub) into ONE numpy array.

Outputs (views of :attr:`PrepBuffers.prep`, so one finiteness check covers a step): the dynamics linearisation
(c_i and the Jacobians A_i, B_i of eq. 3.13), the bound margins (chance constraints), the Gauss-Newton terms of the
residuals (eq. 3.15) and the linearised path constraints. One fused call computes all of them (CSE across the parts),
compiled when code generation is on; the separate functions serve setup and the unfused case.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from gpmpc.ocp.problem import OCP
from gpmpc.ocp.stagefns import (
    INLINE_LIMIT,
    constraint_function,
    fused_function,
    fused_stage_function,
    gauss_newton_function,
    linearisation_function,
)


class Buffered:
    """A casadi.Function called through its zero-copy buffer interface on fixed numpy arrays."""

    def __init__(self, fn: ca.Function, args: list[np.ndarray], results: list[np.ndarray]) -> None:
        self.args, self.results = args, results  # the memory must outlive the buffer
        self._buf, self._trigger = fn.buffer()
        for k, a in enumerate(args):
            self._buf.set_arg(k, memoryview(a))
        for k, r in enumerate(results):
            self._buf.set_res(k, memoryview(r))

    def __call__(self) -> None:
        self._trigger()


@dataclass
class PrepBuffers:
    """Views into the one preparation-output array ``prep`` (see the module docstring)."""

    prep: np.ndarray
    linbuf: np.ndarray  # [c (N nx), A (N nx nx), B (N nx nu)]
    lin_c: np.ndarray
    lin_jac: np.ndarray  # [A, B] in the buffer order of :func:`gpmpc.ocp.qp_assembly.constraint_matrix`
    lin_res: list[np.ndarray]
    margins: np.ndarray  # (N+1, nx); its own array when the margin hook is not a CasADi function
    gn_Hall: np.ndarray  # Gauss-Newton Hessian outputs: stage blocks, then H_N
    gn_g: np.ndarray  # (N, nx + nu) stage gradients
    gn_gN: np.ndarray  # (nx,) terminal gradient
    gn_res: list[np.ndarray]
    hbuf: np.ndarray  # [d (N, nh), J]
    h_d: np.ndarray
    h_J: np.ndarray
    h_res: list[np.ndarray]

    @classmethod
    def of(cls, ocp: OCP) -> PrepBuffers:
        N, nx, nu, nh = ocp.N, ocp.nx, ocp.nu, ocp.nh
        nz = nx + nu
        n_c, n_a, n_b = N * nx, N * nx * nx, N * nx * nu
        has_gn = has_gauss_newton(ocp)
        cas_margin = isinstance(ocp.margin_fn, ca.Function)
        n_gh = nz * nz * N + nx * nx  # Gauss-Newton Hessian outputs: stage blocks, then H_N
        sizes = [
            n_c + n_a + n_b,
            (N + 1) * nx if cas_margin else 0,
            (n_gh + N * nz + nx) if has_gn else 0,
            N * nh * (1 + nz),
        ]
        prep = np.zeros(sum(sizes))
        off = np.cumsum([0, *sizes])
        linbuf = prep[off[0] : off[1]]
        lin_c = linbuf[:n_c]
        gbuf = prep[off[2] : off[3]] if has_gn else np.zeros(n_gh + N * nz + nx)
        gn_Hall, gn_g, gn_gN = gbuf[:n_gh], gbuf[n_gh : n_gh + N * nz].reshape(N, nz), gbuf[n_gh + N * nz :]
        hbuf = prep[off[3] : off[4]]
        h_d, h_J = hbuf[: N * nh].reshape(N, nh), hbuf[N * nh :]
        return cls(
            prep=prep,
            linbuf=linbuf,
            lin_c=lin_c,
            lin_jac=linbuf[n_c:],
            lin_res=[lin_c, linbuf[n_c : n_c + n_a], linbuf[n_c + n_a :]],
            margins=prep[off[1] : off[2]].reshape(N + 1, nx) if cas_margin else np.zeros((N + 1, nx)),
            gn_Hall=gn_Hall,
            gn_g=gn_g,
            gn_gN=gn_gN,
            gn_res=[gn_Hall[: nz * nz * N], gn_g, gn_Hall[nz * nz * N :], gn_gN],
            hbuf=hbuf,
            h_d=h_d,
            h_J=h_J,
            h_res=[h_d, h_J],
        )


def has_gauss_newton(ocp: OCP) -> bool:
    """True when the OCP has a stage or terminal least-squares residual (Gauss-Newton terms, eq. 3.15)."""
    return ocp.residual is not None or ocp.terminal_residual is not None


@dataclass
class StageCalls:
    """Buffered calls writing :class:`PrepBuffers`: ``fused`` (all outputs, None without outputs to fuse), and the
    separate ``lin`` (dynamics), ``margin`` (CasADi margin hook), ``gn`` (residuals) and ``h`` (path constraints),
    None where absent; ``functions``: the CasADi VM functions (inspection)."""

    fused: Buffered | None
    lin: Buffered
    margin: Buffered | None
    gn: Buffered | None
    h: Buffered | None
    functions: dict


def stage_calls(
    ocp: OCP,
    B: PrepBuffers,
    xb: np.ndarray,
    ub: np.ndarray,
    pin: list[np.ndarray],
    codegen: dict,
    compile_fn: Callable[[ca.Function], ca.Function],
) -> StageCalls:
    """The calls on the linearisation point (xb (N+1, nx), ub (N, nu), pin: [stage parameters] or []); compile_fn
    compiles a function when code generation is on (the fused one, else each separate one)."""
    N, nx, nu = ocp.N, ocp.nx, ocp.nu
    cas_margin = isinstance(ocp.margin_fn, ca.Function)
    limit = int(codegen["inline_limit"]) if codegen["enabled"] else INLINE_LIMIT
    lin_vm = linearisation_function(ocp.F, nx, nu, N, ocp.n_p, limit)
    gn_vm = gauss_newton_function(ocp, nx, nu, N, limit) if has_gauss_newton(ocp) else None
    h_vm = constraint_function(ocp.path_constraint, nx, nu, N, ocp.n_p, limit) if ocp.nh else None
    parts, part_res = [], []
    if not ocp.affine:
        parts.append((lin_vm, "lin"))
        part_res += B.lin_res
    if cas_margin:
        parts.append((ocp.margin_fn, "margin"))
        part_res.append(B.margins)
    if gn_vm is not None:
        parts.append((gn_vm, "full"))
        part_res += B.gn_res
    if h_vm is not None:
        parts.append((h_vm, "full"))
        part_res += B.h_res
    fused = None
    if any(fn.is_a("MXFunction") for fn, _ in parts):  # large stages: fuse per stage (CSE), then map
        split = codegen["split_instructions"] if codegen["enabled"] else None
        fused = fused_stage_function(ocp, nx, nu, N, not ocp.affine, ocp.margin_fn if cas_margin else None, split)
    elif parts:
        fused = fused_function(parts, nx, nu, N, ocp.n_p)
    functions = {"fused": fused, "lin": lin_vm, "gn": gn_vm, "h": h_vm}
    args = [xb, ub, *pin]
    fused_call = Buffered(compile_fn(fused), args, part_res) if fused is not None else None

    def sep(f: ca.Function) -> ca.Function:
        return f if fused is not None else compile_fn(f)

    return StageCalls(
        fused=fused_call,
        lin=Buffered(sep(lin_vm), [xb[:N], ub, *pin], B.lin_res),
        margin=Buffered(ocp.margin_fn, [xb, ub], [B.margins]) if cas_margin else None,
        gn=Buffered(sep(gn_vm), args, B.gn_res) if gn_vm is not None else None,
        h=Buffered(sep(h_vm), args, B.h_res) if h_vm is not None else None,
        functions=functions,
    )
