"""The RTI phase profile: per-call QP time within the phase totals, iterations and solver calls of the step."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gpmpc.ocp.rti import PhaseProfile, RTISolver

from .test_rti import TS, N, make_ocp


def double_integrator() -> ca.Function:
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    return ca.Function("di", [x, u], [ca.vertcat(x[0] + TS * x[1], x[1] + TS * u[0])])


@pytest.mark.parametrize("backend", ["osqp", "hpipm"])
def test_profile_of_each_step_is_consistent(backend):
    s = RTISolver(make_ocp(), {"backend": backend})
    assert isinstance(s.profile, PhaseProfile)
    x = np.array([0.3, 0.0])
    s.reset(x)
    ref = np.tile([1.5, 0.0], (N + 1, 1))  # far step: bounds become active
    active = []
    for _ in range(5):
        t_prep = s.prepare(ref)
        res = s.feedback(x)
        p = s.profile
        assert 0 <= p.prep_qp_ns <= p.prep_ns and abs(p.prep_ns * 1e-6 - t_prep) < 1e-9
        assert p.qp_calls == 1 and 0 < p.qp_ns <= p.feedback_ns and p.qp_data_ns + p.qp_ns <= p.feedback_ns
        assert 0.0 <= p.qp_core_ms <= p.qp_ns * 1e-6
        assert p.qp_iterations == res.qp_iter and abs(p.feedback_ns * 1e-6 - res.t_feedback_ms) < 1e-9
        active.append(s.bounds_active())
        x = res.x_plan[1]
    assert any(active)


def test_presolved_step_makes_no_solver_call():
    s = RTISolver(make_ocp(F=double_integrator(), affine=True), unconstrained_first=True)
    x = np.zeros(2)
    s.reset(x)
    s.prepare(np.tile([0.01, 0.0], (N + 1, 1)))
    res = s.feedback(x)
    assert s.presolve is not None and s.profile.presolved and s.profile.qp_calls == 0 and s.profile.qp_ns == 0
    assert res.qp_iter == 0 and not s.bounds_active()
