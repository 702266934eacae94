"""Horizon-wide CasADi functions of the RTI preparation: dynamics linearisation (eq. 3.13), Gauss-Newton
terms of the nonlinear least-squares residuals (eq. 3.15) and linearised path constraints (5.16).

Every function takes the linearisation point as X (nx, N or N+1), U (nu, N) and, when the OCP has stage
parameters (n_p > 0), PM (n_p, N+1) with column i the parameter of stage i (column N: terminal stage).
Stage functions with two inputs (x, u) ignore the parameter (see :func:`stage_call`).

Small stage functions are inlined into one SX expression over the horizon (fastest on the CasADi VM, and common
subexpressions can be shared across functions); when N copies of a stage would exceed ``inline_limit``
(``INLINE_LIMIT`` on the VM, the smaller ``codegen.inline_limit`` for generated code)
instructions (e.g. the UR10e's ERK4 forward dynamics and its Jacobian), the horizon function is an MX graph that
calls the SX stage function through ``map`` instead, so the generated C holds one copy of it (gcc seconds, not
minutes) and the VM graph stays small.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from gpmpc.errors import SolverError
from gpmpc.ocp.sx_split import split_sx

_SYMBOLIC_ERRORS = (RuntimeError, NotImplementedError, TypeError)

#: N * (instructions of one stage function) above which a horizon function maps the stage instead of inlining it
INLINE_LIMIT = 200_000


def outer_symbol(stage: ca.Function, N: int, sym, inline_limit: int = INLINE_LIMIT):
    """Symbol class of the horizon function around ``stage``: ``sym`` (inline) or MX (mapped calls)."""
    return ca.MX if sym is ca.SX and stage.n_instructions() * N > inline_limit else sym


def stage_call(fn: ca.Function, *args):
    """First output of ``fn`` called with as many of ``args`` as it has inputs (x, u[, p] or x[, p])."""
    return fn.call(list(args[: fn.n_in()]))[0]


def symbol_order(*fns) -> tuple:
    """Symbol classes to try for stage functions built on ``fns``: MX only when one of them is an MX graph
    (evaluating it on SX would inline every call), else SX first (fastest) with MX as fallback."""
    if any(f is not None and f.is_a("MXFunction") for f in fns):
        return (ca.MX,)
    return (ca.SX, ca.MX)


def horizon_inputs(sym, nx: int, nu: int, N: int, n_p: int, x_cols: int):
    """Symbols X (nx, x_cols), U (nu, N), PM (n_p, N+1) (PM None when n_p = 0) and the input list."""
    X, U = sym.sym("X", nx, x_cols), sym.sym("U", nu, N)
    PM = sym.sym("PM", n_p, N + 1) if n_p else None
    return X, U, PM, [X, U] + ([PM] if n_p else [])


def _pcol(PM, i: int, n_p: int, sym):
    return PM[:, i] if n_p else sym(0, 1)


def linearisation_stage(F: ca.Function, nx: int, nu: int, n_p: int = 0) -> tuple[ca.Function, type]:
    """Stage function (x, u, p) -> (c, -A, -B) of :func:`linearisation_function` and its symbol class."""
    for sym in symbol_order(F):
        try:
            x, u, p = sym.sym("x", nx), sym.sym("u", nu), sym.sym("p", n_p)
            outs = F.call([x, u, p][: F.n_in()])
        except _SYMBOLIC_ERRORS:
            continue
        f = outs[0]
        jx, ju = (outs[1], outs[2]) if F.n_out() >= 3 else (ca.jacobian(f, x), ca.jacobian(f, u))
        c = f - ca.mtimes(jx, x) - ca.mtimes(ju, u)
        return ca.Function("lin_stage", [x, u, p], [ca.densify(c), ca.densify(-jx), ca.densify(-ju)]), sym
    raise SolverError("rti", "dynamics F cannot be evaluated symbolically", "build F from CasADi SX/MX operations")


def linearisation_function(
    F: ca.Function, nx: int, nu: int, N: int, n_p: int = 0, inline_limit: int = INLINE_LIMIT
) -> ca.Function:
    """(X (nx,N), U (nu,N)[, PM]) -> (c (nx,N), -A (nx, nx N), -B (nx, nu N)), dense, with
    c_i = F(xb_i, ub_i, p_i) - A_i xb_i - B_i ub_i (3.13). SX (inlined) when F evaluates on SX, else MX.
    An F with three outputs (x_next, A, B) supplies its own Jacobians (e.g. ERK4 sensitivities by the chain rule),
    otherwise they come from automatic differentiation."""
    stage, sym = linearisation_stage(F, nx, nu, n_p)
    sym = outer_symbol(stage, N, sym, inline_limit)
    X, U, PM, ins = horizon_inputs(sym, nx, nu, N, n_p, N)
    Pm = PM[:, :N] if n_p else sym(0, N)
    C, MA, MB = stage.map(N)(X, U, Pm)
    return ca.Function("lin_horizon", ins, [ca.densify(C), ca.densify(MA), ca.densify(MB)])


def _gn_terms(y, z, W: np.ndarray):
    """Gauss-Newton Hessian J^T W J and gradient J^T W (y - J z) of 0.5 ||y(z)||_W^2 in absolute z (3.15)."""
    J = ca.jacobian(y, z)
    JW = ca.mtimes(J.T, ca.DM(W))
    return ca.densify(ca.mtimes(JW, J)), ca.densify(ca.mtimes(JW, y - ca.mtimes(J, z)))


def gauss_newton_stages(ocp, nx: int, nu: int) -> tuple[ca.Function, ca.Function, type]:
    """Stage (x, u, p) -> (H, g) and terminal (x, p) -> (H_N, g_N) functions of :func:`gauss_newton_function`
    and their symbol class."""
    n_p = ocp.n_p
    for sym in symbol_order(ocp.residual, ocp.terminal_residual):
        try:
            x, u, p = sym.sym("x", nx), sym.sym("u", nu), sym.sym("p", n_p)
            z = ca.vertcat(x, u)
            if ocp.residual is not None:
                H, g = _gn_terms(stage_call(ocp.residual, x, u, p), z, ocp.W_stage)  # cost-scaled stage weight
            else:
                H, g = sym(nx + nu, nx + nu), sym(nx + nu, 1)
            if ocp.terminal_residual is not None:
                HN, gN = _gn_terms(stage_call(ocp.terminal_residual, x, p), x, ocp.W_N)
            else:
                HN, gN = sym(nx, nx), sym(nx, 1)
        except _SYMBOLIC_ERRORS:
            continue
        stage = ca.Function("gn_stage", [x, u, p], [ca.densify(H), ca.densify(g)])
        term = ca.Function("gn_terminal", [x, p], [ca.densify(HN), ca.densify(gN)])
        return stage, term, sym
    raise SolverError("rti", "residual cannot be evaluated symbolically", "build it from CasADi SX/MX operations")


def gauss_newton_function(ocp, nx: int, nu: int, N: int, inline_limit: int = INLINE_LIMIT) -> ca.Function:
    """(X (nx,N+1), U (nu,N)[, PM]) -> (H (nz, nz N), g (nz, N), H_N (nx, nx), g_N (nx, 1)), nz = nx + nu:
    Gauss-Newton terms of the stage residual y(x_i, u_i[, p_i]) (weight W, stages 0..N-1) in
    z_i = [x_i; u_i] and of the terminal residual y_N(x_N[, p_N]) (weight W_N) in x_N (eq. 3.15); the
    blocks of an absent residual are zero."""
    n_p = ocp.n_p
    stage, term, sym = gauss_newton_stages(ocp, nx, nu)
    sym = outer_symbol(stage, N, sym, inline_limit)
    X, U, PM, ins = horizon_inputs(sym, nx, nu, N, n_p, N + 1)
    Pm = PM[:, :N] if n_p else sym(0, N)
    Hs, gs = stage.map(N)(X[:, :N], U, Pm)
    HNs, gNs = term(X[:, N], _pcol(PM, N, n_p, sym))
    return ca.Function("gn_horizon", ins, [ca.densify(o) for o in (Hs, gs, HNs, gNs)])


def constraint_stage(h: ca.Function, nx: int, nu: int, n_p: int = 0) -> tuple[ca.Function, type]:
    """Stage function (x, u, p) -> (d, J) of :func:`constraint_function` and its symbol class."""
    for sym in symbol_order(h):
        try:
            x, u, p = sym.sym("x", nx), sym.sym("u", nu), sym.sym("p", n_p)
            z = ca.vertcat(x, u)
            hv = stage_call(h, x, u, p)
        except _SYMBOLIC_ERRORS:
            continue
        J = ca.jacobian(hv, z)
        return ca.Function("h_stage", [x, u, p], [ca.densify(hv - ca.mtimes(J, z)), ca.densify(J)]), sym
    raise SolverError("rti", "path constraint cannot be evaluated symbolically", "build it from CasADi operations")


def constraint_function(
    h: ca.Function, nx: int, nu: int, N: int, n_p: int = 0, inline_limit: int = INLINE_LIMIT
) -> ca.Function:
    """(X (nx,N+1), U (nu,N)[, PM]) -> (d (nh, N), J (nh, nz N)): linearised path constraint
    h(x_i, u_i[, p_i]) ~ J_i z_i + d_i with d_i = h(zb_i) - J_i zb_i, z_i = [x_i; u_i], stages 0..N-1."""
    stage, sym = constraint_stage(h, nx, nu, n_p)
    sym = outer_symbol(stage, N, sym, inline_limit)
    X, U, PM, ins = horizon_inputs(sym, nx, nu, N, n_p, N + 1)
    Pm = PM[:, :N] if n_p else sym(0, N)
    d, J = stage.map(N)(X[:, :N], U, Pm)
    return ca.Function("h_horizon", ins, [ca.densify(d), ca.densify(J)])


def fused_stage_function(
    ocp, nx: int, nu: int, N: int, with_lin: bool, margin: ca.Function | None, split_limit: int | None = None
) -> ca.Function:
    """The fused preparation function of large stages (the mapped case of :func:`fused_function`) with the same
    outputs: ONE stage function (x, u, p) -> [lin (c, -A, -B), Gauss-Newton (H, g), path (d, J)] (those present),
    expanded to SX and after common-subexpression elimination, mapped over stages 0..N-1; the terminal Gauss-Newton
    terms and the whole-horizon ``margin`` hook are separate calls (with ``ocp.margin_stages`` the margins' stage terms
    join the stage function and only their recursion is separate). For the NMPC the forward-dynamics Jacobian at
    (x_i, u_i) is then evaluated once for the ERK4's first stage, the qdd residual and the qdd path constraint.
    A stage function of more than ``split_limit`` operations is evaluated as a chain of smaller ones
    (:func:`gpmpc.ocp.sx_split.split_sx`: the same operations; its C compiles faster)."""
    n_p = ocp.n_p
    x, u, p = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("p", n_p)
    outs: list = []
    term = None
    if with_lin:
        outs += linearisation_stage(ocp.F, nx, nu, n_p)[0].call([x, u, p])
    has_gn = ocp.residual is not None or ocp.terminal_residual is not None
    if has_gn:
        gn, term, _ = gauss_newton_stages(ocp, nx, nu)
        outs += gn.call([x, u, p])
    if ocp.path_constraint is not None:
        outs += constraint_stage(ocp.path_constraint, nx, nu, n_p)[0].call([x, u, p])
    split = ocp.margin_stages if margin is not None else None
    if split is not None:  # the margins' stage terms share subexpressions with the linearisation (GP kernels)
        outs += split.stage.call([x, u])
    stage = ca.Function("prep_stage", [x, u, p], outs).expand()
    xs, us, ps = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", n_p)
    stage = split_sx(ca.Function("prep_stage", [xs, us, ps], ca.cse(stage.call([xs, us, ps]))), split_limit)
    X, U, PM, ins = horizon_inputs(ca.MX, nx, nu, N, n_p, N + 1)
    Pm = PM[:, :N] if n_p else ca.MX(0, N)
    mapped = stage.map(N)(X[:, :N], U, Pm)
    k = 3 if with_lin else 0
    res = list(mapped[:k])
    if split is not None:
        res.append(split.recursion(mapped[-1]))
    elif margin is not None:
        res.append(margin(X, U))
    if has_gn:
        HN, gN = term(X[:, N], _pcol(PM, N, n_p, ca.MX))
        res += [mapped[k], mapped[k + 1], HN, gN]
        k += 2
    res += list(mapped[k : len(mapped) - (split is not None)])
    return ca.Function("prep_fused", ins, [ca.densify(o) for o in res])


def fused_function(parts, nx: int, nu: int, N: int, n_p: int = 0) -> ca.Function | None:
    """One SX function (X (nx,N+1), U (nu,N)[, PM]) -> the outputs of every horizon function in ``parts``
    (in order) after common-subexpression elimination: e.g. the forward dynamics inside the RK4 dynamics
    and the acceleration residual, or the GP kernel values shared by mean and covariance, are evaluated
    once. parts: (function, kind) with kind "lin" (inputs X[:, :N], U[, PM]), "margin" (X, U) or "full"
    (X, U[, PM]). None if a function cannot be evaluated on SX. Mapped (MX) horizon functions of large stages
    are fused per stage instead (:func:`fused_stage_function`)."""
    X, U, PM, ins = horizon_inputs(ca.SX, nx, nu, N, n_p, N + 1)
    pin = [PM] if n_p else []
    outs = []
    try:
        for fn, kind in parts:
            args = {"lin": [X[:, :N], U, *pin], "margin": [X, U], "full": [X, U, *pin]}[kind]
            outs += fn.call(args)
    except _SYMBOLIC_ERRORS:
        return None
    return ca.Function("prep_fused", ins, [ca.densify(o) for o in ca.cse(outs)])


def constant_jacobian(fn: ca.Function) -> bool:
    """True when every output of ``fn`` is affine in all its inputs (its Jacobian depends on no input)."""
    args = [ca.SX.sym(f"a{k}", fn.sparsity_in(k)) for k in range(fn.n_in())]
    try:
        outs = fn.call(args)
    except RuntimeError:  # an MX-only function: treat it as non-constant (no presolve)
        return False
    allin = ca.vertcat(*[ca.vec(a) for a in args])
    return not any(ca.depends_on(ca.jacobian(ca.vec(o), allin), allin) for o in outs)
