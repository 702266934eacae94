"""Free-floating base + serial arm with zero momentum: reduced joint-space dynamics (thesis §5.3.1, eqs. 5.26-5.44).

Symbols: q (nq,) joint angles [rad], qd (nq,) [rad/s], qdd (nq,) [rad/s^2], tau (nq,) joint torques [N m];
v_b = [v; w] (6,) the base twist [m/s; rad/s] in the BASE frame at the base centre of mass (eq. 5.42). The URDF
root link is the base and its link frame must be at the base COM; then v_b is Pinocchio's free-flyer LOCAL velocity.
No gravity (space). With zero linear and angular momentum (5.38) the reduced dynamics (5.39) are

    tau = M*(q) qdd + C*(q, qd) qd + F_v qd,         M* = M_m - M_sm^T M_s^-1 M_sm                    (5.40)

with M_full = [[M_s, M_sm], [M_sm^T, M_m]] the floating-base mass matrix at the identity base pose (5.28). C* qd
is computed efficiently as the Schur reduction of the floating-base equations M_full [v_b'; qdd] + h = [0; tau]:
C* qd = h_m - M_sm^T M_s^-1 h_b, with h = RNEA(q, [v_b; qd], 0) (zero accelerations) and v_b from (5.42). This
equals the Euler-Lagrange form (5.41) of Nanos and Papadopoulos (2017), C* = d(M* qd)/dq - 1/2 (d(qd^T M*)/dq)^T;
the thesis prints M_s where M_m is meant in its first two terms (tests/robots/test_free_floating.py checks the
equality by CasADi AD of eqs. 5.27-5.37).

The CasADi functions reuse the joint transforms and link inertias of a fixed-base
:class:`~gpmpc.robots.rigid_body.RigidBodyModel` of the same URDF (arm relative to the base) and run a CRBA for
M_s, M_sm, M_m and one RNEA in SX. M_s^-1 is applied in closed form through the system COM (there the composite
inertia is blockdiag(m I, I_c)); I_c (3x3) and M* (nq x nq) are solved by an unrolled LDL^T: no symbolic inverse.
Kinematics are in the BASE frame; :class:`gpmpc.robots.space3.FloatingBaseKinematics` maps them to the inertial
frame with the base pose as a parameter (5.46).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from gpmpc.errors import ArtifactError, ConfigError, MissingInputError
from gpmpc.geometry.rotations import quat_exp, quat_normalize, quat_product, quat_to_rotation_matrix, skew
from gpmpc.robots.rigid_body import RigidBodyModel, _cross_force, _cross_motion, _skew

URDF_PRODUCER = "python tools/write_space3_urdf.py --out data/robots"
_IDENTITY_BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])  # Pinocchio free-flyer q: p (3), quat [x, y, z, w]


def ldl_factor_sx(A: ca.SX) -> tuple[list[list], list]:
    """Unrolled LDL^T of a small symmetric positive definite SX matrix A (n, n): (L unit lower as nested lists, D)."""
    n = A.shape[0]
    L: list[list] = [[None] * n for _ in range(n)]
    D: list = [None] * n
    for j in range(n):
        D[j] = A[j, j] - sum((L[j][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0))
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0))) / D[j]
    return L, D


def _lower_solve(L: list[list], B: ca.SX) -> ca.SX:
    """Solve L Y = B for the unit lower factor L: B (n, k) -> Y (n, k)."""
    n, cols = len(L), []
    for c in range(B.shape[1]):
        y: list = [None] * n
        for i in range(n):
            y[i] = B[i, c] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))
        cols.append(ca.vertcat(*y))
    return ca.horzcat(*cols)


def _upper_solve(L: list[list], D: list, Y: ca.SX) -> ca.SX:
    """Solve D L^T X = Y: Y (n, k) -> X (n, k)."""
    n, cols = len(L), []
    for c in range(Y.shape[1]):
        x: list = [None] * n
        for i in reversed(range(n)):
            x[i] = Y[i, c] / D[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)


def ldl_solve_sx(A: ca.SX, B: ca.SX) -> ca.SX:
    """Solve A X = B for a small symmetric positive definite SX matrix A (n, n) by an unrolled LDL^T (no pivoting,
    no square roots, no symbolic inverse): B (n, k) -> X (n, k). O(n^3) scalar operations; meant for n <= ~6."""
    L, D = ldl_factor_sx(A)
    return _upper_solve(L, D, _lower_solve(L, B))


class _BaseInertiaSolver:
    """M_s^-1 in closed form through the system COM c (base frame): M_s = X_c^T blockdiag(m I, I_c) X_c with
    X_c = [[I, -[c]x], [0, I]], so M_s^-1 = X_c^-1 blockdiag(I/m, I_c^-1) X_c^-T; I_c (3x3) by LDL^T.

    system: composite inertia (m, h = m c, I_O) of the whole system about the base origin, base axes."""

    def __init__(self, m: float, system: tuple) -> None:
        _, h, I_o = system
        self.m = m
        self.Cx = _skew(h / m)
        self.L, self.D = ldl_factor_sx(I_o + m * ca.mtimes(self.Cx, self.Cx))  # I_c = I_O + m [c]x [c]x

    def half(self, B: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(B_lin, L^-1 (X_c^-T B)_ang) for B (6, k): then B1^T M_s^-1 B2 = lin1^T lin2 / m + Z1^T D^-1 Z2."""
        return B[:3, :], _lower_solve(self.L, B[3:, :] - ca.mtimes(self.Cx, B[:3, :]))

    def quad(self, W1: tuple[ca.SX, ca.SX], W2: tuple[ca.SX, ca.SX]) -> ca.SX:
        """B1^T M_s^-1 B2 (k1, k2) from the halves of B1, B2."""
        Dinv = ca.diag(ca.vertcat(*[1 / d for d in self.D]))
        return ca.mtimes(W1[0].T, W2[0]) / self.m + ca.mtimes([W1[1].T, Dinv, W2[1]])

    def solve(self, B: ca.SX) -> ca.SX:
        """M_s^-1 B (6, k)."""
        lin, Z = self.half(B)
        z_ang = _upper_solve(self.L, self.D, Z)
        return ca.vertcat(lin / self.m + ca.mtimes(self.Cx, z_ang), z_ang)


