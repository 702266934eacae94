"""Planar arm model (Appendix C) against finite differences, identities and Pinocchio."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.errors import ConfigError
from gpmpc.robots.planar2 import Planar2Model, Planar2Params, WorkspaceError

TRUE = Planar2Params((1.0, 1.0), (5.0, 5.0), (6.25e-3, 6.25e-3), (1.5, 1.5))
PRIOR = Planar2Params((1.0, 1.0), (4.0, 6.25), (5.0e-3, 7.813e-3))
angle = st.floats(-3.0, 3.0)
rate = st.floats(-2.0, 2.0)


@settings(max_examples=200, deadline=None)
@given(st.floats(0.05, 1.95), st.floats(-np.pi, np.pi), st.sampled_from([1, -1]))
def test_fk_of_ik_is_identity_on_workspace(radius, phi, elbow):
    m = Planar2Model(TRUE)
    r = radius * np.array([np.cos(phi), np.sin(phi)])
    q = m.inverse_kinematics(r, elbow=elbow)
    np.testing.assert_allclose(m.forward_kinematics(q), r, atol=1e-9)
    assert elbow * q[1] >= -1e-12


def test_ik_outside_workspace_names_point():
    with pytest.raises(WorkspaceError, match="unreachable"):
        Planar2Model(TRUE).inverse_kinematics(np.array([2.5, 0.0]))


@settings(max_examples=50, deadline=None)
@given(angle, angle)
def test_jacobian_matches_finite_differences(q1, q2):
    m = Planar2Model(TRUE)
    q, h = np.array([q1, q2]), 1e-6
    fd = np.column_stack(
        [(m.forward_kinematics(q + h * e) - m.forward_kinematics(q - h * e)) / (2 * h) for e in np.eye(2)]
    )
    np.testing.assert_allclose(m.jacobian(q), fd, atol=1e-8)


@settings(max_examples=50, deadline=None)
@given(angle, angle, rate, rate, st.floats(-10, 10), st.floats(-10, 10))
def test_forward_dynamics_inverts_inverse_dynamics(q1, q2, v1, v2, a1, a2):
    m = Planar2Model(TRUE)
    q, qd, qdd = np.array([q1, q2]), np.array([v1, v2]), np.array([a1, a2])
    np.testing.assert_allclose(m.forward_dynamics(q, qd, m.inverse_dynamics(q, qd, qdd)), qdd, atol=1e-8)


def test_mass_matrix_is_symmetric_positive_definite():
    m = Planar2Model(PRIOR)
    for q2 in np.linspace(-np.pi, np.pi, 13):
        M = m.mass_matrix(np.array([0.3, q2]))
        np.testing.assert_allclose(M, M.T)
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_gravity_is_gradient_of_potential():
    m = Planar2Model(Planar2Params((1.0, 1.0), (5.0, 5.0), (6.25e-3, 6.25e-3)))
    q, h = np.array([0.4, -0.9]), 1e-6
    grad = [(m.energy(q + h * e, np.zeros(2)) - m.energy(q - h * e, np.zeros(2))) / (2 * h) for e in np.eye(2)]
    np.testing.assert_allclose(m.bias(q, np.zeros(2)), grad, atol=1e-6)


def _urdf(p: Planar2Params) -> str:
    """The same arm as a URDF: revolute z joints, links along x, centre of mass at l/2."""
    links, joints, parent = ['<link name="base"/>'], [], "base"
    for i in range(2):
        l, m, izz = p.link_length[i], p.mass[i], p.inertia[i]
        links.append(
            f'<link name="link{i}"><inertial><origin xyz="{l / 2} 0 0"/><mass value="{m}"/>'
            f'<inertia ixx="1e-3" iyy="1e-3" izz="{izz}" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        )
        x = 0.0 if i == 0 else p.link_length[i - 1]
        joints.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="link{i}"/>'
            f'<origin xyz="{x} 0 0"/><axis xyz="0 0 1"/>'
            f'<limit lower="-10" upper="10" effort="1e3" velocity="1e3"/></joint>'
        )
        parent = f"link{i}"
    return '<robot name="planar2">' + "".join(links + joints) + "</robot>"


@pytest.mark.parametrize("params", [TRUE, PRIOR])
def test_inverse_dynamics_matches_pinocchio_rnea(params):
    model = pin.buildModelFromXML(_urdf(params))
    model.gravity.linear = np.array([0.0, -params.gravity, 0.0])
    data = model.createData()
    ours = Planar2Model(Planar2Params(params.link_length, params.mass, params.inertia, (0.0, 0.0), params.gravity))
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, qd, qdd = rng.uniform(-3, 3, 2), rng.uniform(-2, 2, 2), rng.uniform(-8, 8, 2)
        np.testing.assert_allclose(ours.inverse_dynamics(q, qd, qdd), pin.rnea(model, data, q, qd, qdd), atol=1e-9)
        np.testing.assert_allclose(ours.mass_matrix(q), pin.crba(model, data, q), atol=1e-9)


def test_casadi_forward_dynamics_equals_numpy():
    m = Planar2Model(TRUE)
    f = m.casadi_forward_dynamics()
    rng = np.random.default_rng(1)
    for _ in range(10):
        x, tau = rng.uniform(-2, 2, 4), rng.uniform(-50, 50, 2)
        xdot = np.asarray(f(x, tau)).ravel()
        np.testing.assert_allclose(xdot[:2], x[2:])
        np.testing.assert_allclose(xdot[2:], m.forward_dynamics(x[:2], x[2:], tau), atol=1e-10)
    assert isinstance(f, ca.Function)


def test_bad_parameters_name_the_field():
    with pytest.raises(ConfigError, match="robot.true_model.mass"):
        Planar2Params.from_config({"link_length": [1, 1], "mass": [5, -1], "inertia": [0, 0]}, "robot.true_model")
    with pytest.raises(ConfigError, match="link_length"):
        Planar2Params.from_config({"link_length": [1], "mass": [5, 5], "inertia": [0, 0]}, "robot.true_model")
