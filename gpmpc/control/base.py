"""Controller interface and the per-step result every controller returns."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, replace

import numpy as np


@dataclass
class StepResult:
    """Outcome of one control step.

    u: (nu,) first input applied (joint-acceleration command for the feedback-linearised
    controllers); x_plan: (N+1, nx) predicted states, x_plan[1] is the one-step prediction that gets
    logged; u_plan: (N, nu) planned inputs; status: QP status string or
    ``"non_finite_linearisation"``; failed: True when the step fell back to the shifted previous
    plan; qp_iter: QP solver iterations; t_prep_ms / t_feedback_ms: wall time of the preparation /
    feedback phase of THIS step [ms]; margins: (N+1, nx) chance-constraint tightening used, None
    without tightening.
    """

    u: np.ndarray
    x_plan: np.ndarray
    u_plan: np.ndarray
    status: str
    failed: bool
    qp_iter: int
    t_prep_ms: float
    t_feedback_ms: float
    margins: np.ndarray | None = None


class Controller(ABC):
    """A receding-horizon controller split into preparation and feedback phases (Algorithm 2).

    Per control step call ``prepare(ref)`` (may run before the state is sampled), then
    ``feedback(x0)``.
    """

    name: str
    #: what ``StepResult.u`` is: "acceleration" (feedback-linearised, torque via the prior inverse
    #: dynamics (5.1)) or "torque" (applied directly, e.g. the NMPC (5.6))
    input_kind: str = "acceleration"
    nx: int
    nu: int
    horizon: int

    @abstractmethod
    def reset(self, x0: np.ndarray) -> None:
        """Initialise the internal plan at state x0 (nx,): states repeated, zero inputs."""

    @abstractmethod
    def prepare(self, ref: np.ndarray) -> float:
        """Preparation phase for the reference ref (N+1, nx); returns its wall time [ms]."""

    @abstractmethod
    def feedback(self, x0: np.ndarray) -> StepResult:
        """Feedback phase for the sampled state x0 (nx,); returns the step result."""


class RTIController(Controller):
    """Controller whose phases are those of a wrapped :class:`gpmpc.ocp.rti.RTISolver` (``self.solver``).

    Two optional cost terms change what the solver sees (gpmpc/control/cost_options.py): with ``rate`` (input-rate
    augmentation for the jerk cost) the solver state is [x; u_prev] and u_prev is the last feedback's input; with
    ``reference_kind == "pose"`` (task-space cost) the reference rows are tool poses [p; quaternion] passed as
    the stage parameters, and the state reference is zero (unweighted).
    """

    solver = None  # set by subclasses to an RTISolver
    rate = None  # InputRateState when the OCP is input-rate augmented
    reference_kind: str = "joint"
    #: (n_own,) stage parameters of the controller's own, the same for every stage (e.g. GP-MPC's online dictionary),
    #: given to the solver in every prepare() after the pose rows of a task-space reference; None: none
    own_params: np.ndarray | None = None

    def reset(self, x0: np.ndarray, u0: np.ndarray | None = None) -> None:
        if self.rate is None:
            self.solver.reset(x0, u0)
            return
        self.rate.reset(u0)
        self.solver.reset(self.rate.augment(x0).copy(), u0)

    def prepare(self, ref: np.ndarray) -> float:
        ref = np.asarray(ref, dtype=float)
        own = self.own_params
        if self.reference_kind == "pose":
            params = ref if own is None else np.hstack([ref, np.broadcast_to(own, (ref.shape[0], own.size))])
            return self.solver.prepare(np.zeros((ref.shape[0], self.solver.nx)), params=params)
        return self.solver.prepare(ref if self.rate is None else self.rate.augment_reference(ref), params=own)

    def feedback(self, x0: np.ndarray) -> StepResult:
        if self.rate is None:
            return self.solver.feedback(x0)
        res = self.solver.feedback(self.rate.augment(x0))
        self.rate.u_prev = res.u.copy()
        nx = self.nx
        return replace(res, x_plan=res.x_plan[:, :nx], margins=None if res.margins is None else res.margins[:, :nx])
