"""Analytic forward-dynamics derivatives from the inverse dynamics, and functions that carry them as their Jacobian.

With qdd = FD(q, qd, tau) the solution of ID(q, qd, qdd) = tau, differentiating ID(q, qd, FD(q, qd, tau)) = tau gives

    d qdd / d(q, qd) = -M^{-1} dID/d(q, qd) |_{qdd = FD},      d qdd / d tau = M^{-1}

(Carpentier & Mansard, RSS 2018). AD of the RNEA in (q, qd) plus M^{-1} = dFD/dtau (the ABA is affine in tau) is
about 2.8x fewer SX instructions than AD of the ABA in all 3 nq directions for the UR10e (10 170 vs 28 616), and
that Jacobian is evaluated 4 times per ERK4 step and once per residual or path constraint in every NMPC stage.

Symbols: nq joints, x = [q; qd] (2nq), tau (nq); J (2nq, 3nq) = d[qd; qdd] / d[x; tau].
"""

from __future__ import annotations

import casadi as ca

from gpmpc.errors import ConfigError


def forward_dynamics_jacobian(fd: ca.Function, inverse_dynamics: ca.Function, name: str = "fd_jac") -> ca.Function:
    """SX function (x (2nq,1), tau (nq,1)) -> (xdot (2nq,1), J (2nq, 3nq)) of ``fd`` ((x, tau) -> [qd; qdd]) with J
    from the identity of the module docstring; ``inverse_dynamics`` is (q, qd, qdd) -> tau of the same model (with the
    same friction)."""
    nx, nq = fd.size1_in(0), fd.size1_in(1)
    if nx != 2 * nq or inverse_dynamics.n_in() != 3 or inverse_dynamics.size1_out(0) != nq:
        raise ConfigError(
            "prior_model",
            f"forward dynamics ({nx}, {nq}) and inverse dynamics do not match",
            "pass fd (x = [q; qd], tau) and id (q, qd, qdd) -> tau of one model",
        )
    x, tau = ca.SX.sym("x", nx), ca.SX.sym("tau", nq)
    q, qd = x[:nq], x[nq:]
    xdot = fd(x, tau)
    qdd = xdot[nq:]
    a = ca.SX.sym("a", nq)
    dID = ca.substitute(ca.jacobian(inverse_dynamics(q, qd, a), x), a, qdd)  # (nq, 2nq) at qdd = FD
    Minv = ca.jacobian(qdd, tau)  # d qdd / d tau = M^{-1}
    J = ca.vertcat(ca.horzcat(ca.SX(nq, nq), ca.SX.eye(nq), ca.SX(nq, nq)), ca.horzcat(-ca.mtimes(Minv, dID), Minv))
    outs = ca.cse([xdot, ca.densify(J)])
    return ca.Function(name, [x, tau], outs, ["x", "tau"], ["xdot", "J"])


def with_jacobian(fn: ca.Function, jac: ca.Function, rows: slice | None = None, name: str | None = None) -> ca.Function:
    """MX function (x, u) -> fn(x, u)[rows] whose derivatives come from ``jac`` ((x, u) -> (y, J = dy/d[x; u]), J
    restricted to ``rows``) instead of AD through ``fn``: CasADi's ``custom_jacobian``. Every Jacobian that CasADi
    takes of an MX expression calling it (Gauss-Newton terms, linearised path constraints) then costs one ``jac``."""
    nx, nu = fn.size1_in(0), fn.size1_in(1)
    name = name or f"{fn.name()}_aj"
    xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    y, J = jac(xs, us)
    if rows is not None:
        y, J = y[rows], J[rows, :]
    ny = y.size1()
    jfn = ca.Function(f"jac_{name}", [xs, us, ca.SX.sym("out", ny)], [J[:, :nx], J[:, nx:]])
    inner = ca.Function(name, [xs, us], [y], {"custom_jacobian": jfn, "jac_penalty": 0})
    xm, um = ca.MX.sym("x", nx), ca.MX.sym("u", nu)
    return ca.Function(f"{name}_mx", [xm, um], [inner(xm, um)])
