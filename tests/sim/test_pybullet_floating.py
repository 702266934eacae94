"""PyBulletSimulator with a free-floating base (space manipulator, thesis §6.4): initial base pose, zero momentum
kept under joint torques, base twist of eq. 5.42."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from gpmpc.geometry.rotations import euler_zyx_to_quat
from gpmpc.stages import common
from tests.conftest import compose_cfg


@pytest.fixture(scope="module")
def setup():
    cfg = compose_cfg(["experiment=space_joint", "sim.velocity_noise_std=0"])
    robot = common.build_robot(cfg)
    sim = common.build_simulator(cfg, robot)
    yield robot, sim
    sim.close()


def _momenta(sim) -> tuple[np.ndarray, np.ndarray, float]:
    """Total linear momentum, angular momentum about the system centre of mass (inertial frame) and a momentum
    scale sum_i m_i |v_i| + |I_i w_i| of the moving links, from PyBullet's own link states."""
    cid, body = sim._client, sim._body
    rows = []
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
    v, w = p.getBaseVelocity(body, physicsClientId=cid)
    rows.append((-1, pos, orn, v, w))
    for j in range(p.getNumJoints(body, physicsClientId=cid)):
        s = p.getLinkState(body, j, computeLinkVelocity=1, physicsClientId=cid)
        rows.append((j, s[0], s[1], s[6], s[7]))
    m = np.array([p.getDynamicsInfo(body, j, physicsClientId=cid)[0] for j, *_ in rows])
    c = np.array([r[1] for r in rows])
    com = m @ c / m.sum()
    P, L, scale = np.zeros(3), np.zeros(3), 0.0
    for mi, (j, ci, oi, vi, wi) in zip(m, rows, strict=True):
        info = p.getDynamicsInfo(body, j, physicsClientId=cid)
        R = np.array(p.getMatrixFromQuaternion(oi)).reshape(3, 3)  # COM (inertial) frame orientation
        Iw = R @ np.diag(info[2]) @ R.T
        vi, wi = np.asarray(vi), np.asarray(wi)
        P += mi * vi
        L += Iw @ wi + mi * np.cross(np.asarray(ci) - com, vi)
        if j >= 0:
            scale += mi * np.linalg.norm(vi) + np.linalg.norm(Iw @ wi)
    return P, L, scale


def test_base_starts_at_the_configured_pose(setup):
    robot, sim = setup
    sim.reset(np.radians([0.0, -20.0, 30.0]), np.zeros(3))
    b = sim.base_state()
    np.testing.assert_allclose(b.position, [0.0, 0.0, 1.0], atol=1e-12)
    quat = euler_zyx_to_quat(np.radians([90.0, 0.0, 0.0]))
    assert min(np.abs(b.quat - quat).max(), np.abs(b.quat + quat).max()) < 1e-9
    np.testing.assert_allclose(b.pose, robot.base_initial_pose, atol=1e-9)
    np.testing.assert_allclose(np.r_[b.velocity, b.angular_velocity], 0.0, atol=1e-12)


def _torque_run(sim) -> tuple[float, float, float]:
    """0.6 s of joint torques from rest; the largest relative linear / angular momentum and the largest scale."""
    sim.reset(np.radians([0.0, -20.0, 30.0]), np.zeros(3))
    tau = np.array([2.0, -3.0, 1.0])
    worst_p = worst_l = top = 0.0
    for k in range(60):
        sim.step(tau if k < 40 else -tau)
        P, L, scale = _momenta(sim)
        worst_p, worst_l = max(worst_p, np.linalg.norm(P) / scale), max(worst_l, np.linalg.norm(L) / scale)
        top = max(top, scale)
    return worst_p, worst_l, top


def test_momentum_stays_zero_and_base_twist_is_eq_5_42(setup):
    robot, sim = setup
    worst_p, worst_l, top = _torque_run(sim)
    assert top > 1.0  # not vacuous: the links carry momentum
    # zero up to the O(dt) inconsistency of PyBullet's semi-implicit Euler states (measured 1.6 % / 0.9 % at 5 ms)
    assert worst_p < 0.03 and worst_l < 0.02
    x = sim.true_state
    twist = sim.base_state().body_twist()
    np.testing.assert_allclose(twist, robot.true_model.base_twist(x[:3], x[3:]), atol=0.02 * np.abs(twist).max())
    assert np.linalg.norm(sim.base_state().position - [0.0, 0.0, 1.0]) > 1e-3  # the base moved
    cfg = compose_cfg(["experiment=space_joint", "sim.velocity_noise_std=0", "sim.dt=0.001"])
    fine = common.build_simulator(cfg, robot)
    try:
        fine_p, fine_l, _ = _torque_run(fine)
    finally:
        fine.close()
    assert fine_p < 0.3 * worst_p and fine_l < 0.3 * worst_l  # shrinks with dt: a discretisation effect only


def test_reset_with_joint_velocity_has_zero_momentum(setup):
    robot, sim = setup
    sim.reset(np.radians([10.0, -20.0, 30.0]), np.array([0.5, -0.4, 0.8]))
    P, L, scale = _momenta(sim)
    assert scale > 0.5
    assert np.linalg.norm(P) <= 1e-9 * max(scale, 1.0) and np.linalg.norm(L) <= 1e-9 * max(scale, 1.0)
