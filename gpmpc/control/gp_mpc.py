"""GP-MPC on the feedback-linearised arm (eq. 5.9): mean dynamics with a GP disturbance (4.41),
covariance propagated along the shifted previous solution (4.42)-(4.44), two-sided chance
constraints (4.51), solved by SQP-RTI (Algorithm 2). Certainty-equivalent cost (4.46): the trace
terms of (4.53a) are constant under the shifted-solution approximation (section 4.4.7) and are
dropped.
"""

from __future__ import annotations

from collections.abc import Mapping
from time import perf_counter_ns

import casadi as ca
import numpy as np

from gpmpc.control.base import RTIController, StepResult
from gpmpc.control.chance import (
    _check_gp,
    gp_mean_jacobian,
    split_horizon_function,
    stagewise_margins,
    tightening_factor,
)
from gpmpc.control.double_integrator import disturbance_matrix
from gpmpc.control.linear_mpc import _fld, backend_settings, feedback_linearised_weights, init_joint_space, tracking_ocp
from gpmpc.control.online_gp import SEKernel, SlidingDictionary, correction_function, parse_online
from gpmpc.control.variance_gate import gated_gp, parse_variance_gate
from gpmpc.errors import ConfigError
from gpmpc.ocp.rti import RTISolver
from gpmpc.ocp.stagefns import symbol_order


