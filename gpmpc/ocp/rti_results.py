"""What the RTI engine reports: extra status strings, the SQP result, the per-call phase profile, IPOPT defaults.

The lowest layer of the RTI modules (imports nothing else of gpmpc.ocp); :mod:`gpmpc.ocp.rti` re-exports every name.
"""

from __future__ import annotations

from dataclasses import dataclass

from gpmpc.control.base import StepResult

#: status of a step whose linearisation (dynamics, margins, residuals or path constraints) is not finite
NON_FINITE_LINEARISATION = "non_finite_linearisation"
#: status of a step whose QP failed with the chance-constraint margins and was solved on the nominal box
SOLVED_UNTIGHTENED = "solved_untightened"

#: IPOPT options of :meth:`gpmpc.ocp.rti.RTISolver.solve_ipopt` (overridable with ``ipopt_options``).
DEFAULT_IPOPT_OPTIONS: dict = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-12,
    "ipopt.constr_viol_tol": 1e-12,
    "ipopt.max_iter": 500,
    "print_time": False,
}


@dataclass
class SQPResult:
    """Outcome of :meth:`gpmpc.ocp.rti.RTISolver.solve_sqp`: last step, iterations used, convergence flag and last
    step size (max-norm of the change of z between the last two iterates)."""

    step: StepResult
    iterations: int
    converged: bool
    step_norm: float


@dataclass
class PhaseProfile:
    """Timing breakdown of the last prepare() and feedback() [ns, perf_counter_ns], overwritten in place per call.

    prep_ns: the whole prepare(); prep_qp_ns: its QP back-end update (matrix/vector transfer and, for OSQP, the KKT
    refactorisation); prep_native_ns: the one C call that does the whole preparation after the reference checks when
    it runs in C (:mod:`gpmpc.ocp.native_prepare`; then prep_qp_ns is 0, the update being inside it), else 0.
    feedback_ns: the whole feedback(); qp_ns: the back end's solve() calls (the solver itself plus the adapter's
    solution mapping); qp_data_ns: the feedback's back-end update and warm start (bound vectors, primal/dual guess;
    0 on the native back ends riccati and hpipm, whose one C call per feedback moves the data inside qp_ns,
    :mod:`gpmpc.ocp.qp.native_glue`); qp_core_ms: the back end's own solve time (its ``QPResult.solve_ms``: the C
    call for HPIPM, OSQP's solve_time); qp_calls: solver calls (0: no solver call, e.g. the equality presolve or a
    non-finite linearisation; 2: retried without margins); qp_iterations: solver iterations of the step; presolved:
    the equality presolve gave the QP solution. The Python overhead of a phase is its total minus its QP part and its
    C call.
    """

    prep_ns: int = 0
    prep_qp_ns: int = 0
    prep_native_ns: int = 0
    feedback_ns: int = 0
    qp_ns: int = 0
    qp_data_ns: int = 0
    qp_core_ms: float = 0.0
    qp_calls: int = 0
    qp_iterations: int = 0
    presolved: bool = False

    def start_feedback(self) -> None:
        """Clear the feedback fields (the prepare fields stay those of the matching prepare())."""
        self.feedback_ns = self.qp_ns = self.qp_data_ns = self.qp_calls = self.qp_iterations = 0
        self.qp_core_ms = 0.0
        self.presolved = False
