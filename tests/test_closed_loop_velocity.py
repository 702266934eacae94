"""Closed loop with a velocity back end: sends x_plan[1][nq:] (thesis §6.3), logs it and the applied torque; the
torque path is unchanged; excitation shifts the set-point by t_s * du; bad command kinds are rejected."""

import numpy as np
import pytest

from gpmpc.closed_loop import T_QD_COMMAND, T_TAU, T_U, run_closed_loop
from gpmpc.control.base import Controller, StepResult
from gpmpc.errors import ConfigError, GpmpcError
from gpmpc.logs.reader import read_log
from gpmpc.logs.writer import LogWriter
from gpmpc.sim.base import Measurement

NQ, N, TS = 2, 3, 0.015


class FakeController(Controller):
    """Plans a state sequence that differs from anything the loop could reconstruct from u alone."""

    name, nx, nu, horizon = "fake", 2 * NQ, NQ, N

    def __init__(self, input_kind: str = "acceleration") -> None:
        self.input_kind, self.k = input_kind, 0

    def reset(self, x0):
        self.k = 0

    def prepare(self, ref):
        return 0.0

    def feedback(self, x0):
        self.k += 1
        x_plan = np.tile(x0, (N + 1, 1)) + 0.01 * self.k * np.arange(N + 1)[:, None] * np.arange(1, 2 * NQ + 1)
        return StepResult(
            u=np.array([1.0, -2.0]) * self.k,
            x_plan=x_plan,
            u_plan=np.zeros((N, NQ)),
            status="ok",
            failed=False,
            qp_iter=1,
            t_prep_ms=0.1,
            t_feedback_ms=0.2,
        )


class FakeVelocityRobot:
    """Ideal velocity source: q += t_s qd_cmd; 'applies' a torque 10 * qd_cmd."""

    command_kind = "velocity"
    control_period = TS

    def __init__(self):
        self.q, self.qd, self.sent = np.zeros(NQ), np.zeros(NQ), []
        self.last_applied_torque = np.zeros(NQ)

    def reset(self, q0, qd0):
        self.q, self.qd = np.array(q0, float), np.array(qd0, float)

    def step(self, cmd):
        self.sent.append(np.array(cmd))
        self.qd = np.array(cmd)
        self.q = self.q + TS * self.qd
        self.last_applied_torque = 10.0 * self.qd

    def measure(self):
        return Measurement(q=self.q.copy(), qd=self.qd.copy())

    @property
    def true_state(self):
        return np.concatenate([self.q, self.qd])


def _run(sim, ctrl, steps=5, writer=None, excitation=None, inverse=None):
    inverse = inverse or (lambda q, qd, u: 3.0 * u)
    return run_closed_loop(
        sim=sim,
        controller=ctrl,
        prior_inverse_dynamics=inverse,
        reference=np.zeros((steps + N + 1, 2 * NQ)),
        q0=np.array([0.1, 0.2]),
        qd0=np.zeros(NQ),
        steps=steps,
        writer=writer,
        excitation=excitation,
    )


@pytest.mark.parametrize("kind", ["acceleration", "torque"])
def test_sends_the_predicted_next_velocity_and_logs_it(kind, tmp_path):
    sim, ctrl = FakeVelocityRobot(), FakeController(kind)
    plans = []
    orig = ctrl.feedback
    ctrl.feedback = lambda x0: plans.append(orig(x0)) or plans[-1]
    with LogWriter(tmp_path / "run.mcap") as w:
        _run(sim, ctrl, writer=w)
    expected = np.array([r.x_plan[1][NQ:] for r in plans])
    np.testing.assert_allclose(np.array(sim.sent), expected)
    log = read_log(tmp_path / "run.mcap")
    np.testing.assert_allclose(log.vector(T_QD_COMMAND, "qd"), expected)
    np.testing.assert_allclose(log.vector(T_TAU, "tau"), 10.0 * expected)  # what the back end applied
    u = np.array([r.u for r in plans])
    np.testing.assert_allclose(log.vector(T_U, "u"), u)
    np.testing.assert_allclose(log.vector(T_TAU, "tau_computed"), u if kind == "torque" else 3.0 * u)


def test_excitation_shifts_the_set_point_by_ts_times_du():
    sim, ctrl = FakeVelocityRobot(), FakeController()
    plans = []
    orig = ctrl.feedback
    ctrl.feedback = lambda x0: plans.append(orig(x0)) or plans[-1]
    du = np.array([0.5, -0.25])
    _run(sim, ctrl, excitation=lambda k: du)
    np.testing.assert_allclose(np.array(sim.sent), np.array([r.x_plan[1][NQ:] + TS * du for r in plans]))
    with pytest.raises(GpmpcError, match="acceleration-input"):
        _run(FakeVelocityRobot(), FakeController("torque"), excitation=lambda k: du)


def test_torque_back_end_without_command_kind_still_gets_the_torque():
    sim = FakeVelocityRobot()
    del FakeVelocityRobot.command_kind  # default "torque" when the attribute is missing
    try:
        _run(sim, FakeController(), steps=3)
    finally:
        FakeVelocityRobot.command_kind = "velocity"
    np.testing.assert_allclose(np.array(sim.sent), 3.0 * np.array([[1.0, -2.0], [2.0, -4.0], [3.0, -6.0]]))


def test_unknown_command_kind_is_a_config_error():
    sim = FakeVelocityRobot()
    sim.command_kind = "position"
    with pytest.raises(ConfigError) as err:
        _run(sim, FakeController())
    assert err.value.field == "sim.name"


@pytest.mark.parametrize("controller", ["linear_mpc", "nmpc"])
def test_lab_experiment_sends_the_logged_one_step_velocity(controller, tmp_path):
    from gpmpc.stages import rollout
    from tests.conftest import compose_cfg

    cfg = compose_cfg(
        [
            "experiment=ur10e_lab_joint",
            f"controller={controller}",
            "experiment.duration=0.15",
            "progress_every=0",
            "controller.mpc.codegen.enabled=false",
            f"sim.adapter.cache_dir={tmp_path}",
        ],
        tmp_path,
    )
    out = rollout.run_evaluate(cfg)
    log = read_log(out["path"])
    sent = log.vector(T_QD_COMMAND, "qd")
    assert sent.shape == (10, 6)
    np.testing.assert_allclose(sent, log.vector("/prediction/one_step", "x")[:, 6:])
    tau = log.vector(T_TAU, "tau")
    assert np.abs(tau[:, 1]).min() > 50.0  # the robot's own gravity compensation, not the g = 0 prior's torque
    assert np.abs(log.vector(T_TAU, "tau_computed")[:, 1]).max() < 50.0
