"""UR10e arm: config, committed URDFs (Tables 6.6-6.8), and our dynamics against PyBullet on the same URDF."""

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest

from gpmpc.errors import ConfigError, MissingInputError
from gpmpc.resources import robots_dir
from gpmpc.robots.rigid_body import RigidBodyModel
from gpmpc.robots.ur10e import UR10eArm
from tests.conftest import robot_cfg

ROBOTS = robots_dir()
# Table 6.6 (standard DH) and Table 6.7.
DH_D = [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655]
DH_A = [0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0]
DH_ALPHA = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]
QD_MAX_DEG = [120, 120, 180, 180, 180, 180]
TAU_MAX = [330, 330, 150, 56, 56, 56]


def cfg(**changes):
    return robot_cfg("ur10e", **changes)


@pytest.fixture(scope="module")
def arm():
    return UR10eArm.from_config(cfg())


def test_from_config_matches_tables(arm):
    assert arm.name == "ur10e" and arm.nq == 6 and arm.limits.nq == 6
    np.testing.assert_allclose(arm.limits.q_max, 2 * np.pi)
    np.testing.assert_allclose(arm.limits.qd_max, np.radians(QD_MAX_DEG))
    np.testing.assert_allclose(arm.limits.qdd_max, 10.0)
    np.testing.assert_allclose(arm.tau_max, TAU_MAX)
    np.testing.assert_allclose(arm.true_model.viscous_friction, [8.0, 6.0, 0.5, 0.005, 0.01, 0.0])
    np.testing.assert_array_equal(arm.prior_model.viscous_friction, 0.0)
    assert arm.true_model.tool_frame == "tool0"


def test_urdf_limits_are_table_6_7():
    joints = [j for j in ET.parse(ROBOTS / "ur10e.urdf").getroot().iter("joint") if j.get("type") == "revolute"]
    assert len(joints) == 6
    for j, qd, tau in zip(joints, QD_MAX_DEG, TAU_MAX, strict=True):
        lim = j.find("limit")
        assert float(lim.get("upper")) == pytest.approx(2 * np.pi) == -float(lim.get("lower"))
        assert float(lim.get("velocity")) == pytest.approx(np.radians(qd))
        assert float(lim.get("effort")) == tau


def test_prior_differs_only_in_last_link(arm):
    mt, mp = arm.true_model.model, arm.prior_model.model
    for i in range(1, mt.njoints):
        assert mt.jointPlacements[i].isApprox(mp.jointPlacements[i], 0.0)
        same = np.array_equal(mt.inertias[i].matrix(), mp.inertias[i].matrix())
        assert same == (i < mt.njoints - 1), f"link {i}"
    assert [f.name for f in mt.frames] == [f.name for f in mp.frames]
    # Table 6.8 values of wrist_3_link itself (the merged body also carries the 1e-6 kg flange and tool0 frames)
    for fname, mass, diag in (
        ("ur10e.urdf", 0.202, (1.444e-4, 1.444e-4, 2.045e-4)),
        ("ur10e_prior.urdf", 0.4, (3.0e-4, 3.0e-4, 4.0e-4)),
    ):
        link = next(lk for lk in ET.parse(ROBOTS / fname).getroot().iter("link") if lk.get("name") == "wrist_3_link")
        assert float(link.find("inertial/mass").get("value")) == mass
        inertia = link.find("inertial/inertia")
        np.testing.assert_allclose([float(inertia.get(k)) for k in ("ixx", "iyy", "izz")], diag, rtol=2e-3)
    assert mp.inertias[-1].mass - mt.inertias[-1].mass == pytest.approx(0.4 - 0.202, abs=1e-12)


def test_no_link_without_explicit_inertial():
    for fname in ("ur10e.urdf", "ur10e_prior.urdf"):
        links = list(ET.parse(ROBOTS / fname).getroot().iter("link"))
        assert len(links) == 11 and all(lk.find("inertial/mass") is not None for lk in links)


def dh_tool_pose(q):
    """Tool pose in base_link from Table 6.6: base_link -> DH frame 0 is Rz(pi); DH frame 6 = tool0."""
    T = np.diag([-1.0, -1.0, 1.0, 1.0])
    for qi, d, a, al in zip(q, DH_D, DH_A, DH_ALPHA, strict=True):
        ct, st, ca_, sa = np.cos(qi), np.sin(qi), np.cos(al), np.sin(al)
        T = T @ np.array(
            [[ct, -st * ca_, st * sa, a * ct], [st, ct * ca_, -ct * sa, a * st], [0, sa, ca_, d], [0, 0, 0, 1]]
        )
    return T


