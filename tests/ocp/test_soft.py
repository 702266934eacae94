"""Soft state bounds (eqs. 5.16-5.17): inactive when feasible, keep the QP feasible from an infeasible start,
agree with IPOPT, shift with the plan."""

from __future__ import annotations

import numpy as np
import pytest

from gpmpc.errors import ConfigError
from gpmpc.ocp.qp import SOLVED
from gpmpc.ocp.rti import RTISolver
from tests.ocp.test_rti import REF, X0, make_ocp
from tests.ocp.test_rti import TIGHT as _TIGHT

SOFT = {"slack_l1": 300.0, "slack_l2": 10.0}  # exact penalty: l1 above every bound multiplier
# ADMM needs many iterations on the slack-augmented QP at 1e-12; 1e-9 is plenty for these comparisons
TIGHT = {**_TIGHT, "eps_abs": 1e-9, "eps_rel": 1e-9}
NARROW = {"x_min": [-np.inf, -0.1], "x_max": [np.inf, 0.1]}
HP = {"backend": "hpipm", "inf": 1e4}


@pytest.mark.parametrize("qp", [TIGHT, HP])
def test_inactive_when_feasible(qp):
    hard, soft = RTISolver(make_ocp(), qp), RTISolver(make_ocp(**SOFT), qp)
    for s in (hard, soft):
        s.reset(X0)
        out = s.solve_sqp(X0, REF, max_iter=50, tol=1e-7)
        assert out.converged
    np.testing.assert_allclose(soft.solution[1], hard.solution[1], atol=1e-5)
    np.testing.assert_allclose(soft.solution[0], hard.solution[0], atol=1e-6)
    assert np.abs(soft._z[soft._nX + soft._nU :]).max() < 1e-6  # slacks stay zero
    assert np.abs(hard.solution[0][1:, 1]).max() == pytest.approx(0.8, abs=1e-6)  # the qd bound is active


@pytest.mark.parametrize("qp", [TIGHT, HP])
def test_feasible_from_infeasible_start_and_matches_ipopt(qp):
    x0 = np.array([0.0, 0.8])  # |omega_1| <= 0.1 unreachable in one step with |u| <= 1.5
    hard = RTISolver(make_ocp(**NARROW), qp)
    hard.reset(x0)
    hard.prepare(REF)
    assert hard.feedback(x0).failed
    soft = RTISolver(make_ocp(**NARROW, **SOFT), qp)
    soft.reset(x0)
    soft.prepare(REF)
    r = soft.feedback(x0)
    assert not r.failed and r.status == SOLVED
    slack = soft._z[soft._nX + soft._nU :].reshape(-1, 2)
    assert slack[0, 1] > 0.1 and np.all(slack >= -1e-8)
    out = soft.solve_sqp(x0, REF, max_iter=50, tol=1e-7)
    assert out.converged
    ip = soft.solve_ipopt(x0, REF)
    assert not ip.failed
    np.testing.assert_allclose(soft.solution[1], ip.u_plan, atol=1e-5)
    np.testing.assert_allclose(soft.solution[0], ip.x_plan, atol=1e-5)


@pytest.mark.parametrize("qp", [TIGHT, HP])
def test_rti_steps_shift_slacks(qp):
    s = RTISolver(make_ocp(**NARROW, **SOFT), qp)
    x = np.array([0.0, 0.8])
    s.reset(x)
    for _ in range(30):
        s.prepare(REF)
        r = s.feedback(x)
        assert not r.failed
        x = r.x_plan[1]
    assert abs(x[1]) <= 0.1 + 1e-6  # back inside the bound, slacks released
    assert np.abs(s._z[s._nX + s._nU :]).max() < 1e-6


def test_soft_config_errors():
    with pytest.raises(ConfigError, match="slack_l1"):
        make_ocp(slack_l1=[-1.0, 1.0])
    with pytest.raises(ConfigError, match="slack"):
        make_ocp(slack_l1=0.0, slack_l2=0.0)


@pytest.mark.parametrize("backend", ["hpipm", "hpipm_casadi", "riccati"])
def test_hpipm_equals_osqp_with_soft_state_bounds(backend):
    x0 = np.array([0.0, 0.8])  # slacks of stages 1..N active, incl. the terminal ones (HPIPM: sigma states)
    out = []
    for qp in (TIGHT, {**HP, "backend": backend}):
        s = RTISolver(make_ocp(**NARROW, **SOFT), qp)
        s.reset(x0)
        s.prepare(REF)
        r = s.feedback(x0)
        assert not r.failed
        out.append((r.u_plan, s._z[s._nX + s._nU :]))
    np.testing.assert_allclose(out[1][0], out[0][0], atol=1e-6)
    np.testing.assert_allclose(out[1][1], out[0][1], atol=1e-6)
    assert out[0][1].reshape(-1, 2)[:, 1].max() > 0.1
