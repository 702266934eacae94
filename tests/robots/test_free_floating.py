"""Free-floating reduced dynamics (§5.3.1): M* (5.40), C* qd (5.41), base twist (5.42), base pose (5.43-5.44)."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.errors import ArtifactError, ConfigError, MissingInputError
from gpmpc.geometry.rotations import quat_exp, quat_product, quat_to_rotation_matrix
from gpmpc.resources import robots_dir
from gpmpc.robots.free_floating import FreeFloatingModel, integrate_base_pose, ldl_solve_sx

URDF = robots_dir() / "space3.urdf"
FV = np.array([0.2, 0.1, 0.1])
_MODEL = FreeFloatingModel(URDF)  # for the hypothesis test (no function-scoped fixtures there)


@pytest.fixture(scope="module")
def model():
    return FreeFloatingModel(URDF, viscous_friction=FV)


@pytest.fixture(scope="module")
def fns(model):
    return {
        "fd": model.casadi_forward_dynamics(),
        "id": model.casadi_inverse_dynamics(),
        "vb": model.casadi_base_twist(),
        "M": model.casadi_mass_matrix(),
    }


def states(n=6, seed=0):
    rng = np.random.default_rng(seed)
    return [
        (rng.uniform(-np.pi, np.pi, 3), rng.uniform(-1.5, 1.5, 3), rng.uniform(-4, 4, 3), rng.uniform(-10, 10, 3))
        for _ in range(n)
    ]


def random_base(rng):
    quat_xyzw = rng.normal(size=4)
    return np.r_[rng.normal(size=3), quat_xyzw / np.linalg.norm(quat_xyzw)]


# ---- reference: thesis eqs. 5.27-5.37 and 5.40-5.41 by CasADi AD (independent of the CRBA/RNEA path) --------------
def thesis_reduced_sx(model):
    """(q, qd) SX symbols, M* (5.40) from eqs. 5.27-5.37, C* qd from eq. 5.41 (M_m in its first two terms)."""
    n, arm = model.nq, model.arm
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    poses = arm._world_poses_sx(q)  # joint frames in the base frame (base frame = base COM)
    base = model.model.inertias[1]
    links = [arm.model.inertias[i + 1] for i in range(n)]
    r = [po + ca.mtimes(Ro, ca.DM(li.lever)) for (Ro, po), li in zip(poses, links, strict=True)]  # link COMs
    Ib = [ca.mtimes([Ro, ca.DM(li.inertia), Ro.T]) for (Ro, _), li in zip(poses, links, strict=True)]  # (5.32)
    k = [ca.mtimes(Ro, ca.DM(a)) for (Ro, _), a in zip(poses, arm._axes, strict=True)]  # (5.26)
    p = [po for _, po in poses]
    m = float(base.mass) + sum(float(li.mass) for li in links)
    rc = sum((float(li.mass) * ri for li, ri in zip(links, r, strict=True)), ca.SX.zeros(3)) / m  # (5.27)
    Mw = ca.DM(base.inertia)
    Mvm, Mwm, Mm = ca.SX(3, n), ca.SX(3, n), ca.SX(n, n)
    for i, li in enumerate(links):
        mi = float(li.mass)
        Rx = ca.skew(r[i])
        JT = ca.horzcat(*[ca.cross(k[j], r[i] - p[j]) if j <= i else ca.SX.zeros(3) for j in range(n)])  # (5.35)
        JR = ca.horzcat(*[k[j] if j <= i else ca.SX.zeros(3) for j in range(n)])  # (5.36)
        Mw = Mw + Ib[i] - mi * ca.mtimes(Rx, Rx)  # (5.31)
        Mvm = Mvm + mi * JT  # (5.34)
        Mwm = Mwm + ca.mtimes(Ib[i], JR) + mi * ca.mtimes(Rx, JT)
        Mm = Mm + ca.mtimes([JR.T, Ib[i], JR]) + mi * ca.mtimes(JT.T, JT)  # (5.37)
    Ms = ca.blockcat([[m * ca.DM.eye(3), -m * ca.skew(rc)], [-m * ca.skew(rc).T, Mw]])  # (5.29)-(5.30)
    Msm = ca.vertcat(Mvm, Mwm)  # (5.33)
    N = ca.mtimes(Msm.T, ca.solve(Ms, Msm))
    Mstar = Mm - N  # (5.40)
    cstar = (
        ca.jacobian(ca.mtimes(Mm, qd), q)
        - 0.5 * ca.jacobian(ca.mtimes(qd.T, Mm), q).T  # (5.41)
        + 0.5 * ca.jacobian(ca.mtimes(qd.T, N), q).T
        - ca.jacobian(ca.mtimes(N, qd), q)
    )
    return ca.Function("thesis", [q, qd], [Mstar, ca.mtimes(cstar, qd), -ca.solve(Ms, ca.mtimes(Msm, qd))])


@pytest.fixture(scope="module")
def thesis(model):
    return thesis_reduced_sx(model)


def test_mass_matrix_is_schur_complement_of_free_flyer_crba(model, fns):
    ff = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
    data, rng = ff.createData(), np.random.default_rng(1)
    for q, *_ in states():
        M = pin.crba(ff, data, np.r_[random_base(rng), q])  # base pose must not matter (LOCAL base velocity)
        M = np.triu(M) + np.triu(M, 1).T
        schur = M[6:, 6:] - M[6:, :6] @ np.linalg.solve(M[:6, :6], M[:6, 6:])
        np.testing.assert_allclose(model.mass_matrix(q), schur, atol=1e-9)
        np.testing.assert_allclose(np.array(fns["M"](q)), schur, atol=1e-9)


def test_numpy_and_casadi_dynamics_agree_and_invert(model, fns):
    for q, qd, qdd, tau in states():
        tau_np = model.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(np.array(fns["id"](q, qd, qdd)).ravel(), tau_np, atol=1e-9)
        qdd_np = model.forward_dynamics(q, qd, tau)  # floating-base ABA
        xdot = np.array(fns["fd"](np.r_[q, qd], tau)).ravel()  # Schur + LDL^T
        np.testing.assert_allclose(xdot, np.r_[qd, qdd_np], atol=1e-9)
        np.testing.assert_allclose(model.forward_dynamics(q, qd, tau_np), qdd, atol=1e-9)
        np.testing.assert_allclose(model.inverse_dynamics(q, qd, qdd_np), tau, atol=1e-9)
        np.testing.assert_allclose(model.bias(q, qd), model.inverse_dynamics(q, qd, np.zeros(3)), atol=1e-12)


def test_friction_enters_as_viscous_torque(model):
    prior = FreeFloatingModel(URDF)
    q, qd, qdd, _ = states(1, seed=5)[0]
    np.testing.assert_allclose(
        model.inverse_dynamics(q, qd, qdd) - prior.inverse_dynamics(q, qd, qdd), FV * qd, atol=1e-12
    )
    assert model.gravity == prior.gravity == 0.0


def test_efficient_coriolis_equals_eq_5_41(model, fns, thesis):
    for q, qd, *_ in states(8, seed=2):
        Mstar, cqd, vb = (np.array(a) for a in thesis(q, qd))
        np.testing.assert_allclose(model.mass_matrix(q), Mstar, atol=1e-9)
        np.testing.assert_allclose(model.bias(q, qd) - FV * qd, cqd.ravel(), atol=1e-8)
        np.testing.assert_allclose(model.base_twist(q, qd), vb.ravel(), atol=1e-9)
        assert np.abs(cqd).max() > 1e-3  # the check is not vacuous


def test_base_twist_gives_zero_momentum(model, fns):
    ff, n = model.model, model.nq
    data = ff.createData()
    for q, qd, *_ in states():
        vb = model.base_twist(q, qd)
        np.testing.assert_allclose(np.array(fns["vb"](q, qd)).ravel(), vb, atol=1e-9)
        M = model.full_mass_matrix(q)
        np.testing.assert_allclose(vb, -np.linalg.solve(M[:6, :6], M[:6, 6:] @ qd), atol=1e-12)
        nu = np.r_[vb, qd]
        np.testing.assert_allclose((M @ nu)[:6], 0.0, atol=1e-9)  # base rows = momentum in the base frame (5.38)
        qf = np.r_[0, 0, 0, 0, 0, 0, 1.0, q]
        pin.forwardKinematics(ff, data, qf, nu)
        lin = np.zeros(3)
        for i in range(1, ff.njoints):  # sum m_i v_ci in base axes (base frame = inertial at this instant)
            vi, Ii = data.v[i], ff.inertias[i]
            lin += Ii.mass * data.oMi[i].rotation @ (vi.linear + np.cross(vi.angular, Ii.lever))
        np.testing.assert_allclose(lin, 0.0, atol=1e-9)
        hg = pin.computeCentroidalMomentum(ff, data, qf, nu)
        np.testing.assert_allclose(hg.vector, 0.0, atol=1e-9)
        assert np.linalg.norm(vb) > 1e-3 and n == 3


def test_reduced_kinetic_energy_equals_full(model):
    for q, qd, *_ in states():
        nu = np.r_[model.base_twist(q, qd), qd]
        assert qd @ model.mass_matrix(q) @ qd == pytest.approx(nu @ model.full_mass_matrix(q) @ nu, rel=1e-10)


def test_base_twist_follows_full_floating_base_dynamics(model, fns):
    """Zero momentum is invariant: the full ABA's base acceleration is d/dt of the (5.42) twist."""
    q, qd = ca.SX.sym("q", 3), ca.SX.sym("qd", 3)
    qdd = ca.SX.sym("qdd", 3)
    vb = fns["vb"](q, qd)
    dvb = ca.Function("dvb", [q, qd, qdd], [ca.jtimes(vb, ca.vertcat(q, qd), ca.vertcat(qd, qdd))])
    data = model.model.createData()
    for q0, qd0, _, tau in states(4, seed=3):
        nu = np.r_[model.base_twist(q0, qd0), qd0]
        a = pin.aba(model.model, data, np.r_[0, 0, 0, 0, 0, 0, 1.0, q0], nu, np.r_[np.zeros(6), tau - FV * qd0])
        np.testing.assert_allclose(np.array(dvb(q0, qd0, a[6:])).ravel(), a[:6], atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-np.pi, np.pi), min_size=3, max_size=3))
