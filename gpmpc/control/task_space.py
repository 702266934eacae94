"""Task-space pose-error cost of the MPCs (thesis §5.1.2, eqs. 5.10-5.15).

The stage parameter is the reference pose p_i = [r^p (3) [m]; r^o (4), unit quaternion [w, x, y, z]] and the
residual is the pose error e = [r^p - h^p(q); e^o(h^o(q), r^o)] (5.11, 5.13), e^o the sign-invariant vector part of
r^o* (x) h^o(q) (so the cost is invariant to q -> -q of either quaternion). Kinematics: the prior model's tool frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.geometry.rotations import ca_quat_error_vector

#: size of the stage parameter: reference position (3) + reference quaternion (4)
POSE_PARAMS = 7


@dataclass(frozen=True)
class TaskSpaceCost:
    """Pose-error weights: Q = diag(pose_weight) (6,) on [position; orientation] and P = terminal_scale Q."""

    pose_weight: np.ndarray
    terminal_scale: float

    @classmethod
    def from_config(cls, cfg: Mapping | None, field: str) -> TaskSpaceCost | None:
        if cfg is None:
            return None
        try:
            w = np.asarray(list(cfg["pose_weight"]), dtype=float).reshape(-1)
            scale = float(cfg.get("terminal_scale", 20.0))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(
                f"{field}.pose_weight",
                f"invalid task-space cost: {exc}",
                "e.g. task_space: {pose_weight: [1e4, 1e4, 1e4, 1e4, 1e4, 1e4], terminal_scale: 20}",
            ) from None
        if w.shape != (6,) or not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
            raise ConfigError(
                f"{field}.pose_weight",
                f"needs 6 finite weights >= 0 (not all 0), got {w.tolist()}",
                "position (3) then orientation (3) weights, e.g. [1e4] * 6",
            )
        if not (np.isfinite(scale) and scale >= 0):
            raise ConfigError(f"{field}.terminal_scale", f"must be >= 0, got {scale}", "e.g. terminal_scale: 20")
        return cls(w, scale)

    @property
    def Q(self) -> np.ndarray:
        return np.diag(self.pose_weight)

    @property
    def P(self) -> np.ndarray:
        return self.terminal_scale * np.diag(self.pose_weight)


def base_params(kinematics) -> int:
    """Size of the base-pose stage parameter of ``kinematics`` (7 for a floating base, eq. 5.46; else 0)."""
    return int(getattr(kinematics, "base_params", 0) or 0)


def pose_error_function(kinematics, name: str = "pose_error") -> ca.Function:
    """casadi.Function (q (nq,1), p) -> e (6,1) from a model with ``casadi_forward_kinematics()``.

    p = pose_ref (7,1) for a fixed base. For a floating base (``kinematics.base_params`` = 7, with
    ``casadi_forward_kinematics_param()``: (q, base pose) -> inertial tool pose) p = [pose_ref (7); base pose (7)]:
    the base pose [r_s (3); Q_s (4)] is a stage parameter, held constant over the horizon (5.46).
    """
    nb = base_params(kinematics)
    attr = "casadi_forward_kinematics_param" if nb else "casadi_forward_kinematics"
    if not hasattr(kinematics, attr):
        raise ConfigError(
            "controller.mpc.task_space",
            f"{type(kinematics).__name__} has no 3-D tool kinematics",
            "task-space control needs a URDF robot (robot=ur10e or robot=space3)",
        )
    fk = getattr(kinematics, attr)()
    q = ca.SX.sym("q", fk.size1_in(0))
    r = ca.SX.sym("pose_ref", POSE_PARAMS + nb)
    p, quat = fk(q, r[POSE_PARAMS:]) if nb else fk(q)
    e = ca.vertcat(r[:3] - p, ca_quat_error_vector(quat, r[3:7]))  # (5.11, 5.13)
    return ca.Function(name, [q, r], [e], ["q", "pose_ref"], ["e"])


def task_space_residuals(err: ca.Function, nx: int, nu: int, extra: ca.Function | None = None):
    """Stage residual (x, u, p) -> [e(q; p); extra(x, u)] and terminal residual (x, p) -> e(q; p) for x = [q, qd]."""
    nq = err.size1_in(0)
    sym = ca.MX if extra is not None and extra.is_a("MXFunction") else ca.SX  # keep large extras as calls
    x, u, p = sym.sym("x", nx), sym.sym("u", nu), sym.sym("p", err.size1_in(1))
    e = err(x[:nq], p)
    y = e if extra is None else ca.vertcat(e, extra(x, u))
    stage = ca.Function("y_task", [x, u, p], [y])
    terminal = ca.Function("yN_task", [x, p], [e])
    return stage, terminal
