"""NMPC with the prior forward dynamics and torque input, eq. (5.6), solved by SQP-RTI (Algorithm 2).

    min  sum_{i<N} ||x_i - r_i||_Q^2 + ||qdd_i||_Ru^2 + ||tau_i||_Rtau^2 + ||x_N - r_N||_P^2   (5.6a)
    s.t. x_{i+1} = ERK4(f(x_i, tau_i), ts)   with f the forward dynamics (2.28)/(C.4)       (5.6b)
         x box on stages 1..N, tau_min <= tau_i <= tau_max                                  (5.6c-d)

qdd_i = f(x_i, tau_i)[nq:] is a nonlinear least-squares residual (Gauss-Newton Hessian, eq. 3.15). The
acceleration bounds (5.6e) are not imposed (the OCP has box constraints only).
"""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import numpy as np

from gpmpc.control.base import RTIController
from gpmpc.control.cost_options import apply_cost_options
from gpmpc.control.linear_mpc import (
    _fld,
    backend_settings,
    check_no_joint_tracking,
    init_joint_space,
    per_joint,
    soft_penalties,
)
from gpmpc.errors import ConfigError
from gpmpc.ocp.problem import OCP
from gpmpc.ocp.rti import RTISolver
from gpmpc.robots.fd_derivatives import forward_dynamics_jacobian, with_jacobian
from gpmpc.robots.limits import JointLimits

#: instructions of the continuous dynamics above which ERK4 calls it (MX graph, chain-rule sensitivities) instead of
#: inlining it (SX). The space manipulator's reduced dynamics (930): 500 gives gcc 6 s and 0.92 ms per NMPC step,
#: 1000 (inlined) 45 s and 1.03 ms (gpmpc bench solver, measured); the planar arm's (~100) stays inlined.
ERK4_INLINE_LIMIT = 500


def erk4(
    f: ca.Function, ts: float, steps: int = 1, name: str = "erk4", inline_limit: int = ERK4_INLINE_LIMIT
) -> ca.Function:
    """Explicit RK4 discretisation (x, u) -> x(ts) of xdot = f(x, u) with ``steps`` equal sub-steps
    (u held constant). SX (f inlined) for small f; for f above ``inline_limit`` instructions (e.g. the UR10e's
    ABA) an MX function calling f, so that derivatives and generated code hold one copy of f and its
    directional derivative instead of 4 steps x 18 directions of inlined expressions."""
    nx, nu = f.size1_in(0), f.size1_in(1)
    sym = ca.MX if f.n_instructions() > inline_limit else ca.SX
    x, u = sym.sym("x", nx), sym.sym("u", nu)
    h = ts / steps
    xk = x
    for _ in range(steps):
        k1 = f(xk, u)
        k2 = f(xk + 0.5 * h * k1, u)
        k3 = f(xk + 0.5 * h * k2, u)
        k4 = f(xk + h * k3, u)
        xk = xk + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(name, [x, u], [xk])


def erk4_linearised(
    f: ca.Function, ts: float, steps: int = 1, name: str = "erk4_lin", jac: ca.Function | None = None
) -> ca.Function:
    """MX function (x, u) -> (x(ts), A = dx(ts)/dx, B = dx(ts)/du) of ERK4 (3.9) with the sensitivities by the chain
    rule through the four stages, k_j' = J_f(x_j, u) [x_j'; u'], from ONE SX Jacobian function of f: for the
    UR10e's ABA that is 4 Jacobian evaluations per step instead of AD's 18 directional sweeps through each stage.
    jac: (x, u) -> (f, J = df/d[x; u]) to use instead of AD of f (e.g.
    :func:`gpmpc.robots.fd_derivatives.forward_dynamics_jacobian`)."""
    nx, nu = f.size1_in(0), f.size1_in(1)
    if jac is None:
        xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        fs = f(xs, us)
        jf = ca.Function("f_jac", [xs, us], [fs, ca.jacobian(fs, ca.vertcat(xs, us))])
    else:
        jf = jac
    x, u = ca.MX.sym("x", nx), ca.MX.sym("u", nu)
    h = ts / steps
    xk, S = x, ca.MX.eye(nx + nu)[:nx, :]  # S = d x_k / d[x; u]
    du = ca.horzcat(ca.MX.zeros(nu, nx), ca.MX.eye(nu))
    for _ in range(steps):
        k1, J1 = jf(xk, u)
        d1 = ca.mtimes(J1, ca.vertcat(S, du))
        k2, J2 = jf(xk + 0.5 * h * k1, u)
        d2 = ca.mtimes(J2, ca.vertcat(S + 0.5 * h * d1, du))
        k3, J3 = jf(xk + 0.5 * h * k2, u)
        d3 = ca.mtimes(J3, ca.vertcat(S + 0.5 * h * d2, du))
        k4, J4 = jf(xk + h * k3, u)
        d4 = ca.mtimes(J4, ca.vertcat(S + h * d3, du))
        xk = xk + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        S = S + h / 6.0 * (d1 + 2 * d2 + 2 * d3 + d4)
    return ca.Function(name, [x, u], [xk, S[:, :nx], S[:, nx:]], ["x", "u"], ["x_next", "A", "B"])


