"""Rotation representations of thesis §2.1 and Appendix A, in numpy (edges) and CasADi (inside OCPs).

Conventions (used everywhere in gpmpc):

* Quaternions are stored **scalar first**, ``q = [w, x, y, z] = [eta, eps]`` (2.4), with the Hamilton product (2.5).
* Rotation matrices are active, frame-to-parent: ``R(q)`` of (2.10), so ``R x = q ⊗ [0, x] ⊗ q*`` (2.9).
  Note: the printed (A.10)-(A.11) are the *transpose* of (2.10) (Diebel's passive convention); we follow (2.10), so
  :func:`rotation_matrix_to_quat` is the inverse of :func:`quat_to_rotation_matrix` and agrees with (A.1)-(A.2).
* Euler angles ``Θ = [phi, theta, psi]`` (roll, pitch, yaw), ZYX convention (§2.1.3): ``R = Rz(psi) Ry(theta) Rx(phi)``.
* Rotation vectors ``v = theta u`` (§2.1.2). ``quat_exp``/``quat_log`` are the pure-quaternion exponential/logarithm
  (2.12)-(2.13) on the vector part, so ``rotvec_to_quat(v) = quat_exp(v / 2)`` (A.3) and
  ``quat_to_rotvec(q) = 2 quat_log(q)`` (A.4).

numpy functions broadcast over leading axes (``(..., 4)`` quaternions, ``(..., 3)`` vectors, ``(..., 3, 3)`` matrices).
``ca_*`` functions take/return CasADi ``SX``/``MX`` column vectors (4x1, 3x1) and 3x3 matrices.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from gpmpc.errors import NumericalError

SMALL_ANGLE = 1e-6  # default switch to Taylor series for sin(n)/n etc. [rad]; error there is O(n^4) ~ 1e-24


def _f(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=float)


def skew(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix [v]x (2.3): (..., 3) -> (..., 3, 3)."""
    v = _f(v)
    z = np.zeros_like(v[..., 0])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def quat_product(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product q1 ⊗ q2 (2.5): (..., 4), (..., 4) -> (..., 4)."""
    q1, q2 = _f(q1), _f(q2)
    w1, x1, y1, z1 = (q1[..., i] for i in range(4))
    w2, x2, y2, z2 = (q2[..., i] for i in range(4))
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        -1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate q* = [w, -x, -y, -z] (2.7): (..., 4) -> (..., 4)."""
    return _f(q) * np.array([1.0, -1.0, -1.0, -1.0])


def quat_inverse(q: np.ndarray) -> np.ndarray:
    """Inverse q^-1 = q* / |q|^2 (2.6): (..., 4) -> (..., 4). Raises NumericalError for a zero quaternion."""
    q = _f(q)
    n2 = np.sum(q * q, -1, keepdims=True)
    if np.any(n2 == 0.0):
        raise NumericalError("quat_inverse", "zero quaternion has no inverse", "pass non-zero quaternions")
    return quat_conjugate(q) / n2


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """q / |q|: (..., 4) -> (..., 4). Raises NumericalError for a zero quaternion."""
    q = _f(q)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0.0):
        raise NumericalError("quat_normalize", "zero quaternion cannot be normalised", "pass non-zero quaternions")
    return q / n


def quat_canonical(q: np.ndarray) -> np.ndarray:
    """Representative with non-negative scalar part (q and -q are the same rotation, §2.1.4): (..., 4)."""
    q = _f(q)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_exp(v: np.ndarray, small_angle: float = SMALL_ANGLE) -> np.ndarray:
    """Exponential of the pure quaternion [0, v] (2.12): (..., 3) -> unit (..., 4) = [cos|v|, v sin|v| / |v|].

    ``small_angle``: below this |v| [rad], sin|v|/|v| uses its Taylor series 1 - |v|^2/6.
    """
    v = _f(v)
    n = np.linalg.norm(v, axis=-1)
    small = n < small_angle
    n_safe = np.where(small, 1.0, n)
    sinc = np.where(small, 1.0 - n * n / 6.0, np.sin(n_safe) / n_safe)
    return np.concatenate([np.cos(n)[..., None], sinc[..., None] * v], -1)


