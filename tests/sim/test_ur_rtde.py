"""ur_rtde back end without hardware: pose <-> RTDE rotation-vector mapping (A.3), a fake RTDE pair for
reset/step/measure, deadline timing, and clear errors when ur_rtde is missing or the robot unreachable."""

import builtins

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.errors import ConfigError, GpmpcError, NonFiniteDataError
from gpmpc.geometry.rotations import quat_to_rotation_matrix
from gpmpc.sim.ur_rtde_ import URRTDEInterface, pq_to_tcp_pose, speedj_arguments, tcp_pose_to_pq
from tests.conftest import compose_cfg

finite = st.floats(-3.0, 3.0, allow_nan=False)


def test_known_value_90_degrees_about_z():
    p, quat = tcp_pose_to_pq([0.1, 0.2, 0.3, 0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(p, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(quat, [np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)], atol=1e-15)
    np.testing.assert_allclose(quat_to_rotation_matrix(quat) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(pq_to_tcp_pose(p, quat), [0.1, 0.2, 0.3, 0.0, 0.0, np.pi / 2], atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(st.lists(finite, min_size=6, max_size=6))
def test_round_trip_pose_to_rtde_and_back(values):
    pose = np.array(values)
    if np.linalg.norm(pose[3:]) >= np.pi - 1e-6:  # keep the rotation vector inside the shortest representative
        pose[3:] *= 3.0 / np.linalg.norm(pose[3:])
    p, quat = tcp_pose_to_pq(pose)
    assert np.linalg.norm(quat) == pytest.approx(1.0)
    np.testing.assert_allclose(pq_to_tcp_pose(p, quat), pose, atol=1e-10)
    np.testing.assert_allclose(pq_to_tcp_pose(p, -quat), pose, atol=1e-10)  # q and -q: the same rotation vector


class FakeRTDE:
    """Records the calls of both RTDE interfaces; the robot follows speedJ set-points ideally."""

    def __init__(self):
        self.calls, self.q, self.qd = [], np.zeros(6), np.zeros(6)

    def moveJ(self, q, speed, acceleration):
        self.calls.append(("moveJ", list(q), speed, acceleration))
        self.q = np.array(q)
        return True

    def speedJ(self, qd, acceleration, time):
        self.calls.append(("speedJ", list(qd), acceleration, time))
        self.qd = np.array(qd)

    def getActualQ(self):
        return list(self.q)

    def getActualQd(self):
        return list(self.qd)

    def getTargetMoment(self):
        return [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]

    def getActualTCPPose(self):
        return [0.5, 0.0, 1.0, np.pi, 0.0, 0.0]

    def speedStop(self):
        self.calls.append(("speedStop",))

    def stopScript(self):
        self.calls.append(("stopScript",))

    def disconnect(self):
        self.calls.append(("disconnect",))


class FakeClock:
    def __init__(self):
        self.t, self.slept = 100.0, []

    def __call__(self):
        return self.t

    def sleep(self, dt):
        self.slept.append(dt)
        self.t += dt


def _robot(fake, clock, **kw):
    return URRTDEInterface(
        fake, fake, control_period=0.015, speedj_acceleration=1.5, clock=clock, sleep=clock.sleep, **kw
    )


def test_reset_step_measure_map_to_movej_speedj_and_actual_q():
    fake, clock = FakeRTDE(), FakeClock()
    robot = _robot(fake, clock)
    assert robot.command_kind == "velocity"
    q0 = np.deg2rad([135.0, -120.0, -100.0, -50.0, 70.0, 0.0])
    robot.reset(q0, np.zeros(6))
    assert fake.calls[0] == ("moveJ", list(q0), 0.3, 0.5)
    qd = np.array([0.1, -0.2, 0.3, 0.0, 0.05, -0.05])
    clock.t += 0.004  # the controller used 4 ms
    robot.step(qd)
    assert fake.calls[1] == ("speedJ", list(qd), 1.5, 0.0)
    assert clock.slept == [pytest.approx(0.011)]  # sleeps to the end of the 15 ms period
    m = robot.measure()
    np.testing.assert_allclose(m.q, q0)
    np.testing.assert_allclose(m.qd, qd)
    np.testing.assert_allclose(robot.true_state, np.concatenate([q0, qd]))
    np.testing.assert_allclose(robot.last_applied_torque, [1, 2, 3, 4, 5, 6])
    p, quat = robot.tcp_pose()
    np.testing.assert_allclose(quat, [0.0, 1.0, 0.0, 0.0], atol=1e-15)
    clock.t += 0.02  # an overrun: the next period starts at once
    robot.step(qd)
    assert robot.overruns == 1 and len(clock.slept) == 1
    robot.close()
    robot.close()
    # control and receive are the same fake here: disconnect twice, and close() is idempotent
    assert [c[0] for c in fake.calls[3:]] == ["speedStop", "stopScript", "disconnect", "disconnect"]


def test_step_errors():
    fake, clock = FakeRTDE(), FakeClock()
    robot = _robot(fake, clock)
    with pytest.raises(GpmpcError, match="before reset"):
        robot.step(np.zeros(6))
    robot.reset(np.zeros(6), np.zeros(6))
    with pytest.raises(NonFiniteDataError):
        robot.step(np.array([0.0, np.nan, 0, 0, 0, 0]))
    with pytest.raises(ConfigError) as err:
        robot.reset(np.zeros(6), np.ones(6))
    assert err.value.field == "experiment.qd0"
    assert speedj_arguments(np.ones(6), 2, 0) == ([1.0] * 6, 2.0, 0.0)


def test_missing_package_says_how_to_install(monkeypatch, tmp_path):
    real_import = builtins.__import__

    def no_rtde(name, *args, **kw):
        if name.startswith("rtde_"):
            raise ImportError(f"No module named '{name}'")
        return real_import(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", no_rtde)
    cfg = compose_cfg(["experiment=ur10e_lab_joint", "sim=ur_rtde", "sim.robot_ip=127.0.0.1"], tmp_path)
    from gpmpc.stages import common

    with pytest.raises(ConfigError) as err:
        common.build_simulator(cfg, common.build_robot(cfg))
    assert err.value.field == "sim.name" and "pip install ur-rtde" in str(err.value)


def test_unreachable_robot_names_the_ip_field(monkeypatch):
    import sys
    import types

    for mod in ("rtde_control", "rtde_receive"):  # stand-ins: the reachability check fails before they are used
        monkeypatch.setitem(sys.modules, mod, types.ModuleType(mod))
    from omegaconf import OmegaConf

    s = OmegaConf.create({"robot_ip": "127.0.0.1", "connect_timeout": 0.5, "control_period": 0.015})
    with pytest.raises(ConfigError) as err:  # nothing listens on the RTDE port of localhost
        URRTDEInterface.from_config(s, nq=6)
    assert err.value.field == "sim.robot_ip"
    with pytest.raises(ConfigError) as err:
        URRTDEInterface.from_config(OmegaConf.create({"control_period": 0.015}), nq=6)
    assert err.value.field == "sim.robot_ip"
