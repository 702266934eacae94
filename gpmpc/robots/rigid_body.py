"""Serial rigid-body arm from a URDF: numpy dynamics via Pinocchio, CasADi SX kinematics and dynamics (§2, §6.2).

Symbols: q (nq,) joint angles [rad], qd (nq,) velocities [rad/s], qdd (nq,) accelerations [rad/s^2], tau (nq,)
joint torques [N m]. The world frame is the URDF root link (for the UR10e ``base_link``, z up); gravity acts
along -z with magnitude ``gravity``. Dynamics (5.1): tau = M(q) qdd + C(q, qd) qd + g(q) + F_v qd, with the
viscous friction F_v = diag(viscous_friction) applied here, not taken from the URDF.

Spatial vectors follow Pinocchio: motion [v; w], force [f; n], both in the frame of the joint they belong to.
The CasADi functions are built from the Pinocchio model data (joint placements, inertias, joint axes) by our own
recursive O(n) RNEA and ABA in SX, so no symbolic matrix is ever inverted.

Quaternions are unit, scalar first [w, x, y, z], Hamilton convention, of the active rotation R_e^b (tool axes
expressed in the world, eq. 2.20); this is what Pinocchio, Eigen and PyBullet (as [x, y, z, w]) use. Eq. A.11
(Diebel's attitude-matrix convention) applied to R_e^b gives the conjugate of this quaternion.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from gpmpc.errors import ArtifactError, ConfigError, MissingInputError
from gpmpc.geometry.rotations import ca_rotation_matrix_to_quat, rotation_matrix_to_quat

_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


# ---- small spatial-algebra helpers on SX (Featherstone, Pinocchio ordering [linear; angular]) ----------------------
def _skew(v) -> ca.SX:
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))


def _cross_motion(v: ca.SX, m: ca.SX) -> ca.SX:
    """v x m for motions (6,) [lin; ang]."""
    return ca.vertcat(ca.cross(v[3:], m[:3]) + ca.cross(v[:3], m[3:]), ca.cross(v[3:], m[3:]))


def _cross_force(v: ca.SX, f: ca.SX) -> ca.SX:
    """v x* f for a motion v and a force f (6,) [f; n]."""
    return ca.vertcat(ca.cross(v[3:], f[:3]), ca.cross(v[3:], f[3:]) + ca.cross(v[:3], f[:3]))


def _act_inv_matrix(R: ca.SX, p: ca.SX) -> ca.SX:
    """6x6 matrix of M^{-1}.act on motions for M = (R, p); its transpose is M.act on forces."""
    Rt = R.T
    return ca.blockcat([[Rt, -ca.mtimes(Rt, _skew(p))], [ca.SX(3, 3), Rt]])


class RigidBodyModel:
    """Kinematics and dynamics of a fixed-base arm with revolute joints, loaded from a URDF with Pinocchio.

    Args:
        urdf_path: URDF file (e.g. data/robots/ur10e.urdf).
        tool_frame: name of the tool frame whose pose and Jacobian are returned (default ``tool0``).
        gravity: magnitude [m/s^2] of gravity along world -z; 0 disables gravity.
        viscous_friction: F_v (nq,) [N m s/rad]; None means zero (prior models).
        sx_prune_tol: entries of the constant joint placements and inertias with magnitude below this are set to
            zero in the CasADi functions only (0 = exact). URDF rpy values like 1.570796327 leave ~1e-10 entries
            that cost SX operations; 1e-9 shrinks the UR10e ABA by about a third at a <1e-9 relative change.
    """

    def __init__(
        self,
        urdf_path: str | Path,
        tool_frame: str = "tool0",
        gravity: float = 9.81,
        viscous_friction: np.ndarray | None = None,
        sx_prune_tol: float = 0.0,
    ) -> None:
        self.urdf_path = Path(urdf_path)
        if not self.urdf_path.is_file():
            raise MissingInputError(self.urdf_path, "python tools/write_ur10e_urdf.py <ur10e_parameters.yaml>")
        try:
            self.model = pin.buildModelFromUrdf(str(self.urdf_path))
        except (RuntimeError, ValueError) as exc:
            raise ArtifactError(self.urdf_path, f"Pinocchio cannot parse it: {exc}") from exc
        m = self.model
        kinds = [j.shortname() for j in m.joints[1:]]
        if any(k not in _REVOLUTE for k in kinds) or m.nq != m.nv or m.nq != m.njoints - 1:
            raise ArtifactError(
                self.urdf_path,
                f"only bounded revolute joints are supported, got {kinds}",
                "use type='revolute' with an <axis> for every moving joint",
            )
        if not m.existFrame(tool_frame):
            raise ConfigError(
                "robot.tool_frame",
                f"frame '{tool_frame}' not in {self.urdf_path.name}",
                f"choose one of {[f.name for f in m.frames]}",
            )
        if not (np.isfinite(gravity) and gravity >= 0):
            raise ConfigError("robot.gravity", f"must be a finite magnitude >= 0, got {gravity}")
        self.nq = int(m.nq)
        self.joint_names = [str(n) for n in m.names[1:]]
        self.tool_frame = tool_frame
        self.gravity = float(gravity)
        fv = np.zeros(self.nq) if viscous_friction is None else np.asarray(viscous_friction, dtype=float).reshape(-1)
        if fv.shape != (self.nq,) or np.any(~(fv >= 0)):
            raise ConfigError(
                "robot.viscous_friction",
                f"need {self.nq} values >= 0, got {fv.tolist()}",
                "give one non-negative coefficient [N m s/rad] per joint",
            )
        self.viscous_friction = fv
        if not (np.isfinite(sx_prune_tol) and 0 <= sx_prune_tol < 1e-3):
            raise ConfigError("robot.sx_prune_tol", f"must lie in [0, 1e-3), got {sx_prune_tol}", "use 0 or 1e-9")
        self.sx_prune_tol = float(sx_prune_tol)

        def prune(a: np.ndarray) -> np.ndarray:
            return np.where(np.abs(a) < self.sx_prune_tol, 0.0, a)

        m.gravity.linear = np.array([0.0, 0.0, -self.gravity])
        self._data = m.createData()
        self._tool_id = m.getFrameId(tool_frame)
        self._parents = [int(m.parents[i]) - 1 for i in range(1, m.njoints)]  # -1 = world
        self._placements = [
            (prune(m.jointPlacements[i].rotation), prune(m.jointPlacements[i].translation)) for i in range(1, m.njoints)
        ]
        self._axes = [self._joint_axis(i) for i in range(1, m.njoints)]
        self._inertias = [prune(m.inertias[i].matrix()) for i in range(1, m.njoints)]  # 6x6, joint frame
        tool = m.frames[self._tool_id]
        self._tool_joint = int(tool.parentJoint) - 1
        self._tool_placement = (prune(tool.placement.rotation), prune(tool.placement.translation))

    def _joint_axis(self, i: int) -> np.ndarray:
        jdata = self.model.joints[i].createData()
        self.model.joints[i].calc(jdata, np.zeros(1))
        return np.asarray(jdata.S, dtype=float).reshape(6, -1)[3:, 0].copy()

    # ---- numpy via Pinocchio ---------------------------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q) (nq, nq) [kg m^2] (CRBA)."""
        M = pin.crba(self.model, self._data, np.asarray(q, dtype=float))
        return np.triu(M) + np.triu(M, 1).T

    def bias(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, qd) qd + g(q) + F_v qd (nq,) [N m]."""
        qd = np.asarray(qd, dtype=float)
        return pin.nonLinearEffects(self.model, self._data, np.asarray(q, dtype=float), qd) + self.viscous_friction * qd

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """tau = M qdd + C qd + g + F_v qd (nq,) [N m] (eq. 5.1, RNEA)."""
        qd = np.asarray(qd, dtype=float)
        tau = pin.rnea(self.model, self._data, np.asarray(q, dtype=float), qd, np.asarray(qdd, dtype=float))
        return tau + self.viscous_friction * qd

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """qdd = M^{-1} (tau - C qd - g - F_v qd) (nq,) [rad/s^2] (ABA)."""
        qd = np.asarray(qd, dtype=float)
        tau_eff = np.asarray(tau, dtype=float) - self.viscous_friction * qd
        return pin.aba(self.model, self._data, np.asarray(q, dtype=float), qd, tau_eff).copy()

    def forward_kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool position p (3,) [m] and unit quaternion [w, x, y, z] (4,) in the world frame (eqs. 2.20, 5.10)."""
        pin.framesForwardKinematics(self.model, self._data, np.asarray(q, dtype=float))
        oMf = self._data.oMf[self._tool_id]
        return oMf.translation.copy(), rotation_matrix_to_quat(oMf.rotation)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian (6, nq) of the tool frame, [linear; angular] in world axes (eq. 2.23)."""
        return pin.computeFrameJacobian(
            self.model, self._data, np.asarray(q, dtype=float), self._tool_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).copy()

    # ---- symbolic building blocks ----------------------------------------------------------------------------------
    def _joint_transforms(self, q: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
        """Parent-to-joint placements liMi(q_i) = placement_i * exp(q_i [a_i]) as (R (3,3), p (3,1)) SX."""
        out = []
        for i, ((Rp, pp), a) in enumerate(zip(self._placements, self._axes, strict=True)):
            c, s = ca.cos(q[i]), ca.sin(q[i])
            # Rodrigues: R = cos(q) (I - a a^T) + sin(q) [a]x + a a^T, zero terms skipped to keep the SX small
            P, A = np.eye(3) - np.outer(a, a), np.outer(a, a)
            K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            Rj = ca.SX(3, 3)
            for r in range(3):
                for k in range(3):
                    terms = [coef * v for coef, v in ((P[r, k], c), (K[r, k], s)) if coef != 0.0]
                    if A[r, k] != 0.0:
                        terms.append(A[r, k])
                    if terms:
                        Rj[r, k] = sum(terms[1:], terms[0])
            out.append((ca.mtimes(ca.sparsify(ca.DM(Rp)), Rj), ca.DM(pp)))
        return out

    def _gravity_acc(self) -> ca.SX:
        return ca.SX(ca.DM([0.0, 0.0, self.gravity, 0.0, 0.0, 0.0]))  # a_0 = -gravity (RNEA/ABA base trick)

    def _rnea_sx(self, q: ca.SX, qd: ca.SX, qdd: ca.SX) -> ca.SX:
        """Recursive Newton-Euler: tau (nq,1) without friction."""
        X = [_act_inv_matrix(R, p) for R, p in self._joint_transforms(q)]
        v, a, f = [], [], []
        for i in range(self.nq):
            S = ca.DM(np.r_[np.zeros(3), self._axes[i]])
            pi = self._parents[i]
            vp, ap = (ca.SX.zeros(6), self._gravity_acc()) if pi < 0 else (v[pi], a[pi])
            v.append(ca.mtimes(X[i], vp) + S * qd[i])
            a.append(ca.mtimes(X[i], ap) + S * qdd[i] + _cross_motion(v[i], S * qd[i]))
            Ii = ca.sparsify(ca.DM(self._inertias[i]))
            f.append(ca.mtimes(Ii, a[i]) + _cross_force(v[i], ca.mtimes(Ii, v[i])))
        tau = [None] * self.nq
        for i in reversed(range(self.nq)):
            tau[i] = ca.dot(ca.DM(np.r_[np.zeros(3), self._axes[i]]), f[i])
            if self._parents[i] >= 0:
                f[self._parents[i]] = f[self._parents[i]] + ca.mtimes(X[i].T, f[i])
        return ca.vertcat(*tau)

    def _aba_sx(self, q: ca.SX, qd: ca.SX, tau: ca.SX) -> ca.SX:
        """Articulated-body algorithm (Featherstone): qdd (nq,1) for joint torques tau, O(n), no inverse."""
        n = self.nq
        X = [_act_inv_matrix(R, p) for R, p in self._joint_transforms(q)]
        S = [ca.DM(np.r_[np.zeros(3), a]) for a in self._axes]
        v, c, IA, pA = [], [], [], []
        for i in range(n):  # pass 1: velocities, bias accelerations and forces
            pi = self._parents[i]
            vi = S[i] * qd[i] if pi < 0 else ca.mtimes(X[i], v[pi]) + S[i] * qd[i]
            v.append(vi)
            c.append(_cross_motion(vi, S[i] * qd[i]))
            Ii = ca.SX(ca.sparsify(ca.DM(self._inertias[i])))
            IA.append(Ii)
            pA.append(_cross_force(vi, ca.mtimes(Ii, vi)))
        U, D, u = [None] * n, [None] * n, [None] * n
        for i in reversed(range(n)):  # pass 2: articulated inertias
            U[i] = ca.mtimes(IA[i], S[i])
            D[i] = ca.dot(S[i], U[i])
            u[i] = tau[i] - ca.dot(S[i], pA[i])
            pi = self._parents[i]
            if pi >= 0:
                Ia = IA[i] - ca.mtimes(U[i], U[i].T) / D[i]
                pa = pA[i] + ca.mtimes(Ia, c[i]) + U[i] * (u[i] / D[i])
                IA[pi] = IA[pi] + ca.mtimes([X[i].T, Ia, X[i]])
                pA[pi] = pA[pi] + ca.mtimes(X[i].T, pa)
        a, qdd = [None] * n, [None] * n
        for i in range(n):  # pass 3: accelerations
            pi = self._parents[i]
            ap = ca.mtimes(X[i], self._gravity_acc() if pi < 0 else a[pi]) + c[i]
            qdd[i] = (u[i] - ca.dot(U[i], ap)) / D[i]
            a[i] = ap + S[i] * qdd[i]
        return ca.vertcat(*qdd)

    def _world_poses_sx(self, q: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
        """World placements oMi (R, p) of every joint frame (eqs. 2.17-2.20)."""
        poses: list[tuple[ca.SX, ca.SX]] = []
        for i, (R, p) in enumerate(self._joint_transforms(q)):
            pi = self._parents[i]
            if pi < 0:
                poses.append((R, ca.SX(p)))
            else:
                Ro, po = poses[pi]
                poses.append((ca.mtimes(Ro, R), po + ca.mtimes(Ro, p)))
        return poses

    def _tool_pose_sx(self, poses: list[tuple[ca.SX, ca.SX]]) -> tuple[ca.SX, ca.SX]:
        Rf, pf = self._tool_placement
        if self._tool_joint < 0:
            return ca.SX(ca.DM(Rf)), ca.SX(ca.DM(pf))
        Ro, po = poses[self._tool_joint]
        return ca.mtimes(Ro, ca.DM(Rf)), po + ca.mtimes(Ro, ca.DM(pf))

    # ---- CasADi functions ------------------------------------------------------------------------------------------
    def casadi_forward_dynamics(self, name: str = "fd") -> ca.Function:
        """CasADi SX function (x (2nq,1) = [q; qd], tau (nq,1)) -> xdot (2nq,1) = [qd; qdd] (ABA, with F_v qd)."""
        x, tau = ca.SX.sym("x", 2 * self.nq), ca.SX.sym("tau", self.nq)
        q, qd = x[: self.nq], x[self.nq :]
        qdd = self._aba_sx(q, qd, tau - ca.DM(self.viscous_friction) * qd)
        return ca.Function(name, [x, tau], [ca.vertcat(qd, qdd)], ["x", "tau"], ["xdot"])

    def casadi_inverse_dynamics(self, name: str = "id") -> ca.Function:
        """CasADi SX function (q, qd, qdd) (nq,1) each -> tau (nq,1) = M qdd + C qd + g + F_v qd (RNEA)."""
        q, qd, qdd = (ca.SX.sym(s, self.nq) for s in ("q", "qd", "qdd"))
        tau = self._rnea_sx(q, qd, qdd) + ca.DM(self.viscous_friction) * qd
        return ca.Function(name, [q, qd, qdd], [tau], ["q", "qd", "qdd"], ["tau"])

    def casadi_forward_kinematics(self, name: str = "fk") -> ca.Function:
        """CasADi SX function q (nq,1) -> tool position p (3,1) [m], quat (4,1) [w, x, y, z] (2.20, 5.10, A.11)."""
        q = ca.SX.sym("q", self.nq)
        R, p = self._tool_pose_sx(self._world_poses_sx(q))
        return ca.Function(name, [q], [p, ca_rotation_matrix_to_quat(R)], ["q"], ["p", "quat"])

    def casadi_jacobian(self, name: str = "tool_jacobian") -> ca.Function:
        """CasADi SX function q (nq,1) -> J (6, nq), [linear; angular] in world axes at the tool origin (2.23)."""
        q = ca.SX.sym("q", self.nq)
        poses = self._world_poses_sx(q)
        _, pe = self._tool_pose_sx(poses)
        cols = []
        for (Ro, po), a in zip(poses, self._axes, strict=True):
            k = ca.mtimes(Ro, ca.DM(a))  # joint axis in the world
            cols.append(ca.vertcat(ca.cross(k, pe - po), k))
        return ca.Function(name, [q], [ca.horzcat(*cols)], ["q"], ["J"])