def quat_log(q: np.ndarray, small_angle: float = SMALL_ANGLE) -> np.ndarray:
    """Vector part of log q of a unit quaternion (2.13): (..., 4) -> (..., 3) = u theta/2, half the rotation vector.

    (2.13) prints theta u; with q of (2.8) the exact inverse of (2.12) is theta u / 2, as implemented here.

    Inverse of :func:`quat_exp` for |v| < pi. Uses atan2(|eps|, w) / |eps|, with the Taylor series
    (1 - |eps|^2 / (3 w^2)) / w below ``small_angle`` [-] for w > 0. For q = -1 exactly (same rotation as +1) returns 0.
    """
    q = _f(q)
    w, e = q[..., 0], q[..., 1:]
    n = np.linalg.norm(e, axis=-1)
    small = (n < small_angle) & (w > 0.0)
    w_safe = np.where(small, w, 1.0)
    n_safe = np.where(n > 0.0, n, 1.0)
    ratio = np.where(
        small, (1.0 - n * n / (3.0 * w_safe * w_safe)) / w_safe, np.where(n > 0.0, np.arctan2(n, w) / n_safe, 0.0)
    )
    return ratio[..., None] * e


def quat_power(q: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Power q^t = exp(t log q) of a unit quaternion (2.14): q (..., 4), t (...) broadcastable -> (..., 4)."""
    t = _f(t)
    return quat_exp(t[..., None] * quat_log(q))


def slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray | float, shortest: bool = True) -> np.ndarray:
    """Spherical linear interpolation q0 ⊗ (q0^-1 ⊗ q1)^s (5.24), equivalent to (5.25).

    q0, q1: unit (..., 4); s: (...) interpolation parameter (0 -> q0, 1 -> q1 or -q1), broadcast together.
    ``shortest``: flip q1 to the hemisphere of q0 first, so the path is the shorter of the two arcs (<= pi rotation).
    The result stays on q0's side of the sphere (continuous in s).
    """
    q0, q1 = _f(q0), _f(q1)
    if shortest:
        q1 = np.where(np.sum(q0 * q1, -1, keepdims=True) < 0.0, -q1, q1)
    return quat_product(q0, quat_power(quat_product(quat_inverse(q0), q1), s))


def quat_rotate(q: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Rotate vectors: vec(q ⊗ [0, x] ⊗ q*) (2.9): q (..., 4), x (..., 3) -> (..., 3)."""
    x = _f(x)
    xq = np.concatenate([np.zeros_like(x[..., :1]), x], -1)
    return quat_product(quat_product(q, xq), quat_conjugate(q))[..., 1:]


def euler_zyx_to_quat(euler: np.ndarray) -> np.ndarray:
    """ZYX Euler angles [phi, theta, psi] [rad] (..., 3) -> unit quaternion (..., 4) (A.1)."""
    h = 0.5 * _f(euler)
    cp, ct, cs = np.cos(h[..., 0]), np.cos(h[..., 1]), np.cos(h[..., 2])
    sp, st, ss = np.sin(h[..., 0]), np.sin(h[..., 1]), np.sin(h[..., 2])
    return np.stack(
        [
            cp * ct * cs + sp * st * ss,
            sp * ct * cs - cp * st * ss,
            cp * st * cs + sp * ct * ss,
            cp * ct * ss - sp * st * cs,
        ],
        -1,
    )


def quat_to_euler_zyx(q: np.ndarray) -> np.ndarray:
    """Unit quaternion (..., 4) -> ZYX Euler angles [phi, theta, psi] [rad] (..., 3) (A.2).

    phi, psi in (-pi, pi], theta in [-pi/2, pi/2]; singular (gimbal lock) at theta = +-pi/2.
    """
    q = _f(q)
    w, x, y, z = (q[..., i] for i in range(4))
    phi = np.arctan2(2 * (w * x + y * z), w * w - x * x - y * y + z * z)
    theta = -np.arcsin(np.clip(2 * (x * z - w * y), -1.0, 1.0))
    psi = np.arctan2(2 * (w * z + x * y), w * w + x * x - y * y - z * z)
    return np.stack([phi, theta, psi], -1)


def quat_to_rotation_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternion (..., 4) -> rotation matrix (..., 3, 3): (w^2 - eps'eps) I + 2 eps eps' + 2 w [eps]x (2.10)."""
    q = _f(q)
    w, e = q[..., 0], q[..., 1:]
    eye = np.broadcast_to(np.eye(3), (*w.shape, 3, 3))
    return (
        (w * w - np.sum(e * e, -1))[..., None, None] * eye
        + 2.0 * e[..., :, None] * e[..., None, :]
        + 2.0 * w[..., None, None] * skew(e)
    )


def _shepperd_branches(R, tr):
    """Shepperd's four branches of R (2.10), one per largest of (1 + tr, 1 + 2 R11 - tr, 1 + 2 R22 - tr,
    1 + 2 R33 - tr): (4 r_k^2, k = the quaternion component r_k = |q_k| of the branch, the three sums of
    off-diagonal pairs that give the other components as sum / (4 r_k)). ``R``: anything indexable as R[i][j]."""
    return [
        (1.0 + tr, 0, (R[2][1] - R[1][2], R[0][2] - R[2][0], R[1][0] - R[0][1])),
        (1.0 + R[0][0] - R[1][1] - R[2][2], 1, (R[2][1] - R[1][2], R[0][1] + R[1][0], R[0][2] + R[2][0])),
        (1.0 - R[0][0] + R[1][1] - R[2][2], 2, (R[0][2] - R[2][0], R[0][1] + R[1][0], R[1][2] + R[2][1])),
        (1.0 - R[0][0] - R[1][1] + R[2][2], 3, (R[1][0] - R[0][1], R[0][2] + R[2][0], R[1][2] + R[2][1])),
    ]


def _shepperd_candidates(R, sqrt, fmax, floor: float) -> tuple[tuple, list[list]]:
    """((trace, R11, R22, R33), the four candidate quaternions [w, x, y, z] of R): candidate k has
    r_k = sqrt(max(4 r_k^2, ``floor``)) / 2 and the other components sum / (4 r_k)."""
    tr = R[0][0] + R[1][1] + R[2][2]
    cands = []
    for arg, pos, sums in _shepperd_branches(R, tr):
        r = 0.5 * sqrt(fmax(arg, floor))
        others = iter([s_ / (4 * r) for s_ in sums])
        cands.append([r if i == pos else next(others) for i in range(4)])
    return (tr, R[0][0], R[1][1], R[2][2]), cands


def rotation_matrix_to_quat(R: np.ndarray, canonical: bool = True, floor: float = 1e-12) -> np.ndarray:
    """Rotation matrix (..., 3, 3) -> unit quaternion (..., 4), inverse of (2.10); replaces the one-branch (A.11).

    Shepperd's method: uses the branch with the largest of (trace, R11, R22, R33), so no division by a small number.
    ``canonical``: return the representative with w >= 0. ``floor``: lower bound on sqrt arguments of unused branches
    (the used one's argument is >= 1 for a rotation matrix).
    """
    R = _f(R)
    rows = [[R[..., i, j] for j in range(3)] for i in range(3)]
    with np.errstate(divide="ignore", invalid="ignore"):  # unused branches of non-rotation inputs only
        keys, cands = _shepperd_candidates(rows, np.sqrt, np.maximum, floor)
    k = np.argmax(np.stack(keys, -1), -1)
    q = np.stack([np.choose(k, [c[i] for c in cands]) for i in range(4)], -1)
    return quat_canonical(q) if canonical else q


def rotvec_to_quat(v: np.ndarray, small_angle: float = SMALL_ANGLE) -> np.ndarray:
    """Rotation vector theta u [rad] (..., 3) -> unit quaternion (..., 4) = exp(v/2) (A.3, 2.8)."""
    return quat_exp(0.5 * _f(v), small_angle)


def quat_to_rotvec(q: np.ndarray, shortest: bool = True, small_angle: float = SMALL_ANGLE) -> np.ndarray:
    """Unit quaternion (..., 4) -> rotation vector [rad] (..., 3) = 2 log q (A.4, atan2 form).

    ``shortest``: use the representative with w >= 0, so |v| <= pi.
    """
    q = quat_canonical(q) if shortest else _f(q)
    return 2.0 * quat_log(q, small_angle)


def rotvec_to_rotation_matrix(v: np.ndarray, small_angle: float = SMALL_ANGLE) -> np.ndarray:
    """Rotation vector [rad] (..., 3) -> rotation matrix (..., 3, 3), Rodrigues (2.2) (same as A.5-A.8).

    R = I + sin(n)/n [v]x + (1 - cos n)/n^2 [v]x^2 with Taylor series below n = ``small_angle``.
    """
    v = _f(v)
    n = np.linalg.norm(v, axis=-1)
    small = n < small_angle
    ns = np.where(small, 1.0, n)
    c1 = np.where(small, 1.0 - n * n / 6.0, np.sin(ns) / ns)
    c2 = np.where(small, 0.5 - n * n / 24.0, (1.0 - np.cos(ns)) / (ns * ns))
    K = skew(v)
    return np.eye(3) + c1[..., None, None] * K + c2[..., None, None] * (K @ K)


def rotation_matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) -> rotation vector [rad] (..., 3), |v| <= pi.

    Exact (via the quaternion); (A.9) is only its small-angle approximation sin(theta) u.
    """
    return quat_to_rotvec(rotation_matrix_to_quat(R))


def quat_error_vector(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Sign-invariant orientation error (5.12)-(5.13): s * vec(q_ref* ⊗ q), s = sign of the scalar part (+1 at 0).

    q, q_ref: unit (..., 4) -> (..., 3). Zero iff q and q_ref are the same rotation; equal for q and -q.
    """
    d = quat_product(quat_conjugate(q_ref), q)
    return np.where(d[..., :1] < 0.0, -1.0, 1.0) * d[..., 1:]


# ----------------------------------------------------------------------------------------------- CasADi versions


def _ca_vec(q):
    return [q[i] for i in range(q.shape[0])]


def ca_quat_product(q1, q2):
    """Hamilton product q1 ⊗ q2 (2.5) of CasADi 4x1 SX/MX/DM vectors -> 4x1."""
    w1, x1, y1, z1 = _ca_vec(q1)
    w2, x2, y2, z2 = _ca_vec(q2)
    return ca.vertcat(
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    )


def ca_quat_conjugate(q):
    """Conjugate q* (2.7) of a CasADi 4x1 vector."""
    return ca.vertcat(q[0], -q[1], -q[2], -q[3])


def ca_quat_to_rotation_matrix(q):
    """Unit quaternion 4x1 -> 3x3 rotation matrix (2.10), CasADi."""
    w = q[0]
    e = q[1:4]
    return (w * w - ca.dot(e, e)) * ca.DM.eye(3) + 2.0 * (e @ e.T) + 2.0 * w * ca.skew(e)


def ca_rotation_matrix_to_quat(R, canonical: bool = True, floor: float = 1e-12):
    """3x3 rotation matrix -> unit quaternion 4x1, branch-safe Shepperd method selected with ``ca.if_else``.

    Same branches, arithmetic and tie-breaking as :func:`rotation_matrix_to_quat`. Every branch stays finite (sqrt
    arguments floored at ``floor``), so unused branches never inject NaN into values or derivatives.
    ``canonical``: flip to w >= 0 (the only remaining discontinuity is then at 180 degree rotations).
    The tool-orientation output of :meth:`gpmpc.robots.rigid_body.RigidBodyModel.casadi_forward_kinematics`.
    """
    rows = [[R[i, j] for j in range(3)] for i in range(3)]
    (tr, r00, r11, r22), cands = _shepperd_candidates(rows, ca.sqrt, ca.fmax, floor)
    qw, qx, qy, qz = (ca.vertcat(*c) for c in cands)
    use_w = ca.logic_and(ca.logic_and(tr >= r00, tr >= r11), tr >= r22)
    use_x = ca.logic_and(r00 >= r11, r00 >= r22)
    q = ca.if_else(use_w, qw, ca.if_else(use_x, qx, ca.if_else(r11 >= r22, qy, qz)))
    if canonical:
        q = ca.if_else(q[0] < 0, -q, q)
    return q


def ca_quat_error_vector(q, q_ref):
    """Sign-invariant orientation error (5.12)-(5.13), CasADi: s * vec(q_ref* ⊗ q) with s = sign(scalar), +1 at 0.

    Smooth (bilinear) wherever the error rotation is below 180 degrees, so it suits Gauss-Newton; the cost
    |e|^2 is invariant to q -> -q and q_ref -> -q_ref.
    """
    d = ca_quat_product(ca_quat_conjugate(q_ref), q)
    return ca.if_else(d[0] < 0.0, -d[1:4], d[1:4])