# ---- spatial algebra on SX with inertias as (m, h = m c, I_O): cheaper than 6x6 products -------------------------
def _inertia_apply(m: float, h: ca.SX, I_o: ca.SX, v: ca.SX) -> ca.SX:
    """Spatial inertia [[m I, -[h]x], [[h]x, I_O]] times a motion v (6,) [lin; ang] -> force (6,)."""
    return ca.vertcat(m * v[:3] - ca.cross(h, v[3:]), ca.cross(h, v[:3]) + ca.mtimes(I_o, v[3:]))


def _inertia_to_parent(R: ca.SX, p: ca.DM, m: float, h: ca.SX, I_o: ca.SX) -> tuple[float, ca.SX, ca.SX]:
    """Inertia (m, h, I_O) of a child frame expressed in its parent, for the placement (R, p) of the child:
    h' = R h + m p, I_O' = R I_O R^T - m [p]x^2 - [p]x [R h]x - [R h]x [p]x (parallel axis theorem)."""
    Rh = ca.mtimes(R, h)
    P, H = _skew(ca.SX(p)), _skew(Rh)
    I_p = ca.mtimes([R, I_o, R.T]) - m * ca.mtimes(P, P) - ca.mtimes(P, H) - ca.mtimes(H, P)
    return m, Rh + m * ca.SX(p), I_p


def _motion_to_child(R: ca.SX, p: ca.DM, v: ca.SX) -> ca.SX:
    """Parent motion v (6,) in the child frame at placement (R, p): [R^T (v - p x w); R^T w]."""
    return ca.vertcat(ca.mtimes(R.T, v[:3] - ca.cross(ca.SX(p), v[3:])), ca.mtimes(R.T, v[3:]))