class GPMPC(RTIController):
    """GP-MPC (5.9) with x = [q, qd], u = joint acceleration, z = [q, qd, u] as GP input.

    limits, ts, horizon, q_weight, qd_weight, r_weight, terminal, qp, qp_solver, hpipm, codegen,
    soft_state, jerk_weight, task_space, kinematics, cost_convention, field_prefix: as in LinearMPC
    (the Riccati terminal weight uses the nominal double integrator). gp: casadi.Function z (nx+nu,
    1) -> (mean (nq,1), latent variance (nq,1)) of the disturbance d (5.7). gp_noise_var: (nq,) GP
    noise variances Sigma_w. epsilon: violation probability of each two-sided bound (default 0.0456
    = 2 sigma). tighten: apply (4.51) on q and qd of stages 1..N. include_process_noise: add Sigma_w
    to the propagation. margin_cap: the largest share of a state box's half-width a margin may take (< 1: the
    tightened box never collapses; a QP infeasible with the margins is solved once more without them, see
    :mod:`gpmpc.ocp.rti`). variance_gate: None (off: the GP's mean as it is) or {power, floor}: the OCP's
    dynamics (and the mean Jacobian of the covariance propagation) use the mean scaled by
    w = clip((1 - var/sigma_f^2)/(1 - floor), 0, 1)^power (:mod:`gpmpc.control.variance_gate`); the variance, hence
    the tightening, is the GP's. :meth:`gp_eval` logs the GP itself, ungated. online: None (off) or {size, stride}:
    a sliding dictionary of the last measured residuals of the planning GP corrects its mean online
    (:mod:`gpmpc.control.online_gp`; its stage parameters follow the pose rows in task space); it needs
    gp_hyperparameters {lengthscales (nq, 3 nq), signal_var (nq,), noise_var (nq,)} in original units (the trained
    GP's). The time of its update is part of the reported preparation time.
    """

    name = "gp_mpc"

    def __init__(
        self,
        *,
        limits,
        ts: float,
        horizon: int,
        q_weight,
        qd_weight,
        r_weight,
        gp: ca.Function,
        gp_noise_var,
        epsilon: float = 0.0456,
        tighten: bool = True,
        include_process_noise: bool = True,
        margin_cap: float = 0.9,
        variance_gate: Mapping | None = None,
        online: Mapping | None = None,
        gp_hyperparameters: Mapping | None = None,
        terminal="riccati",
        qp: Mapping | None = None,
        qp_solver: str = "osqp",
        hpipm: Mapping | None = None,
        codegen: Mapping | None = None,
        soft_state: Mapping | None = None,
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
        nq = self.nq
        feedback_linearised_weights(self, q_weight, qd_weight, r_weight, terminal, field_prefix)
        self.Bd = disturbance_matrix(nq, self.ts)  # (5.8)
        try:
            _check_gp(gp, self.nx, self.nu, nq)
        except ConfigError as exc:
            raise ConfigError(_fld(field_prefix, "gp"), exc.problem, exc.fix) from None
        self.gp = gp
        self.variance_gate = parse_variance_gate(variance_gate, _fld(field_prefix, "variance_gate"))
        # the GP the OCP plans with: gp itself when the gate is off (the OCP then is the ungated one, bit for bit)
        plan_gp = gp if self.variance_gate is None else gated_gp(gp, self.variance_gate, _fld(field_prefix, "gp"))
        self.plan_gp = plan_gp
        nv = np.asarray(list(np.atleast_1d(gp_noise_var)), dtype=float).reshape(-1)
        if nv.shape != (nq,) or not np.all(np.isfinite(nv)) or np.any(nv < 0):
            raise ConfigError(
                _fld(field_prefix, "gp_noise_var"),
                f"needs {nq} finite non-negative variances, got {nv.tolist()}",
                "take the likelihood noise variances of the trained GP",
            )
        self.gp_noise_var = nv
        try:
            self.kappa = tightening_factor(epsilon)
        except ConfigError as exc:
            raise ConfigError(_fld(field_prefix, "epsilon"), exc.problem, exc.fix) from None
        self.epsilon = float(epsilon)
        self.tighten = bool(tighten)
        self.include_process_noise = bool(include_process_noise)

        self.online = self._online_dictionary(online, gp_hyperparameters, field_prefix)
        sym = symbol_order(plan_gp)[0]  # an MX GP (large, matrix operations) keeps MX dynamics: no inlining
        x = sym.sym("x", self.nx)
        u = sym.sym("u", self.nu)
        z = ca.vertcat(x, u)
        outs = plan_gp.call([z])
        mu = ca.reshape(outs[0], nq, 1)
        dmu = gp_mean_jacobian(plan_gp, z, outs)  # (nq, nx + nu)
        ins, n_p = [x, u], 0
        if self.online is not None:  # mu_off + c (online_gp), Z_W and alpha as stage parameters
            corr = correction_function(self.online.kernel, self.online.W)
            n_p = corr.size1_in(1)
            p = sym.sym("p", n_p)
            c, dc = corr.call([z, p])
            mu, dmu, ins = mu + c, dmu + dc, [x, u, p]
        Bd = ca.DM(self.Bd)
        nominal = ca.mtimes(ca.DM(self.A), x) + ca.mtimes(ca.DM(self.B), u)
        prior = ca.Function("prior", [x, u], [nominal])
        jx = ca.DM(self.A) + ca.mtimes(Bd, dmu[:, : self.nx])
        ju = ca.DM(self.B) + ca.mtimes(Bd, dmu[:, self.nx :])
        F = ca.Function(  # (4.41)/(5.9b) with its Jacobians (A_i, B_i) of the linearisation (3.13)
            "gp_dynamics", ins, [nominal + ca.mtimes(Bd, mu), jx, ju]
        )
        self.dynamics = F
        margins = stages = None
        if self.tighten:
            stages = stagewise_margins(
                plan_gp,
                prior,
                self.Bd,
                self.horizon,
                self.epsilon,
                self.gp_noise_var if self.include_process_noise else None,
            )
            margins = split_horizon_function(stages, self.nx, self.nu, self.horizon)
        ocp = tracking_ocp(
            self,
            F,
            affine=False,
            margin_fn=margins,
            margin_stages=stages,
            margin_cap=margin_cap,
            field_prefix=field_prefix,
            n_p=n_p,
        )
        self.solver = RTISolver(ocp, backend_settings(self.qp_solver, qp, hpipm, field_prefix), codegen=codegen)

        self._gp_in, self._gp_mean, self._gp_var = np.zeros(self.nx + self.nu), np.zeros(nq), np.zeros(nq)
        self._gp_buf, self._gp_trig = _bound_call(gp, self._gp_in, self._gp_mean, self._gp_var)
        self._online_ns = 0
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # (x_k, u_k) of the last feedback
        self._sample: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (x_k, u_k, x_k+1), not yet taken
        if self.online is not None:  # the planning GP's mean alone: the prior of the online residuals
            zm = sym.sym("z", self.nx + self.nu)
            mean_fn = ca.Function("plan_mean", [zm], [plan_gp.call([zm])[0]])
            self._plan_in, self._plan_mean = np.zeros(self.nx + self.nu), np.zeros(nq)
            self._plan_buf, self._plan_trig = _bound_call(mean_fn, self._plan_in, self._plan_mean)
            self._pinv_bd = np.linalg.pinv(self.Bd)

    def _online_dictionary(self, online, hyperparameters, prefix: str) -> SlidingDictionary | None:
        settings = parse_online(online, _fld(prefix, "online"))
        if settings is None:
            return None
        if hyperparameters is None:
            raise ConfigError(
                _fld(prefix, "gp_hyperparameters"),
                "the online dictionary needs the GP's kernel hyperparameters",
                "pass gp_hyperparameters (gpmpc.stages.rollout passes the trained GP's)",
            )
        kernel = SEKernel.of(hyperparameters, self.nq, self.nx + self.nu, _fld(prefix, "gp_hyperparameters"))
        dictionary = SlidingDictionary(kernel, settings)
        self.own_params = dictionary.params  # updated in place by the dictionary, passed in every prepare()
        return dictionary

    def reset(self, x0: np.ndarray, u0: np.ndarray | None = None) -> None:
        super().reset(x0, u0)
        self._last = self._sample = None
        if self.online is not None:
            self.online.reset()

    def prepare(self, ref: np.ndarray) -> float:
        """As :meth:`RTIController.prepare`, after taking the newest residual sample into the online dictionary."""
        if self.online is None:
            return super().prepare(ref)
        t0 = perf_counter_ns()
        if self._sample is not None:
            x, u, x_next = self._sample
            self._sample = None
            self._plan_in[: self.nx], self._plan_in[self.nx :] = x, u
            self._plan_trig()
            y = self._pinv_bd @ (x_next - self.A @ x - self.B @ u)  # (4.33)
            self.online.add(self._plan_in, y - self._plan_mean)  # add() copies z into its slot
        self._online_ns = perf_counter_ns() - t0
        return super().prepare(ref) + self._online_ns * 1e-6

    def feedback(self, x0: np.ndarray) -> StepResult:
        res = super().feedback(x0)
        if self.online is None:
            return res
        x = np.asarray(x0, dtype=float).reshape(-1)[: self.nx].copy()
        if self._last is not None:
            self._sample = (*self._last, x)
        self._last = (x, res.u)  # res.u is the step's own copy
        res.t_prep_ms += self._online_ns * 1e-6
        return res

    def gp_eval(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """GP disturbance mean (nq,) and latent variance (nq,) at x (nx,), u (nu,), for logging."""
        self._gp_in[: self.nx] = np.asarray(x, dtype=float).reshape(-1)
        self._gp_in[self.nx :] = np.asarray(u, dtype=float).reshape(-1)
        self._gp_trig()
        return self._gp_mean.copy(), self._gp_var.copy()


def _bound_call(fn: ca.Function, arg: np.ndarray, *results: np.ndarray):
    """(buffer, trigger) of ``fn`` with input 0 and outputs 0, 1, .. bound to the given float64 arrays: each call of
    the trigger evaluates fn in place, without allocating (keep the buffer alive with the trigger)."""
    buf, trig = fn.buffer()
    buf.set_arg(0, memoryview(arg))
    for i, res in enumerate(results):
        buf.set_res(i, memoryview(res))
    return buf, trig
