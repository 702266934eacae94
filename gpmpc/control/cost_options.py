"""Optional cost terms every joint-space controller can add to its OCP: the task-space pose error (5.11-5.15)
and the jerk cost by input-rate augmentation (§5.1.2).

A controller calls :func:`configure_cost_options` in its constructor and passes its OCP through
:func:`apply_cost_options` before creating the RTI solver; :class:`gpmpc.control.base.RTIController` then maps
references and states to the (possibly augmented) OCP.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import casadi as ca
import numpy as np
import scipy.linalg as sla

from gpmpc.control.task_space import TaskSpaceCost, base_params, pose_error_function, task_space_residuals
from gpmpc.errors import ConfigError
from gpmpc.ocp.input_rate import InputRateState, augment_input_rate
from gpmpc.ocp.problem import OCP


def _fld(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def configure_cost_options(
    ctrl, *, jerk_weight=None, task_space: Mapping | None = None, kinematics=None, field_prefix: str = ""
) -> None:
    """Validate and store the options on ``ctrl``: ``task`` (TaskSpaceCost or None), ``kinematics``,
    ``jerk_weight`` ((nu,) or None) and ``reference_kind`` ("pose" with a task-space cost, else "joint")."""
    ctrl.task = TaskSpaceCost.from_config(task_space, _fld(field_prefix, "task_space"))
    if ctrl.task is not None and kinematics is None:
        raise ConfigError(
            _fld(field_prefix, "task_space"),
            "a task-space cost needs the robot kinematics",
            "build the controller with kinematics=robot.prior_model (gpmpc.stages.rollout does)",
        )
    ctrl.kinematics = kinematics
    ctrl.reference_kind = "pose" if ctrl.task is not None else "joint"
    # floating base (5.46): the closed loop appends the measured base pose (7) to every pose reference row
    ctrl.base_params = base_params(kinematics) if ctrl.task is not None else 0
    ctrl.jerk_weight = None
    if jerk_weight is not None:
        S = np.asarray(list(np.atleast_1d(jerk_weight)), dtype=float).reshape(-1)
        if S.shape != (ctrl.nu,) or not np.all(np.isfinite(S)) or np.any(S < 0):
            raise ConfigError(
                _fld(field_prefix, "jerk_weight"),
                f"needs {ctrl.nu} finite non-negative weights, got {S.tolist()}",
                f"e.g. jerk_weight: {[5e-4] * ctrl.nu} (null = no jerk cost)",
            )
        ctrl.jerk_weight = S


def apply_cost_options(ctrl, ocp: OCP, field_prefix: str = "") -> OCP:
    """``ocp`` with the pose-error cost replacing the state tracking (task space) and the input-rate state
    augmentation (jerk cost); sets ``ctrl.rate`` (InputRateState or None)."""
    if getattr(ctrl, "task", None) is not None:
        err = pose_error_function(ctrl.kinematics)
        stage, terminal = task_space_residuals(err, ocp.nx, ocp.nu, extra=ocp.residual)
        W = ctrl.task.Q if ocp.residual is None else sla.block_diag(ctrl.task.Q, ocp.W)
        n_pose, F = err.size1_in(1), ocp.F
        if ocp.n_p:  # the controller's own stage parameters (GP-MPC's online dictionary) follow the pose rows
            stage, terminal, F = _pose_first(stage, terminal, F, n_pose, ocp.n_p, ocp.nx, ocp.nu)
        ocp = replace(ocp, F=F, residual=stage, W=W, terminal_residual=terminal, W_N=ctrl.task.P, n_p=n_pose + ocp.n_p)
    ctrl.rate = None
    if getattr(ctrl, "jerk_weight", None) is not None:
        ocp = augment_input_rate(ocp, ctrl.jerk_weight, ctrl.ts, _fld(field_prefix, "jerk_weight"))
        ctrl.rate = InputRateState(ctrl.nx, ctrl.nu)
    return ocp


def _pose_first(stage, terminal, F, n_pose: int, n_own: int, nx: int, nu: int):
    """The task-space residuals and the dynamics on p = [pose reference (n_pose); the dynamics' own (n_own)]."""
    mx = any(f.is_a("MXFunction") for f in (stage, terminal, F))
    sym = ca.MX if mx else ca.SX
    x, u, p = sym.sym("x", nx), sym.sym("u", nu), sym.sym("p", n_pose + n_own)
    pose, own = p[:n_pose], p[n_pose:]
    return (
        ca.Function(stage.name(), [x, u, p], [stage(x, u, pose)]),
        ca.Function(terminal.name(), [x, p], [terminal(x, pose)]),
        ca.Function(F.name(), [x, u, p], F.call([x, u, own])),
    )
