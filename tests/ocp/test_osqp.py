"""OSQP adapter: solutions, status mapping, settings validation, updates and warm starts."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from gpmpc.errors import ConfigError
from gpmpc.ocp.qp import PRIMAL_INFEASIBLE, SOLVED, QPResult, make_qp_backend
from gpmpc.ocp.qp.osqp_ import DEFAULT_OSQP_SETTINGS, OSQPBackend, osqp_settings

TIGHT = {"eps_abs": 1e-10, "eps_rel": 1e-10, "polish": True, "max_iter": 20000}


def _box_qp(center: np.ndarray, lo: float, hi: float):
    """min 0.5||z - c||^2 s.t. lo <= z <= hi: solution clip(c, lo, hi)."""
    n = center.size
    return (sp.identity(n, format="csc"), -center, sp.identity(n, format="csc"), np.full(n, lo), np.full(n, hi))


def test_box_qp_solution_equals_projection():
    rng = np.random.default_rng(0)
    c = rng.normal(scale=2.0, size=7)
    qp = OSQPBackend(TIGHT)
    qp.setup(*_box_qp(c, -1.0, 1.0))
    res = qp.solve()
    assert isinstance(res, QPResult)
    assert res.status == SOLVED and res.solved
    np.testing.assert_allclose(res.x, np.clip(c, -1.0, 1.0), atol=1e-8)
    assert res.iterations > 0 and res.wall_ms >= 0 and res.solve_ms >= 0
    assert np.isfinite(res.obj)


def test_infeasible_status_is_reported_not_raised():
    qp = make_qp_backend("osqp", {"max_iter": 4000})
    A = sp.csc_matrix(np.array([[1.0], [1.0]]))
    qp.setup(sp.identity(1, format="csc"), np.zeros(1), A, np.array([1.0, -np.inf]), np.array([np.inf, -1.0]))
    res = qp.solve()
    assert res.status == PRIMAL_INFEASIBLE
    assert not res.solved and np.isnan(res.obj)


def test_update_and_warm_start():
    rng = np.random.default_rng(1)
    c = rng.normal(size=5)
    qp = OSQPBackend(TIGHT)
    qp.setup(*_box_qp(c, -0.5, 0.5))
    qp.solve()
    c2 = c + 0.3
    qp.update(q=-c2, l=np.full(5, -0.2), u=np.full(5, np.inf))
    res = qp.solve()
    np.testing.assert_allclose(res.x, np.maximum(c2, -0.2), atol=1e-8)
    # matrix data update: scale the constraint rows by 2 -> bounds on 2 z
    qp.update(Ax=np.full(5, 2.0), l=np.full(5, -0.2), u=np.full(5, 0.2))
    res = qp.solve()
    np.testing.assert_allclose(res.x, np.clip(c2, -0.1, 0.1), atol=1e-8)
    # warm start at the solution: converges at the first termination check
    qp.warm_start(x=res.x, y=res.y)
    assert qp.solve().iterations <= res.iterations


def test_settings_validation_and_aliases():
    s = osqp_settings({"polish": True, "warm_start": False, "eps_abs": 1e-3})
    assert s["polishing"] is True and s["warm_starting"] is False and s["eps_abs"] == 1e-3
    assert "polish" not in s and s["max_iter"] == DEFAULT_OSQP_SETTINGS["max_iter"]
    with pytest.raises(ConfigError) as exc:
        OSQPBackend({"eps_abz": 1e-3})
    assert exc.value.field == "qp.eps_abz"
    with pytest.raises(ConfigError) as exc:
        make_qp_backend("gurobi")
    assert exc.value.field == "qp.backend"


@pytest.mark.parametrize(
    "key, value",
    [("max_iter", 0), ("eps_abs", -1.0), ("rho", -1.0), ("rho", 0.0), ("alpha", 2.0), ("sigma", "a"), ("scaling", -1)],
)
def test_values_osqp_refuses_name_the_setting(key, value):
    with pytest.raises(ConfigError) as err:
        osqp_settings({key: value})
    assert err.value.field == f"qp.{key}"


def test_both_tolerances_zero_is_refused_and_the_defaults_pass():
    with pytest.raises(ConfigError) as err:
        osqp_settings({"eps_abs": 0.0, "eps_rel": 0.0})
    assert "eps_abs" in err.value.field
    assert osqp_settings(None) == DEFAULT_OSQP_SETTINGS
    assert osqp_settings({"eps_abs": 0.0, "max_iter": 1, "alpha": 1.6})["alpha"] == 1.6
