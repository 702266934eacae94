"""Known answers for the numbers we publish: hand-made logs whose metrics are known in closed form, through
tabulate into the tables; GP training targets of a synthetic collect log with a known disturbance; the reference
window the closed loop hands each step."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gpmpc import closed_loop as ch
from gpmpc.control.base import StepResult
from gpmpc.control.double_integrator import disturbance_matrix, exact_discretisation
from gpmpc.geometry.rotations import euler_zyx_to_quat, quat_to_euler_zyx
from gpmpc.logs.reader import read_log
from gpmpc.logs.writer import LogWriter
from gpmpc.sim.base import Measurement
from gpmpc.stages import common, tabulate
from gpmpc.stages.initial_state import initial_state
from gpmpc.stages.train import dataset_from_log
from tests.conftest import compose_cfg, tabulate_only

T = 200  # steps of a hand-made run
#: a constant error e over the T + 1 samples of a run gives the tracking RMSE (6.3) |e| sqrt((T + 1) / T): the sum
#: runs over k = 0..N_T and is divided by N_T, as printed
_STEPS_FACTOR = np.sqrt((T + 1) / T)


def _write_run(path, cfg, t, measured_q, measured_qd, reference, x_pred, failed, stage="evaluate", reference_rows=None):
    """A log with the channels tabulate reads; reference: {"q", "qd"} or {"p", "quat"} rows (T+1), of which only the
    first ``reference_rows`` are written when given (a log cut short)."""
    with LogWriter(path, metadata=common.run_metadata(cfg, stage)) as w:
        for k in range(T + 1):
            w.write(ch.T_MEASURED, t[k], {"k": k, "q": measured_q[k], "qd": measured_qd[k]})
            if reference_rows is None or k < reference_rows:
                w.write(ch.T_REFERENCE, t[k], {name: rows[k] for name, rows in reference.items()})
            if k < T:
                w.write(ch.T_PRED, t[k], {"x": x_pred[k]})
                w.write(
                    ch.T_SOLVER,
                    t[k],
                    {
                        "t_prep_ms": 0.25,
                        "t_feedback_ms": 0.5 + 0.001 * k,
                        "t_total_ms": 0.75 + 0.001 * k,
                        "qp_iter": 3,
                        "status": "failed" if failed[k] else "solved",
                        "failed": bool(failed[k]),
                    },
                )


# controller -> (joint offset norm factor, prediction offset factor, failed steps)
JOINT_RUNS = {"linear_mpc": (3.0, 40.0, 0), "gp_mpc": (1.0, 1.0, 5), "nmpc": (2.0, 50.0, 2)}


@pytest.fixture(scope="module")
def joint_tables(tmp_path_factory):
    """ur10e_joint runs: q = r + c (constant offset c), one-step prediction = next state + delta."""
    tmp = tmp_path_factory.mktemp("known_joint")
    rng = np.random.default_rng(0)
    answers = {}
    for ctrl, (c_scale, d_scale, n_failed) in JOINT_RUNS.items():
        cfg = compose_cfg(["experiment=ur10e_joint", f"controller={ctrl}"], tmp)
        ts = float(cfg.sim.control_period)
        t = np.arange(T + 1) * ts
        # a fast reference: reading the measurement one step off in time would add ~0.5 rad * 8 rad/s * ts of error
        ref_q = 0.5 * np.sin(8.0 * t[:, None] + np.arange(6))
        ref_qd = 4.0 * np.cos(8.0 * t[:, None] + np.arange(6))
        c = 1e-3 * c_scale * np.array([1.0, -2.0, 0.5, 0.0, 1.5, -1.0])
        delta = 1e-4 * d_scale * np.linspace(-1.0, 1.0, 12)
        q, qd = ref_q + c, ref_qd.copy()
        x = np.hstack([q, qd])
        failed = np.zeros(T, bool)
        failed[rng.choice(T, n_failed, replace=False)] = True
        _write_run(common.evaluation_log_path(cfg), cfg, t, q, qd, {"q": ref_q, "qd": ref_qd}, x[1:] + delta, failed)
        answers[ctrl] = {
            "rmse_q": np.linalg.norm(c) * _STEPS_FACTOR,
            "rmse_pred": np.linalg.norm(delta),
            "qp_failure_share": n_failed / T,
        }
    out = tabulate.run(compose_cfg(tabulate_only("ur10e_joint"), tmp))
    return tmp, out, answers


def test_joint_space_metrics_equal_their_closed_form(joint_tables):
    tmp, out, answers = joint_tables
    table = pd.read_csv(tmp / "results/tables.csv")
    assert list(table.columns[: len(tabulate.COLUMNS)]) == tabulate.COLUMNS  # present columns first
    ours = table[table.source == "gpmpc"].set_index("controller")
    thesis = table[table.source == "thesis"].set_index("controller")
    for ctrl, ans in answers.items():
        for key, value in ans.items():
            assert ours.loc[ctrl, key] == pytest.approx(value, rel=1e-5, abs=1e-12), (ctrl, key)
        assert ours.loc[ctrl, "rmse_q_ratio"] == pytest.approx(
            ours.loc[ctrl, "rmse_q"] / thesis.loc[ctrl, "rmse_q"], rel=1e-5
        )
        assert ours.loc[ctrl, "t_solver_median_ms"] == pytest.approx(0.75 + 0.001 * (T - 1) / 2, rel=1e-5)
    assert thesis["rmse_q_ratio"].isna().all()


def test_conclusions_line_reports_each_ordering(joint_tables):
    tmp, _, _ = joint_tables
    md = (tmp / "results/tables.md").read_text()
    section = md.split("## Table 6.11")[1].split("## ")[0]
    # ours: gp < nmpc < linear (RMSE_q), as the thesis; RMSE_pred: gp < linear < nmpc, where the thesis' linear and
    # NMPC lie within 1 % (0.07673, 0.07715): tied, so that pair says nothing
    assert "ordering by RMSE_q: ✔" in section and "ordering by RMSE_pred: ≈" in section
    assert "## Deviations from the thesis" in md
    assert "All 3 runs were written by the code at commit" in md  # one code version: one regeneration


def test_conclusions_flag_a_different_ordering():
    from gpmpc.stages.report import conclusions

    rows = pd.DataFrame(
        {
            "experiment": ["e"] * 4,
            "controller": ["a", "b", "a", "b"],
            "source": ["gpmpc", "gpmpc", "thesis", "thesis"],
            "rmse_q": [1.0, 2.0, 2.0, 1.0],
            "rmse_pred": [1.0, 2.0, 1.0, 2.0],
        }
    )
    line = conclusions(rows, ["e"], "rmse_q")
    assert "ordering by RMSE_q: ✗ (ours a 1 < b 2; thesis b 1 < a 2)" in line
    assert "ordering by RMSE_pred: ✔" in line
    tied = rows.assign(rmse_q=[1.0, 1.005, 2.0, 1.0])  # ours within 1 %: not a finding either way
    assert "ordering by RMSE_q: ≈ (ours a 1 ≈ b 1.005; thesis b 1 < a 2)" in conclusions(tied, ["e"], "rmse_q")


def test_task_space_metrics_equal_their_closed_form(tmp_path):
    """Tool held at FK(q0); reference offset by [3, 0, 4] mm and by +2 deg of yaw: RMSE_p = 5 mm, RMSE_o = 2 deg."""
    cfg = compose_cfg(["experiment=ur10e_task", "controller=linear_mpc"], tmp_path)
    robot = common.build_robot(cfg)
    q0, _ = initial_state(cfg, 6)
    p0, quat0 = robot.kinematics.forward_kinematics(q0)
    euler = quat_to_euler_zyx(np.asarray(quat0))
    quat_ref = euler_zyx_to_quat(euler + np.deg2rad([0.0, 0.0, 2.0]))
    t = np.arange(T + 1) * float(cfg.sim.control_period)
    q, qd = np.tile(q0, (T + 1, 1)), np.zeros((T + 1, 6))
    ref = {"p": np.tile(np.asarray(p0) + [3e-3, 0.0, 4e-3], (T + 1, 1)), "quat": np.tile(quat_ref, (T + 1, 1))}
    path = common.evaluation_log_path(cfg)
    _write_run(path, cfg, t, q, qd, ref, np.hstack([q, qd])[1:], np.zeros(T, bool))
    m = tabulate.metrics_from_log(read_log(path))
    assert m["rmse_p"] == pytest.approx(5e-3 * _STEPS_FACTOR, rel=1e-9)
    assert m["rmse_o_deg"] == pytest.approx(2.0 * _STEPS_FACTOR, rel=1e-6)
    assert m["rmse_pred"] == pytest.approx(0.0, abs=1e-15) and np.isnan(m["rmse_q"])


def test_training_targets_recover_a_known_disturbance(tmp_path):
    """x_{k+1} = A x_k + B u_k + B_d d_k with a known d_k: the targets B_d^+ (x_{k+1} - A x_k - B u_k) are d_k."""
    cfg = compose_cfg(["experiment=planar2_train"], tmp_path)
    ts = float(cfg.sim.control_period)
    A, B = exact_discretisation(2, ts)
    Bd = disturbance_matrix(2, ts)
    rng = np.random.default_rng(4)
    x = np.zeros((T + 1, 4))
    x[0] = [0.2, 1.1, 0.0, 0.0]
    u = rng.normal(0.0, 2.0, size=(T, 2))
    d = np.zeros((T, 2))
    for k in range(T):
        d[k] = [np.sin(3 * x[k, 0]) + 0.3 * u[k, 1], -0.5 * x[k, 3]]  # state- and input-dependent
        x[k + 1] = A @ x[k] + B @ u[k] + Bd @ d[k]
    path = common.collect_log_path(cfg)
    with LogWriter(path, metadata=common.run_metadata(cfg, "collect")) as w:
        for k in range(T + 1):
            w.write(ch.T_MEASURED, k * ts, {"k": k, "q": x[k, :2], "qd": x[k, 2:]})
            if k < T:
                w.write(ch.T_U, k * ts, {"u": u[k]})
    data = dataset_from_log(read_log(path), ts)
    np.testing.assert_allclose(data.Z, np.hstack([x[:T], u]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(data.Y, d, rtol=0, atol=1e-9)


class _RecordingController:
    """Records the reference window of every prepare() and the state of every feedback()."""

    name, input_kind, reference_kind = "recorder", "acceleration", "joint"

    def __init__(self, nx: int, N: int) -> None:
        self.nx, self.nu, self.horizon = nx, nx // 2, N
        self.windows, self.states = [], []

    def reset(self, x0):
        pass

    def prepare(self, ref):
        self.windows.append(np.array(ref))
        return 0.0

    def feedback(self, x0):
        self.states.append(np.array(x0))
        plan = np.tile(x0, (self.horizon + 1, 1))
        return StepResult(
            u=np.zeros(self.nu),
            x_plan=plan,
            u_plan=np.zeros((self.horizon, self.nu)),
            status="solved",
            failed=False,
            qp_iter=0,
            t_prep_ms=0.0,
            t_feedback_ms=0.0,
        )


class _CountingSim:
    """A 'robot' whose state after step k is k (every entry), so each feedback state names its step."""

    control_period, command_kind = 0.01, "torque"

    def __init__(self, nq: int) -> None:
        self.k, self.nq = 0, nq

    def reset(self, q0, qd0):
        self.k = 0

    def step(self, tau):
        self.k += 1

    def measure(self):
        return Measurement(np.full(self.nq, float(self.k)), np.zeros(self.nq))

    @property
    def true_state(self):
        return np.concatenate([np.full(self.nq, float(self.k)), np.zeros(self.nq)])


@pytest.mark.parametrize("reference_rows", [40, 13])  # long enough, and shorter than steps + N + 1
def test_closed_loop_hands_each_step_its_reference_window(reference_rows):
    N, steps, nq = 6, 20, 2
    ref = np.arange(reference_rows, dtype=float)[:, None] * np.ones((1, 2 * nq))  # row i holds i
    ctrl = _RecordingController(2 * nq, N)
    ch.run_closed_loop(
        sim=_CountingSim(nq),
        controller=ctrl,
        prior_inverse_dynamics=lambda q, qd, u: u,
        reference=ref,
        q0=np.zeros(nq),
        qd0=np.zeros(nq),
        steps=steps,
        writer=None,
    )
    assert len(ctrl.windows) == steps
    for k, (window, state) in enumerate(zip(ctrl.windows, ctrl.states, strict=True)):
        want = np.minimum(np.arange(k, k + N + 1), reference_rows - 1)  # rows past the end repeat the last
        np.testing.assert_array_equal(window[:, 0], want)
        np.testing.assert_array_equal(state[:nq], k)  # feedback(x_k) gets the state measured at t_k
