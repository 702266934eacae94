"""Reference NLP of an :class:`~gpmpc.ocp.problem.OCP` for IPOPT (used by RTISolver.solve_ipopt)."""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import numpy as np

from gpmpc.ocp.problem import OCP
from gpmpc.ocp.stagefns import stage_call


def reference_nlp(ocp: OCP, nS: int, nSh: int, options: Mapping) -> ca.Function:
    """IPOPT solver of the original NLP in the RTI variable layout w = [x_0..x_N, u_0..u_{N-1}, s_x, s_h]
    (nS soft-state and nSh soft-path slacks), parameter p = [ref (nx(N+1)); params (n_p(N+1))]; cost in
    the ||.||^2 scaling of (5.11)-(5.15) (twice the QP objective). Constraint rows: dynamics (N nx), soft
    state rows x + s, x - s (2 nS), path rows h (hard) or h + s, h - s (soft). Stage terms carry the OCP's
    ``stage_scale``, the terminal ones scaling 1, as in the QP."""
    N, nx, nu, n_p = ocp.N, ocp.nx, ocp.nu, ocp.n_p
    nX, nU = (N + 1) * nx, N * nu
    w = ca.MX.sym("w", nX + nU + nS + nSh)
    par = ca.MX.sym("par", nx * (N + 1) + n_p * (N + 1))
    X = ca.reshape(w[:nX], nx, N + 1)
    U = ca.reshape(w[nX : nX + nU], nu, N)
    Rf = ca.reshape(par[: nx * (N + 1)], nx, N + 1)
    PM = ca.reshape(par[nx * (N + 1) :], n_p, N + 1)

    def pcol(i):
        return PM[:, i] if n_p else ca.MX(0, 1)

    E = X - Rf
    cost = 0
    for i in range(N):
        cost += ca.bilin(ocp.Q_stage, E[:, i], E[:, i]) + ca.bilin(ocp.R_stage, U[:, i], U[:, i])  # (5.5a)/(4.46)
        if ocp.residual is not None:  # nonlinear least squares, e.g. (5.6a) ||qdd||_Ru^2, (5.11)
            y = stage_call(ocp.residual, X[:, i], U[:, i], pcol(i))
            cost += ca.bilin(ocp.W_stage, y, y)
    cost += ca.bilin(ocp.P, E[:, N], E[:, N])
    if ocp.terminal_residual is not None:
        y = stage_call(ocp.terminal_residual, X[:, N], pcol(N))
        cost += ca.bilin(ocp.W_N, y, y)
    g = ca.vertcat(*[X[:, i + 1] - stage_call(ocp.F, X[:, i], U[:, i], pcol(i)) for i in range(N)])
    off = nX + nU
    if nS:  # soft state bounds (5.16) with the penalties (5.17), 2x the QP scaling as above
        S = ca.reshape(w[off : off + nS], nx, N)
        L1, L2 = ocp.slack_penalties()  # row i-1: stage i (stage N, the terminal, unscaled)
        for i in range(N):
            cost += 2 * ca.dot(ca.DM(L1[i]), S[:, i]) + ca.bilin(ca.DM(np.diag(L2[i])), S[:, i], S[:, i])
        g = ca.vertcat(g, ca.vec(X[:, 1:] + S), ca.vec(X[:, 1:] - S))
    if ocp.nh:  # path constraints (rows of stage i contiguous)
        Hs = ca.vertcat(*[stage_call(ocp.path_constraint, X[:, i], U[:, i], pcol(i)) for i in range(N)])
        if nSh:
            Sh = w[off + nS :]
            L1, L2 = (a.ravel() for a in ocp.h_slack_penalties())
            cost += 2 * ca.dot(ca.DM(L1), Sh) + ca.bilin(ca.DM(np.diag(L2)), Sh, Sh)
            g = ca.vertcat(g, Hs + Sh, Hs - Sh)
        else:
            g = ca.vertcat(g, Hs)
    return ca.nlpsol("rti_reference", "ipopt", {"x": w, "p": par, "f": cost, "g": g}, dict(options))
