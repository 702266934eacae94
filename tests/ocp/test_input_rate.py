"""Input-rate augmentation (§5.1.2): zero weight changes nothing, a positive weight smooths the input."""

import numpy as np
import pytest

from gpmpc.control.linear_mpc import LinearMPC
from gpmpc.errors import ConfigError
from gpmpc.ocp.input_rate import InputRateState, augment_input_rate
from gpmpc.robots.limits import JointLimits

LIM = JointLimits.symmetric([3.0, 3.0], [1.0, 1.0], [8.0, 8.0])
KW = dict(limits=LIM, ts=0.01, horizon=10, q_weight=[100.0, 100.0], qd_weight=[10.0, 10.0], r_weight=[1.0, 1.0])


def _run(ctrl, steps=30):
    rng = np.random.default_rng(0)
    x = np.array([0.3, -0.2, 0.0, 0.0])
    ctrl.reset(x)
    us = []
    for k in range(steps):
        ref = np.zeros((11, 4))
        ref[:, 0] = 0.5 * np.sin(0.3 * (k + np.arange(11)))
        ctrl.prepare(ref)
        res = ctrl.feedback(x + 1e-3 * rng.standard_normal(4))
        assert not res.failed and res.x_plan.shape == (11, 4)
        us.append(res.u)
        x = res.x_plan[1]
    return np.array(us)


def test_zero_jerk_weight_reproduces_the_plain_controller():
    tight = {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 100000, "polish": True}
    plain = _run(LinearMPC(**KW, qp=tight))
    aug = _run(LinearMPC(**KW, qp=tight, jerk_weight=[0.0, 0.0]))
    np.testing.assert_allclose(aug, plain, atol=1e-6)


def test_jerk_weight_reduces_the_input_rate():
    plain = _run(LinearMPC(**KW))
    smooth = _run(LinearMPC(**KW, jerk_weight=[1e-3, 1e-3]))
    assert np.abs(np.diff(smooth, axis=0)).sum() < 0.8 * np.abs(np.diff(plain, axis=0)).sum()


def test_augmented_ocp_structure():
    ctrl = LinearMPC(**KW, jerk_weight=[1e-3, 2e-3])
    ocp = ctrl.solver.ocp
    assert ocp.nx == 6 and ocp.nu == 2 and ctrl.nx == 4
    x, u = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]), np.array([1.0, -1.0])
    xn = np.asarray(ocp.F(x, u)).ravel()
    np.testing.assert_allclose(xn[4:], u)  # u_prev of the next stage is this stage's input
    y = np.asarray(ocp.residual(x, u)).ravel()
    np.testing.assert_allclose(y, (u - x[4:]) / 0.01)
    np.testing.assert_allclose(np.diag(ocp.W), [1e-3, 2e-3])
    assert np.all(ocp.Q[4:, :] == 0) and np.all(ocp.P[:, 4:] == 0)


def test_bad_jerk_weight_names_the_field():
    with pytest.raises(ConfigError, match="jerk_weight"):
        LinearMPC(**KW, jerk_weight=[1.0])
    with pytest.raises(ConfigError, match="jerk_weight"):
        augment_input_rate(LinearMPC(**KW).solver.ocp, [-1.0, 0.0], 0.01)


def test_state_mapping():
    st = InputRateState(4, 2)
    st.u_prev = np.array([1.0, 2.0])
    np.testing.assert_allclose(st.augment(np.arange(4.0)), [0, 1, 2, 3, 1, 2])
    assert st.augment_reference(np.ones((3, 4))).shape == (3, 6)
    st.reset()
    assert np.all(st.u_prev == 0)
