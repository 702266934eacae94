"""Covariance propagation (4.42)-(4.44) along a fixed trajectory and chance constraints (4.51).

All horizon functions take X (nx, N+1) and U (nu, N) with stages as columns (the shifted previous
solution) and are built once as fully inlined CasADi SX functions.
"""

from __future__ import annotations

from statistics import NormalDist

import casadi as ca
import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.ocp.problem import StagewiseMargins
from gpmpc.ocp.stagefns import outer_symbol, symbol_order


def tightening_factor(epsilon: float) -> float:
    """Phi^{-1}(1 - epsilon/2) of the two-sided bound (4.51); epsilon in (0, 1) is the violation
    probability."""
    eps = float(epsilon)
    if not (0.0 < eps < 1.0):
        raise ConfigError(
            "epsilon", f"violation probability must lie in (0, 1), got {epsilon!r}", "e.g. epsilon: 0.0456 (2 sigma)"
        )
    return NormalDist().inv_cdf(1.0 - 0.5 * eps)  # (4.51)


def tighten(var: np.ndarray, epsilon: float) -> np.ndarray:
    """Margins Phi^{-1}(1 - eps/2) sqrt(var) (4.51) for state variances var (any shape, clipped at
    0)."""
    return tightening_factor(epsilon) * np.sqrt(np.maximum(np.asarray(var, dtype=float), 0.0))


def _check_gp(gp: ca.Function, nx: int, nu: int, nq: int) -> None:
    if not isinstance(gp, ca.Function):
        raise ConfigError(
            "gp",
            f"must be a casadi.Function, got {type(gp).__name__}",
            "export the GP as casadi.Function('gp', [z], [mean, var])",
        )
    if gp.n_in() != 1 or gp.n_out() < 2 or gp.numel_in(0) != nx + nu:
        sizes = [gp.numel_in(i) for i in range(gp.n_in())]
        raise ConfigError(
            "gp",
            f"needs one input z ({nx + nu},1) and outputs (mean, var); has "
            f"{gp.n_in()} inputs of sizes {sizes} / {gp.n_out()} outputs",
            "z = [q, qd, u]",
        )
    if gp.numel_out(0) != nq or gp.numel_out(1) != nq:
        raise ConfigError(
            "gp",
            f"mean/var must have {nq} entries, got {gp.numel_out(0)}/{gp.numel_out(1)}",
            "one output per disturbed joint",
        )


def gp_mean_jacobian(gp: ca.Function, z, outs: list):
    """d mean / d z of ``gp`` at z from its outputs ``outs = gp.call([z])``: the third one (closed form, e.g.
    :mod:`gpmpc.gp.casadi_export`) when present, else automatic differentiation of the mean."""
    if gp.n_out() >= 3 and gp.size_out(2) == (gp.size_out(0)[0], gp.size_in(0)[0]):
        return outs[2]
    return ca.jacobian(outs[0], z)


def _stage_terms(gp: ca.Function, prior: ca.Function, nq: int) -> tuple[ca.Function, np.ndarray | None]:
    """Per-stage terms of the propagation: (x, u) -> t = [vec(d mu_d/dx); sigma_d^2 (; vec(df_prior/dx))] and
    df_prior/dx when it is constant (then not part of t), else None."""
    nx, nu = prior.size_in(0)[0], prior.size_in(1)[0]
    sym = symbol_order(gp)[0]  # MX for an MX GP (keeps its matrix operations)
    x = sym.sym("x", nx)
    u = sym.sym("u", nu)
    z = ca.vertcat(x, u)
    out = gp.call([z])
    var = ca.reshape(out[1], nq, 1)
    dmu = gp_mean_jacobian(gp, z, out)[:, :nx]
    fx = ca.jacobian(prior.call([x, u])[0], x)
    parts = [ca.vec(ca.densify(dmu)), ca.densify(var)]
    const = None
    if ca.depends_on(fx, z):
        parts.append(ca.vec(ca.densify(fx)))
    else:
        const = np.array(ca.Function("fx", [x, u], [fx])(np.zeros(nx), np.zeros(nu)))
    return ca.Function("cov_stage", [x, u], [ca.vertcat(*parts)]), const


def _propagate(T, fx_const, nx: int, Bd: np.ndarray, N: int, noise_var: np.ndarray | None) -> list:
    """Sigma_0..Sigma_N (each (nx, nx)) from the stacked stage terms T (n_t, N) of :func:`_stage_terms`, Sigma_0 = 0.

    Sigma_{i+1} = Atilde_i Sigma_i Atilde_i^T (4.42), Atilde_i = [df_prior/dx, B_d] and the joint covariance
    [[Sx, Sx dmu^T], [dmu Sx, Sigma_d + dmu Sx dmu^T + Sigma_w]] (4.43)-(4.44), dmu = d mu_d / dx at stage i."""
    nq = Bd.shape[1]
    Bd_dm = ca.DM(Bd)
    Sw = ca.DM.zeros(nq, nq) if noise_var is None else ca.DM(np.diag(np.asarray(noise_var, dtype=float)))
    S = type(T).zeros(nx, nx)
    seq = [S]
    nd = nq * nx
    for i in range(N):
        dmu = ca.reshape(T[:nd, i], nq, nx)
        vi = T[nd : nd + nq, i]
        Ai = ca.sparsify(ca.DM(fx_const)) if fx_const is not None else ca.reshape(T[nd + nq :, i], nx, nx)
        Sxd = ca.mtimes(S, dmu.T)  # (4.43)
        Sd = ca.diag(vi) + ca.mtimes([dmu, S, dmu.T]) + Sw  # (4.44) + process noise
        joint = ca.vertcat(ca.horzcat(S, Sxd), ca.horzcat(Sxd.T, Sd))
        At = ca.horzcat(Ai, Bd_dm)
        S = ca.mtimes([At, joint, At.T])  # (4.42)
        S = 0.5 * (S + S.T)
        seq.append(S)
    return seq