def _force_to_parent(R: ca.SX, p: ca.DM, f: ca.SX) -> ca.SX:
    """Child force f (6,) [f; n] in the parent frame: [R f; R n + p x R f]."""
    fl = ca.mtimes(R, f[:3])
    return ca.vertcat(fl, ca.mtimes(R, f[3:]) + ca.cross(ca.SX(p), fl))


def integrate_base_pose(
    p: np.ndarray, quat: np.ndarray, v_b: np.ndarray, w_b: np.ndarray, dt: float, method: str = "euler"
) -> tuple[np.ndarray, np.ndarray]:
    """One step of the base pose kinematics (5.43): p' = R_b^I(Q) v_b, Q' = E(Q) w_b, renormalised.

    p (3,) [m] and quat (4,) [w, x, y, z] of the base in the inertial frame; v_b (3,) [m/s], w_b (3,) [rad/s] the
    base twist in the BASE frame (5.42); dt [s]. E(Q) = 1/2 [-eps^T; eta I + [eps]x] (4, 3) is (5.44) for a
    body-frame w with Hamilton quaternions (Q' = 1/2 Q (x) [0; w]); the printed transpose, eta I - [eps]x, belongs to
    an inertial-frame w. ``method``: "euler" (explicit Euler step of 5.43 + renormalisation) or "exp" (exact for a
    constant twist over dt in the attitude: Q (x) exp(w dt / 2); position still by Euler). Returns (p, quat) next.
    """
    p, quat = np.asarray(p, dtype=float).reshape(3), np.asarray(quat, dtype=float).reshape(4)
    v_b, w_b = np.asarray(v_b, dtype=float).reshape(3), np.asarray(w_b, dtype=float).reshape(3)
    if method not in ("euler", "exp"):
        raise ConfigError("integrate_base_pose.method", f"unknown method '{method}'", "use 'euler' or 'exp'")
    p_next = p + dt * quat_to_rotation_matrix(quat) @ v_b  # (5.43), first row
    if method == "exp":
        return p_next, quat_normalize(quat_product(quat, quat_exp(0.5 * dt * w_b)))
    eta, eps = quat[0], quat[1:]
    E = 0.5 * np.vstack([-eps[None, :], eta * np.eye(3) + skew(eps)])  # (5.44), body-frame w
    return p_next, quat_normalize(quat + dt * E @ w_b)


