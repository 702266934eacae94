"""Linear MPC (5.5): LQR equivalence, closed-loop tracking, infeasibility handling, config
validation."""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf

from gpmpc.control.base import Controller, StepResult
from gpmpc.control.linear_mpc import LinearMPC
from gpmpc.errors import ConfigError
from gpmpc.ocp.qp import PRIMAL_INFEASIBLE

from . import WEIGHTS, planar_limits, sinusoid_reference

TS, N = 0.01, 24
TIGHT = {"eps_abs": 1e-11, "eps_rel": 1e-11, "polish": True, "max_iter": 50000}


def make(**over) -> LinearMPC:
    kw = dict(limits=planar_limits(), ts=TS, horizon=N, qp=TIGHT, **WEIGHTS)
    kw.update(over)
    return LinearMPC(**kw)


def test_interface():
    c = make()
    assert isinstance(c, Controller)
    assert (c.name, c.nx, c.nu, c.horizon) == ("linear_mpc", 4, 2, N)
    np.testing.assert_array_equal(c.Q, np.diag([100.0, 100.0, 10.0, 10.0]))
    np.testing.assert_array_equal(c.R, np.eye(2))


@pytest.mark.parametrize("seed", range(4))
def test_unconstrained_riccati_mpc_equals_lqr(seed):
    rng = np.random.default_rng(seed)
    c = make()
    r = np.concatenate([rng.uniform(-1, 1, 2), np.zeros(2)])  # constant reference, an equilibrium
    x0 = r + np.concatenate([rng.uniform(-0.03, 0.03, 2), rng.uniform(-0.1, 0.1, 2)])
    ref = np.tile(r, (N + 1, 1))
    c.reset(x0)
    c.prepare(ref)
    res = c.feedback(x0)
    assert isinstance(res, StepResult) and not res.failed
    lim = c.limits
    assert np.all(np.abs(res.u_plan) < 0.9 * lim.qdd_max) and np.all(np.abs(res.x_plan[:, 2:]) < 0.9)  # inactive
    np.testing.assert_allclose(res.u, -c.K @ (x0 - r), atol=1e-7)
    # the whole plan is the LQR closed loop
    x = x0.copy()
    for i in range(N):
        np.testing.assert_allclose(res.u_plan[i], -c.K @ (x - r), atol=1e-6)
        x = c.A @ x + c.B @ res.u_plan[i]


def test_closed_loop_tracking_of_a_sinusoid():
    c = make(qp=None)
    x = np.array([0.0, 0.0, 0.5, -0.35])
    c.reset(x)
    errs = []
    for k in range(300):
        ref = sinusoid_reference(k, N, TS)
        c.prepare(ref)
        res = c.feedback(x)
        assert not res.failed and res.x_plan.shape == (N + 1, 4) and res.u_plan.shape == (N, 2)
        assert np.all(res.u <= c.limits.qdd_max + 1e-4) and np.all(res.u >= c.limits.qdd_min - 1e-4)
        x = c.A @ x + c.B @ res.u
        errs.append(np.abs(x[:2] - ref[1, :2]).max())
    assert max(errs[100:]) < 2e-2  # lag from the input regularisation only (reference amplitude 0.5)


def test_infeasible_qp_reports_failure_and_keeps_shifted_plan():
    c = make(limits=planar_limits(qdd_max=0.01), qp={"max_iter": 4000})
    x0 = np.zeros(4)
    c.reset(x0)
    ref = np.tile([0.2, 0.1, 0.0, 0.0], (N + 1, 1))
    c.prepare(ref)
    first = c.feedback(x0)
    assert not first.failed
    bad = np.array([0.0, 0.0, 5.0, -5.0])  # far outside the velocity limits, tiny accelerations
    c.prepare(ref)
    res = c.feedback(bad)
    assert res.failed and res.status == PRIMAL_INFEASIBLE
    shifted_x = np.vstack([first.x_plan[1:], first.x_plan[-1:]])
    shifted_u = np.vstack([first.u_plan[1:], first.u_plan[-1:]])
    np.testing.assert_array_equal(res.x_plan, shifted_x)
    np.testing.assert_array_equal(res.u_plan, shifted_u)
    np.testing.assert_array_equal(res.u, shifted_u[0])
    # back to a feasible state: the controller recovers
    c.prepare(ref)
    assert not c.feedback(x0).failed


def test_omegaconf_lists_and_explicit_terminal_weight():
    cfg = OmegaConf.create(
        {
            "q_weight": [100.0, 100.0],
            "qd_weight": [10, 10],
            "r_weight": [1.0, 1.0],
            "terminal": [1.0, 2.0, 3.0, 4.0],
            "qp": {"eps_abs": 1e-6},
        }
    )
    c = LinearMPC(
        limits=planar_limits(),
        ts=TS,
        horizon=5,
        q_weight=cfg.q_weight,
        qd_weight=cfg.qd_weight,
        r_weight=cfg.r_weight,
        terminal=cfg.terminal,
        qp=cfg.qp,
    )
    np.testing.assert_array_equal(c.P, np.diag([1.0, 2.0, 3.0, 4.0]))
    assert c.K is None


@pytest.mark.parametrize(
    "over, field",
    [
        ({"q_weight": [1.0]}, "q_weight"),
        ({"qd_weight": [1.0, 2.0, 3.0]}, "qd_weight"),
        ({"q_weight": [1.0, -1.0]}, "q_weight"),
        ({"r_weight": [0.0, 1.0]}, "r_weight"),
        ({"r_weight": 1.0}, "r_weight"),
        ({"horizon": 0}, "horizon"),
        ({"horizon": 2.5}, "horizon"),
        ({"ts": 0.0}, "ts"),
        ({"terminal": "lqr"}, "terminal"),
        ({"terminal": [1.0, 2.0]}, "terminal"),
        ({"limits": None}, "limits"),
        ({"qp": {"eps_abz": 1.0}}, "qp.eps_abz"),
    ],
)
def test_bad_config_names_the_field(over, field):
    with pytest.raises(ConfigError) as exc:
        make(**over)
    assert exc.value.field == field


def test_field_prefix_is_prepended():
    with pytest.raises(ConfigError) as exc:
        make(q_weight=[1.0, 2.0, 3.0], field_prefix="controller.mpc")
    assert exc.value.field == "controller.mpc.q_weight"


def test_hydra_instantiate_with_limits_keyword():
    """hydra.utils.instantiate turns the JointLimits kwarg into a DictConfig: it must still work."""
    from hydra.utils import instantiate

    cfg = OmegaConf.create(
        {
            "_target_": "gpmpc.control.linear_mpc.LinearMPC",
            "ts": TS,
            "horizon": 5,
            "q_weight": [100.0, 100.0],
            "qd_weight": [10.0, 10.0],
            "r_weight": [1.0, 1.0],
            "terminal": "riccati",
            "qp": {"polish": False},
        }
    )
    c = instantiate(cfg, limits=planar_limits())
    assert isinstance(c, LinearMPC)
    np.testing.assert_array_equal(c.limits.qd_max, [1.0, 1.0])
    with pytest.raises(ConfigError) as exc:
        make(limits={"q_min": [-1.0, -1.0]})
    assert exc.value.field == "limits"
