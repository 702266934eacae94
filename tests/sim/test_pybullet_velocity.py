"""Velocity-commanded PyBullet back end: tracking, gravity compensation from the own model, adapter error under P
vs PI, global loop tick counter, saturation, friction, config wiring and errors."""

from pathlib import Path

import numpy as np
import pytest

from gpmpc.errors import ConfigError
from gpmpc.robots.payload import urdf_with_payload
from gpmpc.robots.rigid_body import RigidBodyModel
from gpmpc.sim.pybullet_velocity import PyBulletVelocitySimulator
from tests.conftest import compose_cfg

UR10E = Path(__file__).resolve().parents[2] / "data" / "robots" / "ur10e.urdf"
FV = np.array([8.0, 6.0, 0.5, 0.005, 0.01, 0.0])
TAU_MAX = np.array([330.0, 330.0, 150.0, 56.0, 56.0, 56.0])
Q0 = np.deg2rad([135.0, -120.0, -100.0, -50.0, 70.0, 0.0])
OWN = RigidBodyModel(UR10E, gravity=9.81, viscous_friction=FV)  # the robot's own model: no adapter


def _sim(urdf=UR10E, period=0.002, **kw) -> PyBulletVelocitySimulator:
    args = dict(
        own_model=OWN,
        dt=0.001,
        control_period=period,
        velocity_noise_std=0.0,
        seed=0,
        viscous_friction=FV,
        gravity=9.81,
        tau_max=TAU_MAX,
        joint_names=OWN.joint_names,
    )
    return PyBulletVelocitySimulator(urdf, **{**args, **kw})


def test_tracks_a_constant_velocity_within_a_few_loop_periods():
    cmd = np.array([0.3, -0.2, 0.4, 0.5, -0.5, 0.8])
    with _sim() as sim:
        assert sim.command_kind == "velocity"
        sim.reset(Q0, np.zeros(6))
        errs = []
        for _ in range(40):  # 40 loop periods = 80 ms
            sim.step(cmd)
            errs.append(np.abs(sim.true_state[6:] - cmd).max())
    assert errs[0] > 0.05  # it is a loop, not an ideal velocity source
    assert max(errs[25:]) < 1e-3, errs[25:]  # |e| < 1e-3 rad/s after 25 loop periods (50 ms, 3.3 t_s)


def test_gravity_compensation_holds_the_robot_without_adapter():
    with _sim(period=0.015) as sim:
        sim.reset(Q0, np.zeros(6))
        for _ in range(67):  # 1 s at qd_cmd = 0
            sim.step(np.zeros(6))
        drift = np.abs(sim.true_state[:6] - Q0).max()
        applied = sim.last_applied_torque
    assert drift < 1e-5, drift
    g = OWN.inverse_dynamics(Q0, np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(applied, g, atol=1e-2)  # the motor torque is the gravity torque
    assert np.abs(g[1]) > 50.0


def test_adapter_leaves_a_steady_error_under_p_and_the_integral_rejects_it(tmp_path):
    urdf = urdf_with_payload(UR10E, mass=0.5, cache_dir=tmp_path)
    true = RigidBodyModel(urdf, gravity=9.81)
    dg = true.inverse_dynamics(Q0, np.zeros(6), np.zeros(6)) - OWN.inverse_dynamics(Q0, np.zeros(6), np.zeros(6))
    kv = 300.0
    with _sim(urdf, ki=0.0, kv=kv) as sim:  # pure P (+ own-model gravity compensation)
        sim.reset(Q0, np.zeros(6))
        for _ in range(25):
            sim.step(np.zeros(6))
        qd_p = sim.true_state[6:]
    # quasi-static balance M_own kv (0 - qd) + g_own = g_true + F_v qd  ->  qd = -(kv M_own + F_v)^-1 dg
    expected = -np.linalg.solve(kv * OWN.mass_matrix(Q0) + np.diag(FV), dg)
    assert np.abs(expected).max() > 1e-2  # measurable: the adapter makes the robot sag
    np.testing.assert_allclose(qd_p, expected, rtol=0.05, atol=1e-4)
    with _sim(urdf) as sim:  # PI: the integral term takes up the payload's weight
        sim.reset(Q0, np.zeros(6))
        for _ in range(250):
            sim.step(np.zeros(6))
        qd_pi, drift = sim.true_state[6:], np.abs(sim.true_state[:6] - Q0).max()
    assert np.abs(qd_pi).max() < 1e-4 and drift < 5e-3, (qd_pi, drift)


def test_loop_ticks_every_2ms_across_15ms_control_periods(monkeypatch):
    with _sim(period=0.015) as sim:
        calls = []
        orig = sim.loop_torque
        monkeypatch.setattr(sim, "loop_torque", lambda q, qd, c: calls.append(1) or orig(q, qd, c))
        sim.reset(Q0, np.zeros(6))
        for _ in range(3):
            sim.step(np.zeros(6))
        assert len(calls) == 23  # sub-steps 0, 2, ..., 44 of 45: the counter carries over period boundaries
        sim.reset(Q0, np.zeros(6))
        sim.step(np.zeros(6))
        assert len(calls) == 23 + 8  # reset restarts the counter


def test_torque_saturates_and_friction_still_applies():
    with _sim(period=0.015) as sim:
        sim.reset(Q0, np.zeros(6))
        sim.step(np.full(6, 50.0))  # unreachable set-point
        assert np.all(np.abs(sim.last_applied_torque) <= TAU_MAX + 1e-9)
        assert np.allclose(np.abs(sim.last_applied_torque[:3]), TAU_MAX[:3])
        np.testing.assert_allclose(sim.last_damping_torque, -FV * sim.true_state[6:], rtol=0.2)


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"loop_period": 0.0025}, "sim.loop_period"),
        ({"kv": -1.0}, "sim.kv"),
        ({"ki": [1.0, 2.0]}, "sim.ki"),
        ({"tau_max": TAU_MAX[:5]}, "robot.tau_max"),
    ],
)
def test_config_errors_name_their_field(kw, field):
    with pytest.raises(ConfigError) as err:
        _sim(**kw)
    assert err.value.field == field


