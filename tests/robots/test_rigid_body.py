"""RigidBodyModel: our CasADi ABA/RNEA/FK/Jacobian against Pinocchio numerics, finite differences and identities."""

from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.errors import ArtifactError, ConfigError, MissingInputError
from gpmpc.geometry.rotations import ca_rotation_matrix_to_quat, rotation_matrix_to_quat
from gpmpc.resources import robots_dir
from gpmpc.robots.rigid_body import RigidBodyModel

URDF = robots_dir() / "ur10e.urdf"
FV = np.array([8.0, 6.0, 0.5, 0.005, 0.01, 0.0])


@pytest.fixture(scope="module")
def model():
    return RigidBodyModel(URDF, viscous_friction=FV)


@pytest.fixture(scope="module")
def fns(model):
    return {
        "fd": model.casadi_forward_dynamics(),
        "id": model.casadi_inverse_dynamics(),
        "fk": model.casadi_forward_kinematics(),
        "jac": model.casadi_jacobian(),
    }


def states(seed: int, n: int = 25):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (
            rng.uniform(-2 * np.pi, 2 * np.pi, 6),
            rng.uniform(-3, 3, 6),
            rng.uniform(-10, 10, 6),
            rng.uniform(-60, 60, 6),
        )


def close(a, b, tol=1e-9):
    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    np.testing.assert_allclose(a, b, rtol=tol, atol=tol * max(1.0, np.abs(b).max()))


def quat_mul(a, b):
    w1, v1, w2, v2 = a[0], a[1:], b[0], b[1:]
    return np.r_[w1 * w2 - v1 @ v2, w1 * v2 + w2 * v1 + np.cross(v1, v2)]


def test_casadi_aba_matches_pinocchio(model, fns):
    data = model.model.createData()
    for q, qd, _, tau in states(0):
        ref = pin.aba(model.model, data, q, qd, tau - FV * qd)
        xdot = np.asarray(fns["fd"](np.r_[q, qd], tau)).ravel()
        close(xdot[6:], ref)
        np.testing.assert_array_equal(xdot[:6], qd)


def test_casadi_rnea_matches_pinocchio(model, fns):
    data = model.model.createData()
    for q, qd, qdd, _ in states(1):
        close(fns["id"](q, qd, qdd), pin.rnea(model.model, data, q, qd, qdd) + FV * qd)


def test_inverse_of_forward_is_identity(model, fns):
    for q, qd, _, tau in states(2, 10):
        qdd = np.asarray(fns["fd"](np.r_[q, qd], tau)).ravel()[6:]
        close(fns["id"](q, qd, qdd), tau, 1e-8)
        close(model.inverse_dynamics(q, qd, model.forward_dynamics(q, qd, tau)), tau, 1e-8)


