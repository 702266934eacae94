"""Random task-space references (family ``pose_curve`` of :mod:`gpmpc.trajectories.random`): a 3-D trefoil (6.6) or
a spatial Lissajous curve (D.1) with random size, speed, phases and centre and a fixed orientation, built by the
existing :class:`gpmpc.trajectories.pose.PoseReference`.

The robot starts on the curve: q0 solves the inverse kinematics of the pose at t = 0 (damped Gauss-Newton on the
prior kinematics, started from the experiment's q0 so the arm keeps its elbow/wrist branch). A draw is accepted
when the inverse kinematics follow the whole check window (residual below ``ik_tol``, smallest singular value of
the pose Jacobian above ``min_singular_value``, away from singular configurations) and the joint trajectory keeps
``safety`` x the joint limits there.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.geometry.rotations import quat_error_vector, quat_to_rotation_matrix
from gpmpc.trajectories.random import (
    FIELD,
    SampledReference,
    _Cfg,
    _exhausted,
    _get,
    blending_config,
    check_settings,
    derivative,
    interval,
    positive,
    trackable,
)

POSE_SHAPES = ("trefoil3d", "lissajous3d")
FD_STEP = 1e-6  # finite-difference step of the IK Jacobian [rad]


def _residual(kin: Any, q: np.ndarray, p_ref: np.ndarray, quat_ref: np.ndarray) -> np.ndarray:
    p, quat = kin.forward_kinematics(q)
    return np.concatenate([np.asarray(p) - p_ref, quat_error_vector(np.asarray(quat), quat_ref)])


def _jacobian(kin: Any, q: np.ndarray, r: np.ndarray, p_ref: np.ndarray, quat_ref: np.ndarray) -> np.ndarray:
    """d residual / dq (6, nq): from the model's geometric Jacobian where the kinematics offer it (a fixed base
    placed in the world, :class:`gpmpc.robots.world_frame.WorldFrameKinematics`; the orientation rows to first
    order, 1/2 R_ref^T J_w), else by finite differences."""
    model, R = getattr(kin, "model", None), getattr(kin, "R", None)
    if model is not None and R is not None and hasattr(model, "jacobian"):
        Jg = np.asarray(model.jacobian(q), float)
        return np.vstack([R @ Jg[:3], 0.5 * quat_to_rotation_matrix(quat_ref).T @ (R @ Jg[3:])])
    J = np.empty((6, q.size))
    for j in range(q.size):
        dq = np.zeros_like(q)
        dq[j] = FD_STEP
        J[:, j] = (_residual(kin, q + dq, p_ref, quat_ref) - r) / FD_STEP
    return J


def solve_ik(
    kin: Any, q_start: np.ndarray, p_ref: np.ndarray, quat_ref: np.ndarray, tol: float, iterations: int = 100
) -> tuple[np.ndarray, float, float]:
    """Joint angles (nq,) reaching the pose (p_ref (3,) [m], unit quaternion quat_ref (4,)) from ``q_start``, by
    damped Gauss-Newton on a finite-difference Jacobian. Returns (q, residual norm, smallest singular value of the
    pose Jacobian at q)."""
    q = np.asarray(q_start, float).copy()
    sigma = 0.0
    for _ in range(iterations):
        r = _residual(kin, q, p_ref, quat_ref)
        J = _jacobian(kin, q, r, p_ref, quat_ref)
        sigma = float(np.linalg.svd(J, compute_uv=False)[-1])
        if np.linalg.norm(r) < tol:
            return q, float(np.linalg.norm(r)), sigma
        step = np.linalg.solve(J.T @ J + 1e-6 * np.eye(q.size), J.T @ r)
        q = q - step * min(1.0, 0.5 / max(np.max(np.abs(step)), 1e-12))  # at most 0.5 rad per joint and iteration
    r = _residual(kin, q, p_ref, quat_ref)
    return q, float(np.linalg.norm(r)), sigma


def _draw(cfg: Any, rng: np.random.Generator, blend: dict[str, Any]) -> dict[str, Any]:
    shapes = [str(s) for s in _get(cfg, "shapes")]
    shape = shapes[int(rng.integers(len(shapes)))]
    if shape not in POSE_SHAPES:
        raise ConfigError(f"{FIELD}.shapes", f"unknown pose shape '{shape}'", f"use {list(POSE_SHAPES)}")
    centre = np.asarray(list(_get(cfg, "centre")), float)
    spread = np.asarray(list(_get(cfg, "centre_spread")), float)
    if centre.shape != (3,) or spread.shape != (3,):
        raise ConfigError(f"{FIELD}.centre", "centre and centre_spread need 3 values each [m]", "e.g. [0.2, 0.7, 1.3]")
    p = _get(cfg, shape)
    field = f"{FIELD}.{shape}"
    out: dict[str, Any] = {
        "name": f"random_{shape}",
        "kind": shape,
        "a": float(rng.uniform(*interval(p, "a", field))),
        "omega": float(rng.uniform(*interval(p, "omega", field))),
        "centre": (centre + rng.uniform(-1.0, 1.0, 3) * spread).tolist(),
        "orientation_euler_zyx_deg": [float(v) for v in _get(cfg, "orientation_euler_zyx_deg")],
        "blending": blend,
    }
    if shape == "lissajous3d":
        n, m = [float(v) for v in _get(p, "n", field)], [float(v) for v in _get(p, "m", field)]
        out.update(
            n=n[int(rng.integers(len(n)))],
            m=m[int(rng.integers(len(m)))],
            phi=float(rng.uniform(0.0, 2.0 * np.pi)),
            psi=float(rng.uniform(0.0, 2.0 * np.pi)),
        )
    return out


def joint_path(
    traj: dict[str, Any], robot: Any, q_start: np.ndarray, t: np.ndarray, tol: float, sigma_min: float
) -> np.ndarray | None:
    """Joint angles (T, nq) along the unblended pose curve of ``traj`` on the grid t, each IK started from the
    previous solution (None when the IK fails or passes near a singular configuration)."""
    from gpmpc.trajectories.pose import PoseReference

    ref = PoseReference.from_config(_Cfg(traj))
    pos, quat, _ = ref.target(t)
    q, rows = np.asarray(q_start, float), []
    for k in range(t.size):
        guess = q if k < 2 else 2.0 * rows[-1] - rows[-2]  # extrapolated along the path: few iterations
        q, res, sigma = solve_ik(robot.kinematics, guess, pos[k], quat[k], tol)
        if res > tol or sigma < sigma_min:
            return None
        rows.append(q)
    return np.array(rows)


def sample_pose(cfg: Any, rng: np.random.Generator, robot: Any, q_nominal: np.ndarray) -> SampledReference:
    """Draw a ``pose_curve`` reference (see the module docstring)."""
    if getattr(robot, "kinematics", None) is None:
        raise ConfigError("robot.name", f"robot '{robot.name}' has no tool kinematics", "use a pose-capable robot")
    safety, t, attempts, stride = check_settings(cfg)
    blend = blending_config(cfg)
    tol, sigma_min = positive(cfg, "ik_tol"), positive(cfg, "min_singular_value")
    for attempt in range(1, attempts + 1):
        traj = _draw(cfg, rng, blend)
        q = joint_path(traj, robot, q_nominal, t, tol, sigma_min)
        if q is None:
            continue
        qd = derivative(q, t)
        if trackable(stride, q, qd, derivative(qd, t), robot, safety):
            return SampledReference(traj, q[0].copy(), attempt)
    raise _exhausted(attempts)


def pose_at(traj: dict[str, Any], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unblended position (T, 3) and quaternion (T, 4) of a drawn pose reference (for checks)."""
    from gpmpc.trajectories.pose import PoseReference

    pos, quat, _ = PoseReference.from_config(_Cfg(traj)).target(t)
    return pos, quat