def covariance_sequence(
    gp: ca.Function, prior: ca.Function, Bd: np.ndarray, N: int, X, U, noise_var: np.ndarray | None = None
) -> list:
    """Symbolic Sigma_0..Sigma_N (each (nx, nx)) along (X, U) with Sigma_0 = 0 (4.42)-(4.44), see :func:`_propagate`.

    noise_var: (nq,) process-noise variances Sigma_w = diag(noise_var), None to omit it.
    X, U: SX (fully inlined) or MX symbols; with MX the GP terms of all stages are ONE mapped call (generated code
    and VM graph O(1) in N instead of N inlined copies of the GP and its Jacobian).
    """
    stage, fx_const = _stage_terms(gp, prior, Bd.shape[1])
    T = stage.map(N)(X[:, :N], U)
    return _propagate(T, fx_const, X.shape[0], Bd, N, noise_var)


def covariance_function(
    gp: ca.Function, prior: ca.Function, Bd: np.ndarray, N: int, noise_var: np.ndarray | None = None
) -> ca.Function:
    """casadi.Function (X (nx, N+1), U (nu, N)) -> Sigma (nx, nx (N+1)) = [Sigma_0, ..., Sigma_N]
    (4.42)."""
    nx, nu = prior.size_in(0)[0], prior.size_in(1)[0]
    _check_gp(gp, nx, nu, Bd.shape[1])
    X = ca.SX.sym("X", nx, N + 1)
    U = ca.SX.sym("U", nu, N)
    seq = covariance_sequence(gp, prior, Bd, N, X, U, noise_var)
    return ca.Function("covariance", [X, U], [ca.densify(ca.horzcat(*seq))])


def _margin_columns(seq: list, kappa: float):
    return ca.densify(ca.horzcat(*[kappa * ca.sqrt(ca.fmax(ca.diag(S), 0.0)) for S in seq]))


def margin_function(
    gp: ca.Function,
    prior: ca.Function,
    Bd: np.ndarray,
    N: int,
    epsilon: float,
    noise_var: np.ndarray | None = None,
    symbolic: str = "auto",
) -> ca.Function:
    """casadi.Function (X (nx, N+1), U (nu, N)) -> margins (nx, N+1): Phi^{-1}(1-eps/2) sqrt(diag
    Sigma_i) (4.51).

    Column 0 is zero (Sigma_0 = 0, x0 known exactly, (4.53)); inputs are deterministic (no margin).
    symbolic: "SX" (fully inlined: fastest for small GPs, shares subexpressions with the dynamics), "MX" (the GP
    terms of all stages as one mapped call: small graph and generated code for large GPs, e.g. the UR10e's) or
    "auto" (MX when N inlined stages exceed :data:`gpmpc.ocp.stagefns.INLINE_LIMIT` instructions).
    """
    split = stagewise_margins(gp, prior, Bd, N, epsilon, noise_var, symbolic)
    return split_horizon_function(split, prior.size_in(0)[0], prior.size_in(1)[0], N)


def split_horizon_function(split: StagewiseMargins, nx: int, nu: int, N: int) -> ca.Function:
    """The whole-horizon margin function (X (nx, N+1), U (nu, N)) -> recursion(stage.map(N)(X[:, :N], U))."""
    sym = ca.MX if split.recursion.is_a("MXFunction") else ca.SX
    X = sym.sym("X", nx, N + 1)
    U = sym.sym("U", nu, N)
    return ca.Function("chance_margins", [X, U], [split.recursion(split.stage.map(N)(X[:, :N], U))])


def stagewise_margins(
    gp: ca.Function,
    prior: ca.Function,
    Bd: np.ndarray,
    N: int,
    epsilon: float,
    noise_var: np.ndarray | None = None,
    symbolic: str = "auto",
) -> StagewiseMargins:
    """The margins of :func:`margin_function` split into the per-stage GP terms and the covariance recursion
    (:class:`~gpmpc.ocp.problem.StagewiseMargins`), for the fused preparation of large stages."""
    sym, kappa = _margin_setup(gp, prior, Bd, N, epsilon, symbolic)
    nx = prior.size_in(0)[0]
    stage, fx_const = _stage_terms(gp, prior, Bd.shape[1])
    T = sym.sym("T", stage.size_out(0)[0], N)
    seq = _propagate(T, fx_const, nx, Bd, N, noise_var)
    return StagewiseMargins(stage, ca.Function("margin_recursion", [T], [_margin_columns(seq, kappa)]))


def _margin_setup(gp, prior, Bd, N: int, epsilon: float, symbolic: str) -> tuple[type, float]:
    nx, nu = prior.size_in(0)[0], prior.size_in(1)[0]
    _check_gp(gp, nx, nu, Bd.shape[1])
    if symbolic not in ("SX", "MX", "auto"):
        raise ConfigError("symbolic", f"must be SX, MX or auto, got {symbolic!r}", "use auto")
    kappa = tightening_factor(epsilon)
    if symbolic == "auto":
        stage = _stage_terms(gp, prior, Bd.shape[1])[0]
        return (ca.MX if stage.is_a("MXFunction") else outer_symbol(stage, N, ca.SX)), kappa
    return (ca.SX if symbolic == "SX" else ca.MX), kappa