def test_numpy_dynamics_are_consistent(model):
    for q, qd, qdd, _ in states(3, 10):
        M = model.mass_matrix(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
        close(M @ qdd + model.bias(q, qd), model.inverse_dynamics(q, qd, qdd))


def test_gravity_zero_and_scaling():
    q = np.array([0.3, -1.2, 0.8, -0.5, 1.1, 0.2])
    zero = RigidBodyModel(URDF, gravity=0.0)
    np.testing.assert_allclose(np.asarray(zero.casadi_inverse_dynamics()(q, 0, 0)).ravel(), 0.0, atol=1e-14)
    g4, g981 = (
        np.asarray(RigidBodyModel(URDF, gravity=g).casadi_inverse_dynamics()(q, 0, 0)).ravel() for g in (4.0, 9.81)
    )
    assert np.abs(g981).max() > 10.0
    close(g981, g4 * 9.81 / 4.0)
    xdot = np.asarray(zero.casadi_forward_dynamics()(np.r_[q, np.zeros(6)], np.zeros(6))).ravel()
    np.testing.assert_allclose(xdot, 0.0, atol=1e-12)


def test_forward_kinematics_matches_pinocchio(model, fns):
    data = model.model.createData()
    fid = model.model.getFrameId("tool0")
    for q, *_ in states(4):
        pin.framesForwardKinematics(model.model, data, q)
        oMf = data.oMf[fid]
        p, quat = (np.asarray(v).ravel() for v in fns["fk"](q))
        close(p, oMf.translation)
        ref = pin.Quaternion(oMf.rotation).coeffs()  # [x, y, z, w]
        ref = np.r_[ref[3], ref[:3]]
        close(quat, ref if ref[0] >= 0 else -ref)
        assert abs(np.linalg.norm(quat) - 1.0) < 1e-12 and quat[0] >= 0
        p_np, quat_np = model.forward_kinematics(q)
        close(p_np, p)
        close(quat_np, quat)


def test_jacobian_matches_pinocchio(model, fns):
    data = model.model.createData()
    fid = model.model.getFrameId("tool0")
    for q, *_ in states(5):
        ref = pin.computeFrameJacobian(model.model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        close(fns["jac"](q), ref)
        close(model.jacobian(q), ref)


def test_jacobian_matches_finite_differences_of_fk(fns):
    h = 1e-6
    for q, *_ in states(6, 5):
        J = np.asarray(fns["jac"](q))
        _, quat = (np.asarray(v).ravel() for v in fns["fk"](q))
        for i, e in enumerate(np.eye(6)):
            (pp, qp), (pm, qm) = ((np.asarray(v).ravel() for v in fns["fk"](q + s * h * e)) for s in (1, -1))
            np.testing.assert_allclose((pp - pm) / (2 * h), J[:3, i], atol=1e-7)
            qp, qm = (x if x @ quat >= 0 else -x for x in (qp, qm))  # same hemisphere for the difference
            omega = 2 * quat_mul((qp - qm) / (2 * h), quat * np.r_[1, -1, -1, -1])[1:]  # qdot = 1/2 w (x) q
            np.testing.assert_allclose(omega, J[3:, i], atol=1e-7)


# ---- rotation -> quaternion, every branch ----------------------------------------------------------------------
def axis_angle(axis, angle):
    return pin.exp3(np.asarray(axis, dtype=float) / np.linalg.norm(axis) * angle)


BRANCH_CASES = [
    np.eye(3),
    axis_angle([1, 0, 0], np.pi),
    axis_angle([0, 1, 0], np.pi),
    axis_angle([0, 0, 1], np.pi),
    axis_angle([1, 1, 0], np.pi),
    axis_angle([0, 1, 1], 3.1),
    axis_angle([1, -2, 3], -3.0),
    axis_angle([1, 0, 0], 2.9),
    axis_angle([0, 0, 1], -2.9),
]


@pytest.mark.parametrize("R", BRANCH_CASES)
def test_quaternion_every_branch(R):
    sx = ca.SX.sym("R", 3, 3)
    fn = ca.Function("r2q", [sx], [ca_rotation_matrix_to_quat(sx)])
    quat = np.asarray(fn(R)).ravel()
    close(quat, rotation_matrix_to_quat(R), 1e-12)
    close(pin.Quaternion(quat[0], *quat[1:]).toRotationMatrix(), R, 1e-12)
    assert abs(np.linalg.norm(quat) - 1) < 1e-12 and quat[0] >= 0
    assert np.all(np.isfinite(np.asarray(ca.Function("d", [sx], [ca.jacobian(fn(sx), sx)])(R))))


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-3),
    st.floats(-np.pi, np.pi),
)
def test_quaternion_inverts_rotation_matrix(axis, angle):
    R = axis_angle(axis, angle)
    quat = rotation_matrix_to_quat(R)
    assert abs(np.linalg.norm(quat) - 1) < 1e-12 and quat[0] >= 0
    np.testing.assert_allclose(pin.Quaternion(quat[0], *quat[1:]).toRotationMatrix(), R, atol=1e-12)


# ---- size and errors -------------------------------------------------------------------------------------------
def test_generated_sx_stays_small(fns):
    assert fns["fd"].n_instructions() < 4000
    assert fns["id"].n_instructions() < 1500
    assert len(ca.symvar(fns["fd"].sx_in(0))) == 12


def test_pruned_sx_is_smaller_and_still_close(model, fns):
    pruned = RigidBodyModel(URDF, viscous_friction=FV, sx_prune_tol=1e-9)
    fd = pruned.casadi_forward_dynamics()
    assert fd.n_instructions() < 0.8 * fns["fd"].n_instructions()
    for q, qd, _, tau in states(8, 10):
        close(np.asarray(fd(np.r_[q, qd], tau)).ravel()[6:], model.forward_dynamics(q, qd, tau), 1e-8)


def test_missing_urdf_and_bad_arguments(tmp_path: Path):
    with pytest.raises(MissingInputError):
        RigidBodyModel(tmp_path / "none.urdf")
    with pytest.raises(ConfigError, match="tool_frame"):
        RigidBodyModel(URDF, tool_frame="nope")
    with pytest.raises(ConfigError, match="viscous_friction"):
        RigidBodyModel(URDF, viscous_friction=[1.0, 2.0])
    with pytest.raises(ConfigError, match="gravity"):
        RigidBodyModel(URDF, gravity=-9.81)
    with pytest.raises(ConfigError, match="sx_prune_tol"):
        RigidBodyModel(URDF, sx_prune_tol=0.1)


def test_rejects_continuous_joint(tmp_path: Path):
    text = URDF.read_text().replace('name="elbow_joint" type="revolute"', 'name="elbow_joint" type="continuous"')
    bad = tmp_path / "bad.urdf"
    bad.write_text(text)
    with pytest.raises(ArtifactError, match="revolute"):
        RigidBodyModel(bad)
