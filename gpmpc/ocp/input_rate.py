"""Input-rate augmentation of an OCP for jerk costs (thesis §5.1.2).

The state is augmented with the previous input, x~ = [x; u_{i-1}], so that the finite-difference input rate
(u_i - u_{i-1}) / t_s (the joint jerk when u is the joint acceleration) becomes a stage residual of x~ and u_i:

    x~_{i+1} = [F(x_i, u_i[, p_i]); u_i],      cost += ||(u_i - u_{i-1}) / t_s||_S^2.

Every other part of the OCP acts on the original state block (x~[:nx]); the appended block gets zero tracking
weight, the input bounds as its box and no chance-constraint margin. Stage 0's u_{-1} is the input applied at
the previous sampling instant (see :class:`InputRateState`).
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import scipy.linalg as sla

from gpmpc.errors import ConfigError
from gpmpc.ocp.problem import OCP
from gpmpc.ocp.stagefns import stage_call, symbol_order


def _stage_inputs(fn: ca.Function, n_aug: int, nx: int, nu: int, n_p: int, with_u: bool):
    """Symbols of the augmented stage (x~[, u][, p]) and fn evaluated on the original block (MX symbols for an MX
    fn, so that its calls are kept rather than inlined)."""
    sym = symbol_order(fn)[0]
    xa = sym.sym("xa", n_aug)
    u = sym.sym("u", nu)
    p = sym.sym("p", n_p)
    args = [xa[:nx], u, p] if with_u else [xa[:nx], p]
    ins = [xa, u] if with_u else [xa]
    if n_p and fn.n_in() > len(ins):
        ins.append(p)
    return xa, u, p, ins, stage_call(fn, *args)


def _pad_margins(h, nx: int, nu: int, N: int):
    """The margin hook of the original OCP extended by zero margins on the u_{i-1} block."""
    if h is None:
        return None
    if isinstance(h, ca.Function):
        sym = symbol_order(h)[0]  # an MX hook (mapped GP stages) must not be inlined into SX
        X = sym.sym("X", nx + nu, N + 1)
        U = sym.sym("U", nu, N)
        m = h.call([X[:nx, :], U])[0]
        return ca.Function("margins_rate", [X, U], [ca.vertcat(m, sym.zeros(nu, N + 1))])

    def padded(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        m = np.asarray(h(x[:, :nx], u), dtype=float)
        return np.hstack([m, np.zeros((m.shape[0], nu))])

    return padded


def augment_input_rate(ocp: OCP, jerk_weight, ts: float, field: str = "jerk_weight") -> OCP:
    """The OCP with state [x; u_prev] and the extra residual (u - u_prev) / ts weighted by diag(jerk_weight)."""
    nx, nu, n_p, N = ocp.nx, ocp.nu, ocp.n_p, ocp.N
    S = np.asarray(list(np.atleast_1d(jerk_weight)), dtype=float).reshape(-1)
    if S.size == 1:
        S = np.full(nu, float(S[0]))
    if S.shape != (nu,) or not np.all(np.isfinite(S)) or np.any(S < 0):
        raise ConfigError(
            field,
            f"needs {nu} finite non-negative weights (or one scalar), got {S.tolist()}",
            f"e.g. {field}: {[5e-4] * nu}",
        )
    if not ts > 0:
        raise ConfigError("ts", f"must be positive, got {ts}")
    n_aug = nx + nu

    xa, u, p, ins, f = _stage_inputs(ocp.F, n_aug, nx, nu, n_p, with_u=True)
    outs = [ca.vertcat(f, u)]  # x~+ = [F(x, u); u]
    if ocp.F.n_out() >= 3:  # F supplies (A, B): A~ = blkdiag(A, 0), B~ = [B; I]
        jx, ju = ocp.F.call([xa[:nx], u, p][: ocp.F.n_in()])[1:3]
        outs += [ca.diagcat(jx, type(jx)(nu, nu)), ca.vertcat(ju, type(ju).eye(nu))]
    F = ca.Function("F_rate", ins, outs)
    rate = (u - xa[nx:]) / ts
    if ocp.residual is None:
        residual, W = ca.Function("y_rate", [xa, u], [rate]), np.diag(S)
    else:
        xa, u, p, ins, y = _stage_inputs(ocp.residual, n_aug, nx, nu, n_p, with_u=True)
        residual = ca.Function("y_rate", ins, [ca.vertcat(y, (u - xa[nx:]) / ts)])
        W = sla.block_diag(ocp.W, np.diag(S))
    terminal = None
    if ocp.terminal_residual is not None:
        xa, _, p, ins, yN = _stage_inputs(ocp.terminal_residual, n_aug, nx, nu, n_p, with_u=False)
        terminal = ca.Function("yN_rate", ins, [yN])
    path = None
    if ocp.path_constraint is not None:
        xa, u, p, ins, h = _stage_inputs(ocp.path_constraint, n_aug, nx, nu, n_p, with_u=True)
        path = ca.Function("h_rate", ins, [h])

    def pad_penalty(v: np.ndarray | None) -> np.ndarray | None:  # u_prev rows never bind: same penalty scale
        return None if v is None else np.concatenate([v, np.full(nu, float(np.max(v)))])

    zeros = np.zeros((nu, nu))
    return replace(
        ocp,
        nx=n_aug,
        F=F,
        Q=sla.block_diag(ocp.Q, zeros),
        P=sla.block_diag(ocp.P, zeros),
        x_min=np.concatenate([ocp.x_min, ocp.u_min]),
        x_max=np.concatenate([ocp.x_max, ocp.u_max]),
        margin_fn=_pad_margins(ocp.margin_fn, nx, nu, N),
        margin_stages=None if ocp.margin_stages is None else ocp.margin_stages.padded(nx, nu, N),
        residual=residual,
        W=W,
        terminal_residual=terminal,
        path_constraint=path,
        slack_l1=pad_penalty(ocp.slack_l1),
        slack_l2=pad_penalty(ocp.slack_l2),
    )


class InputRateState:
    """Maps the controller's state x (nx,) to the augmented state [x; u_prev] and back.

    ``u_prev`` is the input of the last feedback (zeros after reset unless given)."""

    def __init__(self, nx: int, nu: int) -> None:
        self.nx, self.nu = nx, nu
        self.u_prev = np.zeros(nu)
        self._xa = np.zeros(nx + nu)

    def reset(self, u0: np.ndarray | None = None) -> None:
        self.u_prev = np.zeros(self.nu) if u0 is None else np.asarray(u0, float).reshape(self.nu).copy()

    def augment(self, x: np.ndarray) -> np.ndarray:
        self._xa[: self.nx] = np.asarray(x, float).reshape(-1)
        self._xa[self.nx :] = self.u_prev
        return self._xa

    def augment_reference(self, ref: np.ndarray) -> np.ndarray:
        """(N+1, nx) state reference -> (N+1, nx+nu), zero reference on the (unweighted) u_prev block."""
        return np.hstack([ref, np.zeros((ref.shape[0], self.nu))])
