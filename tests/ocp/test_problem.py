"""OCP validation: every bad field raises ConfigError naming it."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gpmpc.errors import ConfigError
from gpmpc.ocp.problem import OCP


def _F(nx: int = 2, nu: int = 1) -> ca.Function:
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    return ca.Function("F", [x, u], [x + ca.vertcat(u, ca.SX.zeros(nx - nu))])


def _kwargs(**over):
    kw = dict(
        N=5,
        nx=2,
        nu=1,
        F=_F(),
        Q=np.eye(2),
        R=np.eye(1),
        P=np.eye(2),
        x_min=[-1, -1],
        x_max=[1, 1],
        u_min=[-1],
        u_max=[1],
    )
    kw.update(over)
    return kw


def test_valid_problem_normalises_weights():
    ocp = OCP(**_kwargs(Q=[1.0, 2.0], x_min=[-np.inf, -1.0]))
    np.testing.assert_array_equal(ocp.Q, np.diag([1.0, 2.0]))
    assert ocp.x_min[0] == -np.inf and ocp.N == 5 and not ocp.affine


@pytest.mark.parametrize(
    "over, field",
    [
        ({"N": 0}, "ocp.N"),
        ({"N": 2.5}, "ocp.N"),
        ({"nx": 3}, "ocp.F"),
        ({"F": "not a function"}, "ocp.F"),
        ({"Q": -np.eye(2)}, "ocp.Q"),
        ({"Q": np.array([[1.0, 2.0], [0.0, 1.0]])}, "ocp.Q"),
        ({"R": np.zeros((1, 1))}, "ocp.R"),
        ({"P": np.eye(3)}, "ocp.P"),
        ({"x_min": [2.0, -1.0]}, "ocp.x_min"),
        ({"u_max": [1.0, 2.0]}, "ocp.u_max"),
        ({"x_max": [np.nan, 1.0]}, "ocp.x_max"),
        ({"margin_fn": 3.0}, "ocp.margin_fn"),
    ],
)
def test_bad_fields_raise_config_error(over, field):
    with pytest.raises(ConfigError) as exc:
        OCP(**_kwargs(**over))
    assert exc.value.field == field


def test_casadi_margin_function_shape_checked():
    X, U = ca.SX.sym("X", 2, 5), ca.SX.sym("U", 1, 5)  # wrong: needs N+1 = 6 columns
    bad = ca.Function("m", [X, U], [X])
    with pytest.raises(ConfigError) as exc:
        OCP(**_kwargs(margin_fn=bad))
    assert exc.value.field == "ocp.margin_fn"


def test_stagewise_margins_shapes_checked():
    from gpmpc.ocp.problem import StagewiseMargins

    X, U = ca.SX.sym("X", 2, 6), ca.SX.sym("U", 1, 5)
    whole = ca.Function("m", [X, U], [0 * X])
    x, u, T = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("T", 3, 5)
    stage = ca.Function("s", [x, u], [ca.vertcat(x, u)])
    good = StagewiseMargins(stage, ca.Function("r", [T], [ca.SX.zeros(2, 6) + T[0, 0]]))
    assert OCP(**_kwargs(margin_fn=whole, margin_stages=good)).margin_stages is good
    bad = StagewiseMargins(stage, ca.Function("r", [T], [ca.SX.zeros(2, 5) + T[0, 0]]))  # needs N+1 columns
    with pytest.raises(ConfigError) as exc:
        OCP(**_kwargs(margin_fn=whole, margin_stages=bad))
    assert exc.value.field == "ocp.margin_stages"
    with pytest.raises(ConfigError, match="casadi margin_fn"):
        OCP(**_kwargs(margin_fn=None, margin_stages=good))
