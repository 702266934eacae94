"""Space manipulator of §6.4: config, committed URDF (Tables 6.16-6.18), inertial kinematics (5.46), PyBullet check."""

import xml.etree.ElementTree as ET

import numpy as np
import pybullet as p
import pytest

from gpmpc.errors import ConfigError, MissingInputError
from gpmpc.geometry.rotations import euler_zyx_to_quat, quat_to_rotation_matrix
from gpmpc.resources import robots_dir
from gpmpc.robots.space3 import FloatingBaseKinematics, SpaceArm
from tests.conftest import robot_cfg

URDF = robots_dir() / "space3.urdf"
# Table 6.17 (link I_zz read as 1.6e-3 / 3.2e-3, see data/robots/README.md), Table 6.18.
MASS = [25.0, 2.0, 4.0, 4.0]
INERTIA_ALONG_LINK = [
    (2.604, 2.604, 1.042),
    (3.413e-2, 3.413e-2, 1.6e-3),
    (8.493e-2, 8.493e-2, 3.2e-3),
    (8.493e-2, 8.493e-2, 3.2e-3),
]
Q_MAX = [np.pi, 2 * np.pi, 2 * np.pi]


def cfg(**changes):
    return robot_cfg("space3", **changes)


@pytest.fixture(scope="module")
def arm():
    return SpaceArm.from_config(cfg())


def test_from_config_matches_tables(arm):
    assert arm.name == "space3" and arm.nq == 3 and arm.limits.nq == 3
    np.testing.assert_allclose(arm.limits.q_max, Q_MAX)
    np.testing.assert_allclose(arm.limits.qd_max, 1.5)
    np.testing.assert_allclose(arm.limits.qdd_max, 4.0)
    np.testing.assert_allclose(arm.tau_max, 10.0)
    np.testing.assert_allclose(arm.true_model.viscous_friction, [0.2, 0.1, 0.1])
    np.testing.assert_array_equal(arm.prior_model.viscous_friction, 0.0)
    assert arm.true_model.tool_frame == "ee" and arm.true_model.gravity == 0.0
    np.testing.assert_allclose(arm.base_initial_pose, np.r_[0, 0, 1.0, euler_zyx_to_quat(np.radians([90, 0, 0]))])
    np.testing.assert_allclose(np.r_[arm.base_position, arm.base_rpy_deg], [0, 0, 1.0, 90, 0, 0])
    assert arm.kinematics.base_params == 7 and arm.kinematics.nq == 3


def test_urdf_joints_and_inertias(arm):
    joints = [j for j in ET.parse(URDF).getroot().iter("joint") if j.get("type") == "revolute"]
    assert [j.get("name") for j in joints] == arm.true_model.joint_names == ["joint1", "joint2", "joint3"]
    for j, q_max in zip(joints, Q_MAX, strict=True):
        lim = j.find("limit")
        assert float(lim.get("upper")) == pytest.approx(q_max) == -float(lim.get("lower"))
        assert (float(lim.get("velocity")), float(lim.get("effort"))) == (1.5, 10.0)
        assert j.find("dynamics") is None
    ff = arm.true_model.model
    for i, (m, diag) in enumerate(zip(MASS, INERTIA_ALONG_LINK, strict=True)):
        inertia = ff.inertias[i + 1]
        assert inertia.mass == pytest.approx(m + (1e-6 if i == 3 else 0.0))
        Ic = np.diag(diag) if i < 2 else np.diag([diag[2], diag[1], diag[0]])  # links 2, 3: z turned onto x
        np.testing.assert_allclose(inertia.inertia, Ic, atol=1e-6)
        ev = np.sort(np.linalg.eigvalsh(inertia.inertia))
        assert ev[0] + ev[1] >= ev[2]  # realisable (PyBullet zeroes inertias that are not)
    np.testing.assert_allclose(ff.inertias[2].lever, [0, 0, 0.1])
    np.testing.assert_allclose(ff.inertias[3].lever, [0.25, 0, 0])


def test_kinematics_are_dh_table_6_16_on_a_0_7_m_column(arm):
    rng = np.random.default_rng(0)
    fk = arm.prior_model.casadi_forward_kinematics()
    for q in rng.uniform(-np.pi, np.pi, (5, 3)):
        c1, s1 = np.cos(q[0]), np.sin(q[0])
        r = 0.5 * np.cos(q[1]) + 0.5 * np.cos(q[1] + q[2])
        p_dh = np.array([c1 * r, s1 * r, 0.7 + 0.5 * np.sin(q[1]) + 0.5 * np.sin(q[1] + q[2])])  # face 0.5 + l1 0.2
        Rz = [np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]) for a in (q[0], q[1] + q[2])]
        R_dh = Rz[0] @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]) @ Rz[1]  # alpha_1 = pi/2
        pe, quat = arm.prior_model.forward_kinematics(q)
        np.testing.assert_allclose(pe, p_dh, atol=1e-12)
        np.testing.assert_allclose(quat_to_rotation_matrix(quat), R_dh, atol=1e-12)
        ps, qs = (np.array(a).ravel() for a in fk(q))
        np.testing.assert_allclose(ps, pe, atol=1e-12)
        np.testing.assert_allclose(qs, quat, atol=1e-12)