def _forward_dynamics(prior_model, field: str) -> ca.Function:
    """casadi forward dynamics (x, tau) -> xdot of ``prior_model``: an object with
    ``casadi_forward_dynamics()`` or a mapping of planar-arm parameters (robot.prior_model)."""
    if hasattr(prior_model, "casadi_forward_dynamics"):
        return prior_model.casadi_forward_dynamics()
    if hasattr(prior_model, "get"):
        from gpmpc.robots.planar2 import Planar2Model, Planar2Params

        return Planar2Model(Planar2Params.from_config(prior_model, field)).casadi_forward_dynamics()
    raise ConfigError(
        field,
        f"expected a robot model or its parameters, got {type(prior_model).__name__}",
        "e.g. prior_model: ${robot.prior_model}",
    )


class NMPC(RTIController):
    """Joint-space NMPC (5.6) on x = [q, qd] with the joint torque as input.

    limits: joint limits (x box on stages 1..N); ts: sampling time [s]; horizon: N; prior_model:
    the model the controller plans with (object with ``casadi_forward_dynamics()`` or planar-arm
    parameters); q_weight, qd_weight: Q = diag(q ++ qd); r_qdd_weight: R_u on the forward-dynamics
    acceleration; r_tau_weight: R_tau on the torque (> 0); tau_max: (nq,) torque bound [N m]
    (|tau| <= tau_max); terminal_scale: P = terminal_scale Q (default 20, as §6.2 for the UR10e);
    rk4_steps: ERK4 sub-steps per sampling period (default 1); qp, qp_solver, hpipm, codegen,
    soft_qdd: None (acceleration not bounded) or {l1, l2} slack penalties of the soft bound |qdd| <= qdd_max on
    the forward-dynamics acceleration (5.6e, 5.16-5.17); soft_state, jerk_weight, task_space, kinematics,
    cost_convention, field_prefix: as in
    :class:`gpmpc.control.linear_mpc.LinearMPC` (task space: the pose error replaces the state tracking, 5.15).

    ``feedback(x0).u`` is a TORQUE (``input_kind = "torque"``): the closed loop applies it directly.
    """

    name = "nmpc"
    input_kind = "torque"

    def __init__(
        self,
        *,
        limits: JointLimits,
        ts: float,
        horizon: int,
        prior_model,
        q_weight,
        qd_weight,
        r_qdd_weight,
        r_tau_weight,
        tau_max,
        terminal_scale: float = 20.0,
        rk4_steps: int = 1,
        qp: Mapping | None = None,
        qp_solver: str = "osqp",
        hpipm: Mapping | None = None,
        codegen: Mapping | None = None,
        soft_state: Mapping | None = None,
        soft_qdd: Mapping | None = None,
        jerk_weight=None,
        task_space: Mapping | None = None,
        kinematics=None,
        cost_convention: str = "as_written",
        field_prefix: str = "",
    ) -> None:
        init_joint_space(
            self,
            limits,
            ts,
            horizon,
            qp_solver,
            soft_state,
            field_prefix,
            cost_convention=cost_convention,
            jerk_weight=jerk_weight,
            task_space=task_space,
            kinematics=kinematics,
        )
        limits, nq = self.limits, self.nq
        if isinstance(rk4_steps, bool) or not isinstance(rk4_steps, int | np.integer) or rk4_steps < 1:
            raise ConfigError(
                _fld(field_prefix, "rk4_steps"), f"must be an integer >= 1, got {rk4_steps!r}", "e.g. rk4_steps: 1"
            )
        scale = float(terminal_scale)
        if not (np.isfinite(scale) and scale >= 0):
            raise ConfigError(
                _fld(field_prefix, "terminal_scale"), f"must be >= 0, got {terminal_scale!r}", "e.g. terminal_scale: 20"
            )
        q = per_joint(q_weight, nq, _fld(field_prefix, "q_weight"))
        qd = per_joint(qd_weight, nq, _fld(field_prefix, "qd_weight"))
        self.Q = np.diag(np.concatenate([q, qd]))
        check_no_joint_tracking(self, self.Q, field_prefix)
        self.R_u = np.diag(per_joint(r_qdd_weight, nq, _fld(field_prefix, "r_qdd_weight")))
        self.R = np.diag(per_joint(r_tau_weight, nq, _fld(field_prefix, "r_tau_weight"), positive=True))
        self.P = scale * self.Q
        self.tau_max = per_joint(tau_max, nq, _fld(field_prefix, "tau_max"), positive=True)
        fd = _forward_dynamics(prior_model, _fld(field_prefix, "prior_model"))
        if (fd.size1_in(0), fd.size1_in(1)) != (self.nx, self.nu):
            raise ConfigError(
                _fld(field_prefix, "prior_model"),
                "model size differs from the joint limits",
                "use limits of the same robot",
            )
        self.forward_dynamics = fd
        self.dynamics = erk4(fd, self.ts, int(rk4_steps))  # (5.6b)
        # large model: chain-rule ERK4 Jacobians from one SX Jacobian of fd, analytic (from the RNEA) when the model
        # has inverse dynamics, and the same Jacobian for the qdd residual and path constraint
        jac = None
        if self.dynamics.is_a("MXFunction"):
            if hasattr(prior_model, "casadi_inverse_dynamics"):
                jac = forward_dynamics_jacobian(fd, prior_model.casadi_inverse_dynamics())
            self.dynamics = erk4_linearised(fd, self.ts, int(rk4_steps), jac=jac)
        if jac is not None:
            qdd = with_jacobian(fd, jac, rows=slice(nq, None), name="qdd")  # residual of ||qdd||_Ru^2 (5.6a)
        else:  # SX residual: its Gauss-Newton Jacobian is one SX Jacobian of fd per stage
            x, tau = ca.SX.sym("x", self.nx), ca.SX.sym("tau", self.nu)
            qdd = ca.Function("qdd", [x, tau], [fd(x, tau)[nq:]])  # residual of ||qdd||_Ru^2 (5.6a)
        # |qdd| <= qdd_max (5.6e) as a path constraint on the forward-dynamics acceleration, soft with the slack
        # penalties of soft_qdd (5.16)-(5.17); None: not imposed
        h_l1, h_l2 = soft_penalties(soft_qdd, _fld(field_prefix, "soft_qdd"))
        for v in (h_l1, h_l2):
            if v is not None and (not np.all(np.isfinite(v)) or np.any(v < 0) or v.size not in (1, nq)):
                raise ConfigError(
                    _fld(field_prefix, "soft_qdd"),
                    f"penalties must be {nq} (or 1) finite values >= 0",
                    "e.g. soft_qdd: {l1: 1.0e2, l2: 1.0e3}",
                )
        path = (
            {}
            if soft_qdd is None
            else {
                "path_constraint": qdd,
                "h_min": limits.qdd_min,
                "h_max": limits.qdd_max,
                "h_slack_l1": h_l1,
                "h_slack_l2": h_l2,
            }
        )
        ocp = OCP(
            N=self.horizon,
            nx=self.nx,
            nu=self.nu,
            F=self.dynamics,
            Q=self.Q,
            R=self.R,
            P=self.P,
            x_min=limits.x_min,
            x_max=limits.x_max,
            u_min=-self.tau_max,
            u_max=self.tau_max,
            affine=False,
            residual=qdd,
            W=self.R_u,
            slack_l1=self.slack_l1,
            slack_l2=self.slack_l2,
            name=_fld(field_prefix, "ocp") if field_prefix else "ocp",
            stage_scale=self.stage_scale,
            **path,
        )
        ocp = apply_cost_options(self, ocp, field_prefix)  # task space (5.15) and/or jerk cost
        self.solver = RTISolver(ocp, backend_settings(self.qp_solver, qp, hpipm, field_prefix), codegen=codegen)

    def reset(self, x0: np.ndarray) -> None:
        """Initial guess: x0 repeated and the torque holding it (prior inverse dynamics, qdd = 0)."""
        x0 = np.asarray(x0, float).reshape(-1)
        super().reset(x0, _static_torque(self.forward_dynamics, x0, self.tau_max))


def _static_torque(fd: ca.Function, x0: np.ndarray, tau_max: np.ndarray) -> np.ndarray:
    """tau with qdd(x0, tau) = 0 (qdd is affine in tau), clipped to the bounds."""
    nq = tau_max.size
    a0 = np.asarray(fd(x0, np.zeros(nq))).ravel()[nq:]
    J = np.array([np.asarray(fd(x0, e)).ravel()[nq:] - a0 for e in np.eye(nq)]).T
    try:
        tau = np.linalg.solve(J, -a0)
    except np.linalg.LinAlgError:
        return np.zeros(nq)
    return np.clip(tau, -tau_max, tau_max)