def test_build_simulator_wires_the_lab_config(tmp_path):
    from gpmpc.stages import common

    cfg = compose_cfg(
        ["experiment=ur10e_lab_joint", "sim.adapter.mass=0.7", f"sim.adapter.cache_dir={tmp_path}"], tmp_path
    )
    robot = common.build_robot(cfg)
    assert robot.prior_model.gravity == 0.0 and robot.true_model.gravity == 9.81
    sim = common.build_simulator(cfg, robot)
    try:
        assert isinstance(sim, PyBulletVelocitySimulator) and sim.substeps == 15 and sim.loop_substeps == 2
        assert sim.own_model is robot.true_model and "payload" in sim_path_name(tmp_path)
    finally:
        sim.close()


def sim_path_name(folder: Path) -> str:
    return " ".join(p.name for p in folder.glob("*.urdf"))


def test_prior_gravity_defaults_to_gravity_and_is_validated(tmp_path):
    from gpmpc.stages import common

    robot = common.build_robot(compose_cfg(["experiment=ur10e_task"], tmp_path))
    assert robot.prior_model.gravity == robot.true_model.gravity == 9.81
    with pytest.raises(ConfigError) as err:
        common.build_robot(compose_cfg(["experiment=ur10e_lab_task", "robot.prior_gravity=-1"], tmp_path))
    assert err.value.field == "robot.prior_gravity"


# ---- what a real UR adds behind the interface (gpmpc/sim/ur_effects.py) ----
def test_tick_delay_releases_each_value_after_its_latency():
    from gpmpc.sim.ur_effects import TickDelay

    d = TickDelay(3)
    d.reset(np.zeros(2))
    d.push(0, np.ones(2))
    d.push(2, 2 * np.ones(2))
    assert [d.output(t)[0] for t in range(7)] == [0.0, 0.0, 0.0, 1.0, 1.0, 2.0, 2.0]


def test_speedj_ramp_bounds_the_leading_axis_and_all_axes_arrive_together():
    from gpmpc.sim.ur_effects import SpeedjRamp

    r = SpeedjRamp(0.5, 0.002, 3)
    r.reset(np.zeros(3))
    cmd = np.array([0.1, -0.05, 0.0])
    steps = [r.update(cmd).copy() for _ in range(120)]
    rates = np.diff(np.array([np.zeros(3), *steps]), axis=0) / 0.002
    assert np.max(np.abs(rates[:, 0])) <= 0.5 + 1e-12  # leading axis at the bound
    np.testing.assert_allclose(rates[:50, 1], -0.25)  # the other axis in proportion
    k = next(i for i, s in enumerate(steps) if np.allclose(s, cmd))
    assert k == 99  # 0.1 rad/s at 0.5 rad/s^2 = 0.2 s = 100 loop ticks; both axes arrive at once
    assert SpeedjRamp(None, 0.002, 3).update(cmd) is not None  # null: a step
    np.testing.assert_array_equal(SpeedjRamp(None, 0.002, 3).update(cmd), cmd)


