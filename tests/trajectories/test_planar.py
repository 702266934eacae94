"""Reference curves (eqs. 6.1, 6.2) and their joint-space images (C.2, C.3)."""

import numpy as np
import pytest

from gpmpc.errors import ConfigError
from gpmpc.robots.planar2 import Planar2Model, Planar2Params
from gpmpc.trajectories.planar import Lissajous, TrefoilKnot, curve_from_config, joint_reference

MODEL = Planar2Model(Planar2Params((1.0, 1.0), (4.0, 6.25), (5e-3, 7.813e-3)))
CURVES = [TrefoilKnot(0.14, 0.1, (0.9, 1.1)), Lissajous(0.4, 0.2, 1.0, np.pi / 2, 1.5, (0.9, 1.2))]


@pytest.mark.parametrize("curve", CURVES)
def test_velocity_is_derivative_of_position(curve):
    t, h = np.linspace(0, 15, 301), 1e-6
    fd = (curve.position(t + h) - curve.position(t - h)) / (2 * h)
    np.testing.assert_allclose(curve.velocity(t), fd, atol=1e-7)


@pytest.mark.parametrize("curve", CURVES)
def test_joint_reference_reproduces_the_task_space_curve(curve):
    t = np.arange(0, 15, 0.01)
    rx = joint_reference(curve, MODEL, t)
    np.testing.assert_allclose(MODEL.forward_kinematics(rx[:, :2]), curve.position(t), atol=1e-9)
    ee_vel = np.einsum("tij,tj->ti", MODEL.jacobian(rx[:, :2]), rx[:, 2:])
    np.testing.assert_allclose(ee_vel, curve.velocity(t), atol=1e-9)


def test_trefoil_starts_where_eq_6_1_says():
    np.testing.assert_allclose(CURVES[0].position(np.array([0.0])), [[0.9, 1.1 - 0.14]])


def test_unknown_curve_is_a_config_error():
    with pytest.raises(ConfigError, match="trajectory.name"):
        curve_from_config({"name": "spiral"})