def test_reduced_mass_matrix_is_spd(q):
    model = _MODEL
    M = model.mass_matrix(np.array(q))
    np.testing.assert_allclose(M, M.T, atol=1e-14)
    assert np.linalg.eigvalsh(M).min() > 1e-4
    # the free base makes the arm lighter: M* <= M_m (PSD difference M_sm^T M_s^-1 M_sm)
    assert np.linalg.eigvalsh(model.full_mass_matrix(np.array(q))[6:, 6:] - M).min() > -1e-12


def test_ldl_solve_matches_numpy():
    rng = np.random.default_rng(4)
    A0 = rng.normal(size=(5, 5))
    A = A0 @ A0.T + 5 * np.eye(5)
    B = rng.normal(size=(5, 2))
    As, Bs = ca.SX.sym("A", 5, 5), ca.SX.sym("B", 5, 2)
    f = ca.Function("f", [As, Bs], [ldl_solve_sx(As, Bs)])
    np.testing.assert_allclose(np.array(f(A, B)), np.linalg.solve(A, B), atol=1e-12)


def test_integrate_base_pose_euler_and_exp():
    rng = np.random.default_rng(6)
    p, quat = rng.normal(size=3), quat_exp(rng.normal(size=3))
    v, w, T, steps = rng.normal(size=3), rng.normal(size=3), 0.5, 2000
    pe, qe = p, quat
    for _ in range(steps):
        pe, qe = integrate_base_pose(pe, qe, np.zeros(3), w, T / steps)
    exact = quat_product(quat, quat_exp(0.5 * T * w))  # constant body-frame w: Q(T) = Q (x) exp(w T / 2)
    np.testing.assert_allclose(qe, exact, atol=1e-3)
    assert np.linalg.norm(qe) == pytest.approx(1.0, abs=1e-12)
    p1, q1 = integrate_base_pose(p, quat, v, w, 0.01, method="exp")
    np.testing.assert_allclose(q1, quat_product(quat, quat_exp(0.005 * w)), atol=1e-14)
    np.testing.assert_allclose(p1, p + 0.01 * quat_to_rotation_matrix(quat) @ v, atol=1e-14)  # (5.43), body v
    with pytest.raises(ConfigError, match="method"):
        integrate_base_pose(p, quat, v, w, 0.01, method="rk4")


def test_bad_urdfs_raise(tmp_path):
    with pytest.raises(MissingInputError, match="write_space3_urdf"):
        FreeFloatingModel(tmp_path / "none.urdf")
    off = tmp_path / "off.urdf"
    off.write_text(
        URDF.read_text().replace(
            '<origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>\n      <mass value="25.0"/>',
            '<origin xyz="0.0 0.0 0.1" rpy="0.0 0.0 0.0"/>\n      <mass value="25.0"/>',
        )
    )
    with pytest.raises(ArtifactError, match="centre of mass"):
        FreeFloatingModel(off)
