"""Analytic forward-dynamics Jacobian (from the RNEA) against AD of the ABA / reduced dynamics and finite differences;
the custom-Jacobian wrapper's derivatives equal it."""

import casadi as ca
import numpy as np
import pytest

from gpmpc.resources import robots_dir
from gpmpc.robots.fd_derivatives import forward_dynamics_jacobian, with_jacobian
from gpmpc.robots.free_floating import FreeFloatingModel
from gpmpc.robots.rigid_body import RigidBodyModel

ROBOTS = robots_dir()


def _models():
    yield "ur10e", RigidBodyModel(ROBOTS / "ur10e.urdf", viscous_friction=np.linspace(0.5, 2.0, 6), sx_prune_tol=1e-9)
    yield "space3", FreeFloatingModel(ROBOTS / "space3.urdf", viscous_friction=np.array([0.2, 0.1, 0.1]))


@pytest.fixture(scope="module", params=["ur10e", "space3"])
def model(request):
    return dict(_models())[request.param]


def _points(nq, seed=0, n=4):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(-2, 2, 2 * nq), rng.uniform(-20, 20, nq)


def test_matches_automatic_differentiation(model):
    fd, nq = model.casadi_forward_dynamics(), model.nq
    jac = forward_dynamics_jacobian(fd, model.casadi_inverse_dynamics())
    x, u = ca.SX.sym("x", 2 * nq), ca.SX.sym("u", nq)
    ad = ca.Function("ad", [x, u], [ca.jacobian(fd(x, u), ca.vertcat(x, u))])
    for xv, uv in _points(nq):
        f, J = (np.asarray(o) for o in jac(xv, uv))
        np.testing.assert_allclose(f, np.asarray(fd(xv, uv)), atol=1e-12)
        np.testing.assert_allclose(J, np.asarray(ad(xv, uv)), rtol=1e-9, atol=1e-9)


def test_matches_finite_differences(model):
    fd, nq = model.casadi_forward_dynamics(), model.nq
    jac = forward_dynamics_jacobian(fd, model.casadi_inverse_dynamics())
    xv, uv = next(_points(nq, seed=3))
    z = np.concatenate([xv, uv])
    J = np.asarray(jac(xv, uv)[1])
    h = 1e-6
    for k in range(z.size):
        dz = np.zeros(z.size)
        dz[k] = h
        zp, zm = z + dz, z - dz
        col = (np.asarray(fd(zp[: 2 * nq], zp[2 * nq :])) - np.asarray(fd(zm[: 2 * nq], zm[2 * nq :]))).ravel() / (
            2 * h
        )
        np.testing.assert_allclose(J[:, k], col, rtol=1e-5, atol=1e-5)


def test_is_cheaper_than_automatic_differentiation():
    model = dict(_models())["ur10e"]
    fd = model.casadi_forward_dynamics()
    x, u = ca.SX.sym("x", 12), ca.SX.sym("u", 6)
    ad = ca.Function("ad", [x, u], [ca.jacobian(fd(x, u), ca.vertcat(x, u))])
    assert forward_dynamics_jacobian(fd, model.casadi_inverse_dynamics()).n_instructions() < 0.5 * ad.n_instructions()


def test_with_jacobian_differentiates_through_the_given_jacobian(model):
    fd, nq = model.casadi_forward_dynamics(), model.nq
    jac = forward_dynamics_jacobian(fd, model.casadi_inverse_dynamics())
    qdd = with_jacobian(fd, jac, rows=slice(nq, None), name="qdd")
    assert qdd.is_a("MXFunction")
    x, u = ca.MX.sym("x", 2 * nq), ca.MX.sym("u", nq)
    y = qdd(x, u)
    d = ca.Function("d", [x, u], [y, ca.jacobian(y, ca.vertcat(x, u))])
    for xv, uv in _points(nq, seed=1, n=2):
        yv, Jv = (np.asarray(o) for o in d(xv, uv))
        np.testing.assert_allclose(yv.ravel(), np.asarray(fd(xv, uv)).ravel()[nq:], atol=1e-12)
        np.testing.assert_allclose(Jv, np.asarray(jac(xv, uv)[1])[nq:], atol=1e-12)