def test_inertial_kinematics_compose_base_pose(arm):
    kin = arm.kinematics
    f, f0 = kin.casadi_forward_kinematics_param(), kin.casadi_forward_kinematics()
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 3)
        qb = rng.normal(size=4)
        base = np.r_[rng.normal(size=3), qb / np.linalg.norm(qb)]
        T_b = np.eye(4)
        T_b[:3, :3], T_b[:3, 3] = quat_to_rotation_matrix(base[3:]), base[:3]
        pe, quat = arm.prior_model.forward_kinematics(q)
        T_e = np.eye(4)
        T_e[:3, :3], T_e[:3, 3] = quat_to_rotation_matrix(quat), pe
        T = T_b @ T_e  # (5.46)
        p_np, q_np = kin.forward_kinematics(q, base)
        p_ca, q_ca = (np.array(a).ravel() for a in f(q, base))
        for pp, qq in ((p_np, q_np), (p_ca, q_ca)):
            np.testing.assert_allclose(pp, T[:3, 3], atol=1e-12)
            np.testing.assert_allclose(quat_to_rotation_matrix(qq), T[:3, :3], atol=1e-12)
        p_def, q_def = kin.forward_kinematics(q)  # default = initial base pose
        np.testing.assert_allclose(np.array(f0(q)[0]).ravel(), p_def, atol=1e-12)
        np.testing.assert_allclose(np.array(f0(q)[1]).ravel(), q_def, atol=1e-12)
        np.testing.assert_allclose(p_def, kin.forward_kinematics(q, arm.base_initial_pose)[0], atol=1e-15)
    with pytest.raises(ConfigError, match="base_pose"):
        kin.forward_kinematics(np.zeros(3), np.zeros(6))
    with pytest.raises(ConfigError, match="base_initial"):
        FloatingBaseKinematics(arm.prior_model, [0, 0], [0, 0, 0])


@pytest.mark.parametrize(
    ("change", "field", "error"),
    [
        ({"urdf": None}, "robot.urdf", ConfigError),
        ({"urdf": "data/robots/nope.urdf"}, "nope.urdf", MissingInputError),
        ({"limits.qd_max": [1.5, 1.5]}, "robot.limits.qd_max", ConfigError),
        ({"limits.q_max": [3.0, -1.0, 1.0]}, "robot.limits.q_max", ConfigError),
        ({"limits": None}, "robot.limits", ConfigError),
        ({"viscous_friction": [0.2, 0.1]}, "robot.viscous_friction", ConfigError),
        ({"tau_max": [10.0, 10.0, 10.0, 10.0]}, "robot.tau_max", ConfigError),
    ],
)
def test_from_config_errors_name_the_field(change, field, error):
    with pytest.raises(error, match=field.replace(".", r"\.")):
        SpaceArm.from_config(cfg(**change))


def test_pybullet_free_floating_matches_reduced_model(arm):
    """Short PyBullet run of the committed URDF (free base, zero g) against RK4 of the reduced model (5.39, 5.42)."""
    model, dt, steps, tau = arm.true_model, 1e-3, 300, np.array([1.0, -2.0, 0.5])
    q0 = np.radians([0.0, -20.0, 30.0])
    cid = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, 0, physicsClientId=cid)
        p.setTimeStep(dt, physicsClientId=cid)
        b = p.loadURDF(
            str(URDF),
            [0, 0, 1],
            [np.sqrt(0.5), 0, 0, np.sqrt(0.5)],
            useFixedBase=False,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=cid,
        )
        for link in range(-1, 4):
            p.changeDynamics(b, link, linearDamping=0, angularDamping=0, jointDamping=0, physicsClientId=cid)
        for j in range(3):
            p.resetJointState(b, j, q0[j], 0.0, physicsClientId=cid)
        p.setJointMotorControlArray(b, [0, 1, 2], p.VELOCITY_CONTROL, forces=[0, 0, 0], physicsClientId=cid)
        for _ in range(steps):
            qd = np.array([s[1] for s in p.getJointStates(b, [0, 1, 2], physicsClientId=cid)])
            p.setJointMotorControlArray(
                b, [0, 1, 2], p.TORQUE_CONTROL, forces=tau - model.viscous_friction * qd, physicsClientId=cid
            )
            p.stepSimulation(physicsClientId=cid)
        states = p.getJointStates(b, [0, 1, 2], physicsClientId=cid)
        q_pb, qd_pb = np.array([s[0] for s in states]), np.array([s[1] for s in states])
        _, orn = p.getBasePositionAndOrientation(b, physicsClientId=cid)
        v, w = p.getBaseVelocity(b, physicsClientId=cid)
        R = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    finally:
        p.disconnect(cid)

    def f(x):
        return np.r_[x[3:], model.forward_dynamics(x[:3], x[3:], tau)]

    x = np.r_[q0, np.zeros(3)]
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + f(x + dt * k3))
    np.testing.assert_allclose(q_pb, x[:3], atol=5e-3)  # PyBullet: semi-implicit Euler, friction one step late
    np.testing.assert_allclose(qd_pb, x[3:], atol=1e-2)
    assert np.abs(x[:3] - q0).max() > 0.2  # the arm moved
    np.testing.assert_allclose(np.r_[R.T @ np.array(v), R.T @ np.array(w)], model.base_twist(q_pb, qd_pb), atol=2e-3)


def test_configured_pruned_casadi_dynamics_match_numpy(arm):
    """conf/robot/space3.yaml prunes the SX constants (sx_prune_tol): still equal to the exact numpy path."""
    fd = arm.true_model.casadi_forward_dynamics()
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, qd, tau = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-1.5, 1.5, 3), rng.uniform(-10, 10, 3)
        xdot = np.array(fd(np.r_[q, qd], tau)).ravel()
        np.testing.assert_allclose(xdot[3:], arm.true_model.forward_dynamics(q, qd, tau), atol=1e-9)