def test_forward_kinematics_reproduces_dh_table(arm):
    fk = arm.prior_model.casadi_forward_kinematics()
    rng = np.random.default_rng(7)
    for q in rng.uniform(-np.pi, np.pi, (20, 6)):
        T = dh_tool_pose(q)
        pos, quat = (np.asarray(v).ravel() for v in fk(q))
        np.testing.assert_allclose(pos, T[:3, 3], atol=1e-8)
        np.testing.assert_allclose(pin.Quaternion(quat[0], *quat[1:]).toRotationMatrix(), T[:3, :3], atol=1e-8)


@pytest.mark.parametrize("fname", ["ur10e.urdf", "ur10e_prior.urdf"])
@pytest.mark.parametrize("gravity", [9.81, 0.0])
def test_matches_pybullet(fname, gravity):
    ours = RigidBodyModel(ROBOTS / fname, gravity=gravity)  # zero friction: PyBullet ignores damping here
    id_fn = ours.casadi_inverse_dynamics()
    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(
            str(ROBOTS / fname), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid
        )
        p.setGravity(0, 0, -gravity, physicsClientId=cid)
        rng = np.random.default_rng(11)
        for _ in range(10):
            q, qd, qdd = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 6), rng.uniform(-8, 8, 6)
            M_pb = np.array(p.calculateMassMatrix(body, q.tolist(), physicsClientId=cid))
            tau_pb = np.array(
                p.calculateInverseDynamics(body, q.tolist(), qd.tolist(), qdd.tolist(), physicsClientId=cid)
            )
            np.testing.assert_allclose(ours.mass_matrix(q), M_pb, atol=1e-6)
            np.testing.assert_allclose(np.asarray(id_fn(q, qd, qdd)).ravel(), tau_pb, atol=1e-6)
    finally:
        p.disconnect(cid)


def test_prior_gap_is_significant(arm):
    """Mass mismatch plus friction give a torque gap a GP can learn (guards against two identical models)."""
    q, qd, qdd = np.radians([100, -150, -50, -70, -70, 90]), np.zeros(6), np.full(6, 5.0)  # q0 of Table 6.10
    gap = arm.prior_model.inverse_dynamics(q, qd, qdd) - arm.true_model.inverse_dynamics(q, qd, qdd)
    assert np.abs(gap).max() > 0.05


def test_casadi_forward_dynamics_signature(arm):
    fd = arm.true_model.casadi_forward_dynamics("ur_fd")
    assert fd.name() == "ur_fd" and fd.name_in() == ["x", "tau"] and fd.name_out() == ["xdot"]
    assert fd.size_in(0) == (12, 1) and fd.size_in(1) == (6, 1) and fd.size_out(0) == (12, 1)
    x, tau = np.r_[0.3 * np.ones(6), 0.5 * np.ones(6)], np.ones(6)
    np.testing.assert_allclose(
        np.asarray(fd(x, tau)).ravel()[6:], arm.true_model.forward_dynamics(x[:6], x[6:], tau), rtol=1e-9, atol=1e-9
    )


def test_config_errors(tmp_path):
    with pytest.raises(MissingInputError, match="nowhere.urdf"):
        UR10eArm.from_config(cfg(urdf_true="data/robots/nowhere.urdf"))
    with pytest.raises(ConfigError, match="urdf_prior"):
        UR10eArm.from_config(cfg(urdf_prior=""))
    with pytest.raises(ConfigError, match="viscous_friction"):
        UR10eArm.from_config(cfg(viscous_friction=[1.0, 2.0]))
    with pytest.raises(ConfigError, match="tau_max"):
        UR10eArm.from_config(cfg(tau_max=[330.0, 330.0, 150.0, 56.0, 56.0, 0.0]))
    with pytest.raises(ConfigError, match="robot.limits"):
        UR10eArm.from_config(cfg(**{"limits.qdd_max": [10.0] * 5}))
    absolute = UR10eArm.from_config(cfg(urdf_true=str(ROBOTS / "ur10e.urdf")))
    assert absolute.true_model.urdf_path.is_absolute()
