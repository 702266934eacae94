"""SQP real-time iteration (Algorithm 2) on a fixed-sparsity QP in ABSOLUTE variables: the iteration.

Each step has a preparation phase (:meth:`RTISolver.prepare`: shift the previous solution by one stage, linearise
the dynamics (eq. 3.13), margins, residuals and path constraints there, form the QP except x0) and a feedback phase
(:meth:`RTISolver.feedback`: insert the measured x0, warm-started QP solve, full step). The least-squares cost gives
the Gauss-Newton Hessian (eq. 3.15), exact here because the cost is quadratic in (x, u); solving for absolute (x, u)
equals taking the full Newton step of Algorithm 2.

Where the parts live: the QP layout (variables, rows, shift maps, back-end choice) in :mod:`gpmpc.ocp.qp_layout`,
the QP data built from the OCP in :mod:`gpmpc.ocp.qp_assembly`, the CasADi calls of the preparation phase in
:mod:`gpmpc.ocp.linearisation`, the reference solvers (SQP to convergence, IPOPT) in
:mod:`gpmpc.ocp.reference_solvers`, statuses / results / the phase profile in :mod:`gpmpc.ocp.rti_results`. With
generated C for the linearisation and a native QP back end (riccati, hpipm) the whole preparation after the reference
checks is one C call, :mod:`gpmpc.ocp.native_prepare` (the same operations; ``RTISolver._native`` is None otherwise).

QP failures (status other than ``solved``; ``solved_inaccurate`` is accepted when
``accept_inaccurate``) and non-finite linearisations never raise: the shifted previous plan is kept
and the step is reported as failed. With bound margins (chance constraints) two safeguards keep a
tightening from making the QP infeasible for good: each margin takes at most ``margin_cap`` of its box's
half-width (the tightened box never collapses to a point), and a QP that fails with margins is solved once
more without them (status ``solved_untightened``: the nominal box, i.e. the mean dynamics without chance
constraints, for this step).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from time import perf_counter_ns

import casadi as ca
import numpy as np

from gpmpc.control.base import StepResult
from gpmpc.errors import NonFiniteDataError, SolverError
from gpmpc.ocp.codegen import codegen_settings
from gpmpc.ocp.eq_presolve import EqualityPresolve
from gpmpc.ocp.native_prepare import native_prepare
from gpmpc.ocp.problem import OCP
from gpmpc.ocp.qp import SOLVED, SOLVED_INACCURATE, QPResult, make_qp_backend
from gpmpc.ocp.qp_layout import backend_settings
from gpmpc.ocp.reference_solvers import solve_ipopt, solve_sqp
from gpmpc.ocp.rti_results import (
    DEFAULT_IPOPT_OPTIONS,
    NON_FINITE_LINEARISATION,
    SOLVED_UNTIGHTENED,
    PhaseProfile,
    SQPResult,
)
from gpmpc.ocp.rti_setup import RTIStructure

log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_IPOPT_OPTIONS",
    "NON_FINITE_LINEARISATION",
    "SOLVED_UNTIGHTENED",
    "PhaseProfile",
    "RTISolver",
    "SQPResult",
]


class RTISolver(RTIStructure):
    """SQP-RTI engine for an :class:`~gpmpc.ocp.problem.OCP`.

    qp_settings: QP back-end settings (optional key ``backend``: ``"osqp"`` (default), ``"riccati"`` (our generated
    Riccati interior-point solver), ``"hpipm"`` (HPIPM's C API; both use CasADi's HPIPM interface when no compiler is
    found) or ``"hpipm_casadi"``; the rest goes to the adapter, see :data:`gpmpc.ocp.qp.osqp_.DEFAULT_OSQP_SETTINGS`,
    :data:`gpmpc.ocp.qp.riccati.DEFAULT_RICCATI_SETTINGS`, :data:`gpmpc.ocp.qp.hpipm_native.DEFAULT_NATIVE_SETTINGS`
    and :data:`gpmpc.ocp.qp.hpipm_.DEFAULT_HPIPM_SETTINGS`). accept_inaccurate: treat
    ``solved_inaccurate`` as a usable solution (default True: the iterate satisfies the relaxed
    tolerances and is better than the shifted plan). ipopt_options: options for :meth:`solve_ipopt`.
    codegen: code generation of the linearisation (bool or mapping, see
    :func:`gpmpc.ocp.codegen.codegen_settings`; default None = CasADi VM).
    unconstrained_first: try the equality-constrained minimiser before the QP solver in every feedback and skip
    the solver when it satisfies all inequalities (exact; :mod:`gpmpc.ocp.eq_presolve`). Applies only to QPs that
    do not change between steps apart from vectors (affine dynamics, constant Hessian, no path constraints or
    margins: linear MPC); elsewhere it is ignored and ``presolve`` is None.

    ``profile`` (:class:`~gpmpc.ocp.rti_results.PhaseProfile`) holds the timing breakdown of the last prepare()
    and feedback().
    """

    def __init__(
        self,
        ocp: OCP,
        qp_settings: Mapping | None = None,
        *,
        accept_inaccurate: bool = True,
        ipopt_options: Mapping | None = None,
        codegen: bool | Mapping | None = None,
        unconstrained_first: bool = False,
    ) -> None:
        self.ocp = ocp
        self.codegen = codegen_settings(codegen)
        self.compile_s = 0.0  # code generation + compilation time of this instance [s]
        self.compiled = False  # True when the linearisation runs generated C
        self.N, self.nx, self.nu = ocp.N, ocp.nx, ocp.nu
        self.accept_inaccurate = bool(accept_inaccurate)
        self.ipopt_options = {**DEFAULT_IPOPT_OPTIONS, **dict(ipopt_options or {})}
        build = {k: self.codegen[k] for k in ("cache_dir", "compiler", "flags")}
        self.qp = make_qp_backend(*backend_settings(ocp, qp_settings, build, self._fixed_qp_matrices()))
        self._init_layout()
        self._init_iterates()
        self._init_vectors()
        self._init_stage_calls()
        P_qp, A_qp = self._init_matrices()
        self._nonfinite = False
        self._prepared = False
        self._t_prep = 0.0
        self.last_qp: QPResult | None = None
        self.profile = PhaseProfile()
        self._ipopt: ca.Function | None = None
        self._initial_linearisation()
        self.setup_ms = self.qp.setup(P_qp, self._q, A_qp, self._l, self._u)
        self.qp.bind_arrays(self._q, P_qp.data, self._Ax, self._l, self._u, self._zb, self._yb)
        self.presolve: EqualityPresolve | None = None
        if unconstrained_first and self._fixed_qp_matrices():
            self.presolve = EqualityPresolve(P_qp, A_qp, self._nX + self._nU, (self.N + 1) * self.nx)
        self._qp_bits = self._qp_changes()  # fixed by the OCP and the presolve choice
        self._native = native_prepare(self)
        self.reset(np.zeros(self.nx))

    @property
    def margins(self) -> np.ndarray:
        """(N+1, nx) bound margins of the current linearisation (zeros without a margin hook)."""
        return self._margins.copy()

    @property
    def linearisation_point(self) -> tuple[np.ndarray, np.ndarray]:
        """(xb (N+1, nx), ub (N, nu)) of the last prepare(): the (shifted) previous solution."""
        return self._xb.copy(), self._ub.copy()

    @property
    def solution(self) -> tuple[np.ndarray, np.ndarray]:
        """Current plan (x (N+1, nx), u (N, nu)), copies."""
        x = self._z[: self._nX].reshape(self.N + 1, self.nx)
        u = self._z[self._nX : self._nX + self._nU].reshape(self.N, self.nu)
        return x.copy(), u.copy()

    def bounds_active(self, tol: float = 1e-6) -> bool:
        """True when the current plan touches (or, soft, exceeds) a bound of the x box of stages 1..N (shrunk by
        the margins) or of the u box, within tol (1 + |bound|); path constraints are not checked."""
        x, u = self.solution
        lo, hi = self._l_xb, self._u_xb  # soft: the bounds of x + s >= lo and x - s <= hi
        near = lambda v, b: np.isfinite(b) & (np.abs(v - b) <= tol * (1.0 + np.abs(b)))  # noqa: E731
        return bool(
            np.any((x[1:] <= lo) | near(x[1:], lo) | (x[1:] >= hi) | near(x[1:], hi))
            or np.any(near(u, self.ocp.u_min) | near(u, self.ocp.u_max))
        )

    def reset(self, x0: np.ndarray, u0: np.ndarray | None = None) -> None:
        """Initial guess: x0 (nx,) repeated over the horizon, inputs u0 (nu,) repeated (default
        zero), zero multipliers."""
        x0 = self._check_x0(x0)
        self._z[: self._nX] = np.tile(x0, self.N + 1)
        self._z[self._nX :] = 0.0  # inputs and slacks
        if u0 is not None:
            self._z[self._nX : self._nX + self._nU] = np.tile(np.asarray(u0, float).reshape(self.nu), self.N)
        self._y[:] = 0.0
        self._zb[:] = self._z
        self._yb[:] = 0.0
        self._prepared = False
        self._compute_margins()

    @property
    def params(self) -> np.ndarray:
        """(N+1, n_p) stage parameters of the last prepare() (copy; zeros until given)."""
        return self._params.copy()

    def set_params(self, params: np.ndarray) -> None:
        """Store stage parameters (N+1, n_p): row i is p_i of stage i, row N the terminal one."""
        p = np.asarray(params, dtype=float)
        if p.ndim == 1 and p.size == self.n_p:
            p = np.broadcast_to(p, (self.N + 1, self.n_p))
        if p.shape != self._params.shape:
            raise SolverError(
                "rti",
                f"params have shape {p.shape}, expected {self._params.shape}",
                "pass one parameter row per stage 0..N (OCP.n_p columns)",
            )
        if not np.isfinite(p).all():
            raise NonFiniteDataError("params", tuple(np.argwhere(~np.isfinite(p))[0].tolist()))
        np.copyto(self._params, p)

    def prepare(self, ref: np.ndarray, shift: bool = True, params: np.ndarray | None = None) -> float:
        """Preparation phase (Algorithm 2): shift, linearise, margins, form the QP except x0.

        ref: (N+1, nx) reference states r_0..r_N. shift=False re-linearises at the current plan (SQP
        mode). params: (N+1, n_p) stage parameters (row i: stage i, row N: terminal; a (n_p,) vector is
        used for every stage); None keeps the previous ones (zeros initially). q and the Jacobians (incl.
        the KKT refactorisation) are sent to the solver here; the bound vectors (c_i, margins, path
        bounds) go with x0 in feedback()'s single vector update. Returns ms.
        """
        t0 = perf_counter_ns()
        ref = np.asarray(ref, dtype=float)
        if ref.shape != (self.N + 1, self.nx):
            raise SolverError(
                "rti",
                f"reference has shape {ref.shape}, expected {(self.N + 1, self.nx)}",
                "pass one reference state per stage 0..N",
            )
        if not np.isfinite(ref).all():
            raise NonFiniteDataError("reference", tuple(np.argwhere(~np.isfinite(ref))[0].tolist()))
        if params is not None:
            self.set_params(params)
        if self._native is not None:  # the same operations in one C call (gpmpc.ocp.native_prepare)
            np.copyto(self._native.ref, ref)
            t_c = perf_counter_ns()
            self._nonfinite = self._native(shift)
            t1 = perf_counter_ns()
            if not self._nonfinite:
                self.qp.mark_gathered(self._qp_bits)
            return self._prepared_in(t0, t1, t1 - t_c)
        if shift:
            self._z.take(self._perm_z, out=self._zb, mode="clip")  # indices valid by construction
            self._y.take(self._perm_y, out=self._yb, mode="clip")
        else:
            np.copyto(self._zb, self._z)
            np.copyto(self._yb, self._y)
        self._nonfinite = False
        fused = self._fused is not None
        if fused:  # one call for every CasADi output, one finiteness check (a non-finite sum flags it)
            self._fused()
            self._nonfinite = not math.isfinite(float(self._prep.sum()))
        if not self.ocp.affine and not self._nonfinite:
            if not fused:
                self._lin()
            if fused or np.isfinite(self._linbuf).all():
                self._Ax[self._pos_jac] = self._lin_jac  # -A_i, -B_i of the dynamics rows (3.13)
                np.copyto(self._l_dyn, self._lin_c)
                np.copyto(self._u_dyn, self._lin_c)
            else:
                self._nonfinite = True
        if (
            self.ocp.margin_fn is not None
            and not self._nonfinite
            and not self._compute_margins(evaluate=not (fused and self._margin_call is not None))
        ):
            self._nonfinite = True
        # cost (3.14): gradient -Q r_i, -P r_N  (the Hessian is constant)
        np.matmul(ref[: self.N], self._negQ, out=self._qx)
        np.matmul(self._negP, ref[self.N], out=self._qN)
        if self._gn is not None and not self._nonfinite:  # Gauss-Newton terms of the residuals (3.15)
            if not fused:
                self._gn()
            if fused or math.isfinite(float(self._gn_Hall.sum() + self._gn_g.sum() + self._gn_gN.sum())):
                np.add(self._gn_base, self._gn_Hall.take(self._gn_src, mode="clip"), out=self._gn_tmp)
                self._Px[self._gn_pos] = self._gn_tmp
                self._qx += self._gn_g[:, : self.nx]
                self._qN += self._gn_gN
                np.copyto(self._qu, self._gn_g[:, self.nx :])  # R has no linear term
            else:
                self._nonfinite = True
        if self._hcall is not None and not self._nonfinite and not self._update_path(evaluate=not fused):
            self._nonfinite = True  # linearised path constraints
        t_qp = perf_counter_ns()
        if not self._nonfinite:
            self.qp.update_bound(q=True, Px=bool(self._qp_bits & 2), Ax=bool(self._qp_bits & 4))
        t1 = perf_counter_ns()
        self.profile.prep_qp_ns = t1 - t_qp
        return self._prepared_in(t0, t1, 0)

    def _qp_changes(self) -> int:
        """The QP data a prepare() changes: bit 0 q, bit 1 the Hessian values, bit 2 the constraint values."""
        if self._gn is not None and self.presolve is None:  # Gauss-Newton blocks (with fixed matrices: unchanged)
            return 7
        return 1 if self.ocp.affine and self._hcall is None else 5

    def _prepared_in(self, t0: int, t1: int, native_ns: int) -> float:
        """Mark the QP prepared and record the phase's time (t0, t1: perf_counter_ns at its start and end); ms."""
        self._prepared = True
        prof = self.profile
        prof.prep_ns, prof.prep_native_ns = t1 - t0, native_ns
        if native_ns:
            prof.prep_qp_ns = 0
        self._t_prep = (t1 - t0) * 1e-6
        return self._t_prep

    def feedback(self, x0: np.ndarray) -> StepResult:
        """Feedback phase: insert x0 (nx,), warm-started QP solve, full step.

        Never raises on QP failure or a non-finite linearisation (see the module docstring)."""
        t0 = perf_counter_ns()
        self.profile.start_feedback()
        if not self._prepared:
            raise SolverError("rti", "feedback() called without prepare()", "call prepare(ref) before every feedback")
        x0 = self._check_x0(x0)
        self._prepared = False
        nx = self.nx
        if self._nonfinite:
            return self._fallback(NON_FINITE_LINEARISATION, 0, t0)
        self._l[:nx] = x0
        self._u[:nx] = x0
        if self.presolve is not None and self.presolve.solve(self._q, self._l, self._u, self._z, self._y):
            self.profile.presolved = True
            return self._result(SOLVED, False, 0, t0)  # no inequality active: the QP solution, no solver call
        res = self._solve_qp()
        status, usable = res.status, self._usable(res)
        if not usable and self.ocp.margin_fn is not None and np.any(self._margins[1:] > 0):
            iters = res.iterations  # the tightened set is empty or too small: the nominal box for this step
            self._l_xb[:] = self._xmin
            self._u_xb[:] = self._xmax
            res = self._solve_qp()
            res.iterations += iters
            status, usable = SOLVED_UNTIGHTENED, self._usable(res)
        if not usable:
            log.debug("RTI QP failed with status %s; keeping the shifted plan", res.status)
            return self._fallback(res.status, res.iterations, t0)
        np.copyto(self._z, res.x)
        np.copyto(self._y, res.y)
        return self._result(status, False, res.iterations, t0)

    def _solve_qp(self) -> QPResult:
        """Send the bound vectors and the warm start (zb, yb) to the back end and solve, timed into ``profile``."""
        t0 = perf_counter_ns()
        res = self.qp.solve_feedback()  # the arrays bound at setup; one C call on the native back ends
        t2 = perf_counter_ns()
        prof = self.profile
        data_ns = int(res.update_ms * 1e6)
        prof.qp_data_ns += data_ns
        prof.qp_ns += t2 - t0 - data_ns
        prof.qp_calls += 1
        prof.qp_core_ms += res.solve_ms
        self.last_qp = res
        return res

    def _usable(self, res: QPResult) -> bool:
        ok = res.status == SOLVED or (self.accept_inaccurate and res.status == SOLVED_INACCURATE)
        return ok and bool(np.isfinite(res.x).all())

    def solve_sqp(
        self, x0: np.ndarray, ref: np.ndarray, max_iter: int = 50, tol: float = 1e-9, params: np.ndarray | None = None
    ) -> SQPResult:
        """Full SQP: RTI steps without shift until max|z_k+1 - z_k| < tol or max_iter (the "sqp"
        mode); params as in :meth:`prepare` (:func:`gpmpc.ocp.reference_solvers.solve_sqp`)."""
        return solve_sqp(self, x0, ref, max_iter, tol, params)

    def solve_ipopt(self, x0: np.ndarray, ref: np.ndarray, params: np.ndarray | None = None) -> StepResult:
        """Reference solve of the same OCP with IPOPT, margins fixed at the current linearisation's
        values; params (N+1, n_p) as in :meth:`prepare` (None: the stored ones; they are stored).

        Starts from the current plan and does not change the RTI state. ``t_feedback_ms`` is the
        IPOPT wall time (:func:`gpmpc.ocp.reference_solvers.solve_ipopt`).
        """
        return solve_ipopt(self, x0, ref, params)

    def _compute_margins(self, evaluate: bool = True) -> bool:
        """Evaluate the margin hook on (xb, ub) (unless already done by the merged call) and write
        the shrunk x box; False when non-finite."""
        h = self.ocp.margin_fn
        if h is None:
            return True
        if evaluate and self._margin_call is not None:
            self._margin_call()
        elif evaluate:
            m = np.asarray(h(self._xb.copy(), self._ub.copy()), dtype=float)
            if m.shape != self._margins.shape:
                raise SolverError(
                    "rti",
                    f"margin hook returned shape {m.shape}, expected {self._margins.shape}",
                    "return one margin per state and stage 0..N",
                )
            np.copyto(self._margins, m)
        if not np.isfinite(self._margins).all():
            return False
        np.maximum(self._margins, 0.0, out=self._margins)
        np.minimum(self._margins, self._margin_cap, out=self._margins)  # the tightened box never collapses
        m = self._margins[1:]
        np.add(self._xmin, m, out=self._l_xb)
        np.subtract(self._xmax, m, out=self._u_xb)
        return True

    def _fallback(self, status: str, iters: int, t0: int) -> StepResult:
        np.copyto(self._z, self._zb)
        np.copyto(self._y, self._yb)
        return self._result(status, True, iters, t0)

    def _result(self, status: str, failed: bool, iters: int, t0: int) -> StepResult:
        """The step's result from z; t0: perf_counter_ns() at the start of feedback()."""
        nX = self._nX
        x_plan = self._z[:nX].reshape(self.N + 1, self.nx).copy()
        u_plan = self._z[nX : nX + self._nU].reshape(self.N, self.nu).copy()
        prof = self.profile
        prof.qp_iterations = int(iters)
        prof.feedback_ns = perf_counter_ns() - t0
        return StepResult(
            u=u_plan[0].copy(),
            x_plan=x_plan,
            u_plan=u_plan,
            status=status,
            failed=failed,
            qp_iter=int(iters),
            t_prep_ms=self._t_prep,
            t_feedback_ms=prof.feedback_ns * 1e-6,
            margins=self._margins.copy() if self.ocp.margin_fn is not None else None,
        )