def test_command_latency_delays_the_response_by_whole_ticks():
    cmd = np.full(6, 0.2)
    runs = {}
    for lat in (0.0, 0.004):  # two 2 ms loop periods
        with _sim(period=0.001, command_latency=lat) as sim:
            sim.reset(Q0, np.zeros(6))
            v = []
            for _ in range(12):
                sim.step(cmd)
                v.append(sim.true_state[6 + 4])
        runs[lat] = np.array(v)
    # with 4 ms latency the first 4 ticks still hold the old set-point; afterwards it is the same response, later
    assert np.max(np.abs(runs[0.004][:4])) < 1e-6 < np.max(np.abs(runs[0.0][:4]))
    np.testing.assert_allclose(runs[0.004][4:10], runs[0.0][:6], atol=1e-9)


def test_measurement_latency_reads_the_state_that_old():
    cmd = np.array([0.3, -0.2, 0.4, 0.5, -0.5, 0.8])
    with _sim(period=0.001, measurement_latency=0.004) as sim:
        sim.reset(Q0, np.zeros(6))
        history = [sim.true_state]
        for _ in range(20):
            sim.step(cmd)
            history.append(sim.true_state)
            m = sim.measure()
            np.testing.assert_allclose(m.x, history[max(0, len(history) - 1 - 4)], atol=1e-12)


def test_coulomb_friction_is_a_constant_drag_that_never_reverses_a_joint():
    from gpmpc.sim.ur_effects import coulomb_torque

    fc, inertia, dt = np.array([10.0, 2.0]), np.array([5.0, 2e-4]), 1e-3
    np.testing.assert_allclose(coulomb_torque(np.array([0.5, -0.5]), fc, np.array([5.0, 50.0]), dt), [-10.0, 2.0])
    # the light joint: only the torque that stops it within the step (2e-4 * 0.5 / 1e-3 = 0.1 N m)
    np.testing.assert_allclose(coulomb_torque(np.array([0.5, 0.5]), fc, inertia, dt), [-10.0, -0.1])
    np.testing.assert_allclose(coulomb_torque(np.zeros(2), fc, inertia, dt), 0.0)
    cmd = np.array([0.3, -0.2, 0.25, 0.3, -0.3, 0.4])
    with _sim(coulomb_friction=[10.0, 10.0, 5.0, 2.0, 2.0, 2.0]) as sim:  # constant drag: the integral rejects it
        sim.reset(Q0, np.zeros(6))
        for _ in range(300):  # 0.6 s
            sim.step(cmd)
        assert np.abs(sim.true_state[6:] - cmd).max() < 1e-3
        qd = sim.true_state[6:]
        drag = sim._friction(qd) + FV * qd
        full = np.array([10.0, 10.0, 5.0, 2.0, 2.0, 2.0])
        stop = np.diag(OWN.mass_matrix(sim.true_state[:6])) * np.abs(qd) / sim.dt
        np.testing.assert_allclose(drag, -np.sign(cmd) * np.minimum(full, stop), rtol=1e-6)
        assert np.all(stop[:4] > full[:4])  # the heavy joints feel the whole drag


@pytest.mark.parametrize(
    "bad",
    [
        {"command_latency": 0.0015},
        {"measurement_latency": -0.001},
        {"speedj_acceleration": 0.0},
        {"coulomb_friction": [1.0, 2.0]},
    ],
)
def test_bad_lab_effect_knobs_name_the_field(bad):
    with pytest.raises(ConfigError) as err:
        _sim(**bad)
    assert err.value.field == "sim." + next(iter(bad))


def test_lab_experiments_enable_the_documented_effects():
    cfg = compose_cfg(["experiment=ur10e_lab_joint"])
    assert cfg.sim.command_latency == cfg.sim.measurement_latency == 0.002
    assert cfg.sim.speedj_acceleration == 1.5 and len(cfg.sim.coulomb_friction) == 6