class FreeFloatingModel:
    """Zero-momentum reduced dynamics of a free-floating base with a revolute arm, loaded from a URDF (§5.3.1).

    Same interface as :class:`~gpmpc.robots.rigid_body.RigidBodyModel` where it applies (mass_matrix = M*, bias =
    C* qd + F_v qd, inverse/forward dynamics, kinematics in the base frame, CasADi functions), so controllers and the
    closed loop use it unchanged. ``gravity`` is always 0.

    Args:
        urdf_path: URDF whose root link is the base, link frame at the base COM (e.g. data/robots/space3.urdf).
        tool_frame: tool frame name (default ``ee``).
        viscous_friction: F_v (nq,) [N m s/rad]; None means zero (prior model).
        sx_prune_tol: see :class:`RigidBodyModel` (CasADi functions only; 0 = exact).
        com_tol: largest accepted distance [m] of the root link's COM from its frame origin.
    """

    def __init__(
        self,
        urdf_path: str | Path,
        tool_frame: str = "ee",
        viscous_friction: np.ndarray | None = None,
        sx_prune_tol: float = 0.0,
        com_tol: float = 1e-9,
    ) -> None:
        self.urdf_path = Path(urdf_path)
        if not self.urdf_path.is_file():
            raise MissingInputError(self.urdf_path, URDF_PRODUCER)
        self.arm = RigidBodyModel(
            self.urdf_path,
            tool_frame=tool_frame,
            gravity=0.0,
            viscous_friction=viscous_friction,
            sx_prune_tol=sx_prune_tol,
        )
        self.nq = self.arm.nq
        self.joint_names = list(self.arm.joint_names)
        self.tool_frame = tool_frame
        self.gravity = 0.0
        self.viscous_friction = self.arm.viscous_friction
        self.model = pin.buildModelFromUrdf(str(self.urdf_path), pin.JointModelFreeFlyer())
        m = self.model
        if m.nv != 6 + self.nq or m.joints[1].shortname() != "JointModelFreeFlyer":
            raise ArtifactError(self.urdf_path, f"free-flyer model has nv={m.nv}, expected {6 + self.nq}")
        base = m.inertias[1]
        if float(base.mass) <= 0 or float(np.linalg.norm(base.lever)) > com_tol:
            raise ArtifactError(
                self.urdf_path,
                f"root link needs mass > 0 and its COM at the frame origin, got "
                f"mass {base.mass}, COM {base.lever.tolist()}",
                "put the root link frame at the base centre of mass (inertial origin 0 0 0)",
            )
        m.gravity.linear = np.zeros(3)
        self._data = m.createData()
        self._tool_id = m.getFrameId(tool_frame)
        self.total_mass = float(sum(m.inertias[i].mass for i in range(1, m.njoints)))
        Ib = np.where(np.abs(base.inertia) < self.arm.sx_prune_tol, 0.0, base.inertia)  # about the base COM
        self._base_params = (float(base.mass), ca.SX.zeros(3, 1), ca.SX(ca.sparsify(ca.DM(Ib))))

    # ---- numpy via Pinocchio (free-flyer model at the identity base pose) ------------------------------------------
    def _qf(self, q: np.ndarray) -> np.ndarray:
        return np.r_[_IDENTITY_BASE, np.asarray(q, dtype=float).reshape(self.nq)]

    def full_mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Floating-base mass matrix M_full (6+nq, 6+nq) (5.28), base velocity [v; w] in the base frame (CRBA)."""
        M = pin.crba(self.model, self._data, self._qf(q))
        return np.triu(M) + np.triu(M, 1).T

    def _blocks(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        M = self.full_mass_matrix(q)
        return M[:6, :6], M[:6, 6:], M[6:, 6:]

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Reduced mass matrix M*(q) (nq, nq) [kg m^2] (5.40)."""
        Ms, Msm, Mm = self._blocks(q)
        Mr = Mm - Msm.T @ np.linalg.solve(Ms, Msm)
        return 0.5 * (Mr + Mr.T)

    def base_twist(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Base twist [v; w] (6,) [m/s; rad/s] in the base frame at the base COM for zero momentum (5.42)."""
        Ms, Msm, _ = self._blocks(q)
        return -np.linalg.solve(Ms, Msm @ np.asarray(qd, dtype=float))

    def _coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        qd = np.asarray(qd, dtype=float)
        Ms, Msm, _ = self._blocks(q)
        vb = -np.linalg.solve(Ms, Msm @ qd)  # (5.42)
        h = pin.nonLinearEffects(self.model, self._data, self._qf(q), np.r_[vb, qd])
        return h[6:] - Msm.T @ np.linalg.solve(Ms, h[:6])  # Schur reduction of M_full a + h = [0; tau]

    def bias(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C*(q, qd) qd + F_v qd (nq,) [N m]."""
        return self._coriolis(q, qd) + self.viscous_friction * np.asarray(qd, dtype=float)

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """tau = M* qdd + C* qd + F_v qd (nq,) [N m] (5.39 with friction)."""
        return self.mass_matrix(q) @ np.asarray(qdd, dtype=float) + self.bias(q, qd)

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """qdd (nq,) [rad/s^2]: floating-base ABA with zero base wrench and v_b from (5.42)."""
        qd = np.asarray(qd, dtype=float)
        tau_full = np.r_[np.zeros(6), np.asarray(tau, dtype=float) - self.viscous_friction * qd]
        a = pin.aba(self.model, self._data, self._qf(q), np.r_[self.base_twist(q, qd), qd], tau_full)
        return np.asarray(a[6:], dtype=float).copy()

    def forward_kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool position p (3,) [m] and quaternion [w, x, y, z] (4,) in the BASE frame."""
        return self.arm.forward_kinematics(q)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Fixed-base geometric Jacobian (6, nq) of the tool relative to the base, [linear; angular] in base axes."""
        return self.arm.jacobian(q)

    def generalized_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Generalised Jacobian (6, nq) (Umetani and Yoshida): inertial tool twist, base axes, for zero momentum."""
        qf = self._qf(q)
        J = pin.computeFrameJacobian(self.model, self._data, qf, self._tool_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        Ms, Msm, _ = self._blocks(q)
        return J[:, 6:] - J[:, :6] @ np.linalg.solve(Ms, Msm)

    # ---- symbolic building blocks (vector spatial algebra: inertias as (m, h = m c, I_O) about the joint origin) ---
    def _link_params(self) -> list[tuple[float, ca.SX, ca.SX]]:
        """Link inertias (m, h (3,1), I_O (3,3)) in their joint frames, from the 6x6 matrices (SX constants)."""
        out = []
        for M6 in self.arm._inertias:
            h = np.array([M6[5, 1], M6[3, 2], M6[4, 0]])  # lower-left block is [h]x
            out.append((float(M6[0, 0]), ca.SX(ca.sparsify(ca.DM(h))), ca.SX(ca.sparsify(ca.DM(M6[3:, 3:])))))
        return out

    def _crba_sx(self, T: list[tuple[ca.SX, ca.SX]]) -> tuple[tuple, ca.SX, ca.SX]:
        """Floating-base CRBA: (system composite (m, h, I_O) at the base COM, M_sm (6,nq), M_m (nq,nq)) in SX.

        T: parent-to-joint placements (R, p) of :meth:`RigidBodyModel._joint_transforms`."""
        n, parents = self.nq, self.arm._parents
        comp = self._link_params()
        base = self._base_params
        for i in reversed(range(n)):  # composite inertias, leaves to root
            up = _inertia_to_parent(*T[i], *comp[i])
            k = parents[i]
            if k < 0:
                base = tuple(a + b for a, b in zip(base, up, strict=True))
            else:
                comp[k] = tuple(a + b for a, b in zip(comp[k], up, strict=True))
        Mm, Msm = ca.SX(n, n), ca.SX(6, n)
        for j in range(n):
            _, h, I_o = comp[j]
            a = ca.DM(self.arm._axes[j])
            f = ca.vertcat(ca.cross(a, h), ca.mtimes(I_o, a))  # composite inertia times S_j = [0; a_j]
            Mm[j, j] = ca.dot(a, f[3:])
            k = j
            while parents[k] >= 0:
                f = _force_to_parent(*T[k], f)
                k = parents[k]
                Mm[k, j] = Mm[j, k] = ca.dot(ca.DM(self.arm._axes[k]), f[3:])
            Msm[:, j] = _force_to_parent(*T[k], f)
        return base, Msm, Mm

    def _bias_rnea_sx(self, T: list[tuple[ca.SX, ca.SX]], vb: ca.SX, qd: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Floating-base RNEA at zero accelerations, no gravity: h_b (6,1), h_m (nq,1)."""
        n, parents, links = self.nq, self.arm._parents, self._link_params()
        fb = _cross_force(vb, _inertia_apply(*self._base_params, vb))
        v, acc, f = [], [], []
        for i in range(n):
            Sqd = ca.vertcat(ca.SX.zeros(3), ca.DM(self.arm._axes[i]) * qd[i])
            pi = parents[i]
            vi = _motion_to_child(*T[i], vb if pi < 0 else v[pi]) + Sqd
            ai = _cross_motion(vi, Sqd) if pi < 0 else _motion_to_child(*T[i], acc[pi]) + _cross_motion(vi, Sqd)
            v.append(vi)
            acc.append(ai)
            f.append(_inertia_apply(*links[i], ai) + _cross_force(vi, _inertia_apply(*links[i], vi)))
        hm = [None] * n
        for i in reversed(range(n)):
            hm[i] = ca.dot(ca.DM(self.arm._axes[i]), f[i][3:])
            up = _force_to_parent(*T[i], f[i])
            if parents[i] < 0:
                fb = fb + up
            else:
                f[parents[i]] = f[parents[i]] + up
        return fb, ca.vertcat(*hm)

    def _reduced_sx(self, q: ca.SX, qd: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(M* (nq,nq), C* qd (nq,1), v_b (6,1)) in SX (5.40, 5.42, Schur form of 5.41)."""
        T = self.arm._joint_transforms(q)
        system, Msm, Mm = self._crba_sx(T)
        Ms = _BaseInertiaSolver(self.total_mass, system)
        vb = -Ms.solve(ca.mtimes(Msm, qd))  # (5.42)
        hb, hm = self._bias_rnea_sx(T, vb, qd)
        W = Ms.half(Msm)
        N = Ms.quad(W, W)  # M_sm^T M_s^-1 M_sm, symmetric by construction
        return Mm - N, hm - Ms.quad(W, Ms.half(hb)), vb  # (5.40), Schur form of (5.41)

    # ---- CasADi functions ------------------------------------------------------------------------------------------
    def casadi_mass_matrix(self, name: str = "mass_matrix") -> ca.Function:
        """CasADi SX function q (nq,1) -> M* (nq,nq) (5.40)."""
        q = ca.SX.sym("q", self.nq)
        return ca.Function(name, [q], [self._reduced_sx(q, ca.SX.zeros(self.nq))[0]], ["q"], ["M"])

    def casadi_forward_dynamics(self, name: str = "fd") -> ca.Function:
        """CasADi SX function (x (2nq,1) = [q; qd], tau (nq,1)) -> xdot (2nq,1) = [qd; qdd] (5.39, with F_v qd)."""
        x, tau = ca.SX.sym("x", 2 * self.nq), ca.SX.sym("tau", self.nq)
        q, qd = x[: self.nq], x[self.nq :]
        Mstar, cqd, _ = self._reduced_sx(q, qd)
        qdd = ldl_solve_sx(Mstar, tau - ca.DM(self.viscous_friction) * qd - cqd)
        return ca.Function(name, [x, tau], [ca.vertcat(qd, qdd)], ["x", "tau"], ["xdot"])

    def casadi_inverse_dynamics(self, name: str = "id") -> ca.Function:
        """CasADi SX function (q, qd, qdd) (nq,1) each -> tau (nq,1) = M* qdd + C* qd + F_v qd (5.39)."""
        q, qd, qdd = (ca.SX.sym(s, self.nq) for s in ("q", "qd", "qdd"))
        Mstar, cqd, _ = self._reduced_sx(q, qd)
        tau = ca.mtimes(Mstar, qdd) + cqd + ca.DM(self.viscous_friction) * qd
        return ca.Function(name, [q, qd, qdd], [tau], ["q", "qd", "qdd"], ["tau"])

    def casadi_base_twist(self, name: str = "base_twist") -> ca.Function:
        """CasADi SX function (q, qd) (nq,1) -> v_b = [v; w] (6,1) in the base frame (5.42)."""
        q, qd = ca.SX.sym("q", self.nq), ca.SX.sym("qd", self.nq)
        system, Msm, _ = self._crba_sx(self.arm._joint_transforms(q))
        vb = -_BaseInertiaSolver(self.total_mass, system).solve(ca.mtimes(Msm, qd))  # (5.42)
        return ca.Function(name, [q, qd], [vb], ["q", "qd"], ["v_b"])

    def casadi_forward_kinematics(self, name: str = "fk") -> ca.Function:
        """CasADi SX function q (nq,1) -> tool p (3,1) [m], quat (4,1) [w, x, y, z] in the BASE frame."""
        return self.arm.casadi_forward_kinematics(name)

    def casadi_jacobian(self, name: str = "tool_jacobian") -> ca.Function:
        """CasADi SX function q (nq,1) -> fixed-base J (6, nq) in base axes (see :meth:`jacobian`)."""
        return self.arm.casadi_jacobian(name)
