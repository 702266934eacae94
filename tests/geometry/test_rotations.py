"""Rotation conversions (thesis §2.1, Appendix A): round trips, q = -q, exp/log, SLERP (5.24), CasADi parity."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation, Slerp

from gpmpc.errors import NumericalError
from gpmpc.geometry import rotations as rot

FLOATS = st.floats(-1.0, 1.0, allow_nan=False)
SETTINGS = settings(max_examples=60, deadline=None)


@st.composite
def unit_quats(draw):
    v = draw(arrays(float, 4, elements=FLOATS))
    if np.linalg.norm(v) < 1e-3:
        v = np.array([1.0, 0.0, 0.0, 0.0])
    return v / np.linalg.norm(v)


@st.composite
def rotvecs(draw, max_angle=np.pi - 1e-3):
    axis = draw(arrays(float, 3, elements=FLOATS))
    if np.linalg.norm(axis) < 1e-3:
        axis = np.array([0.0, 0.0, 1.0])
    return axis / np.linalg.norm(axis) * draw(st.floats(0.0, max_angle))


def _same_rotation(q1, q2, atol=1e-9):
    q1, q2 = np.asarray(q1), np.asarray(q2)
    assert min(np.abs(q1 - q2).max(), np.abs(q1 + q2).max()) < atol, (q1, q2)


def _Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _Ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@SETTINGS
@given(unit_quats(), unit_quats())
def test_product_is_composition_of_matrices_and_unit_norm(q1, q2):
    q12 = rot.quat_product(q1, q2)
    assert abs(np.linalg.norm(q12) - 1.0) < 1e-12
    R1, R2 = rot.quat_to_rotation_matrix(q1), rot.quat_to_rotation_matrix(q2)
    np.testing.assert_allclose(rot.quat_to_rotation_matrix(q12), R1 @ R2, atol=1e-12)
    np.testing.assert_allclose(rot.quat_product(q1, rot.quat_inverse(q1)), [1, 0, 0, 0], atol=1e-12)


@SETTINGS
@given(unit_quats(), arrays(float, 3, elements=FLOATS))
def test_matrix_is_orthonormal_and_rotates_like_eq_2_9(q, x):
    R = rot.quat_to_rotation_matrix(q)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R) - 1.0) < 1e-12
    np.testing.assert_allclose(R @ x, rot.quat_rotate(q, x), atol=1e-12)


@SETTINGS
@given(unit_quats())
def test_matrix_round_trip_and_sign_invariance(q):
    R = rot.quat_to_rotation_matrix(q)
    np.testing.assert_allclose(rot.quat_to_rotation_matrix(-q), R, atol=1e-15)
    back = rot.rotation_matrix_to_quat(R)
    assert back[0] >= 0 and abs(np.linalg.norm(back) - 1) < 1e-12
    _same_rotation(back, q, 1e-9)


def test_matrix_to_quat_handles_every_shepperd_branch():
    # 180 degree rotations about x, y, z make (A.11)'s 1 + trace vanish; each needs a different branch
    for axis in np.eye(3):
        q = rot.rotvec_to_quat(np.pi * axis)
        _same_rotation(rot.rotation_matrix_to_quat(rot.quat_to_rotation_matrix(q)), q, 1e-12)
    qs = rot.quat_normalize(np.random.default_rng(0).normal(size=(50, 4)))
    _same_rotation(
        rot.rotation_matrix_to_quat(rot.quat_to_rotation_matrix(qs)) * np.sign(qs[:, :1]),
        rot.quat_canonical(qs) * np.sign(qs[:, :1]),
        1e-9,
    )


@SETTINGS
@given(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))
def test_euler_zyx_round_trip_and_matches_rz_ry_rx(phi, theta, psi):
    e = np.array([phi, theta, psi])
    q = rot.euler_zyx_to_quat(e)
    np.testing.assert_allclose(rot.quat_to_euler_zyx(q), e, atol=1e-9)
    np.testing.assert_allclose(rot.quat_to_rotation_matrix(q), _Rz(psi) @ _Ry(theta) @ _Rx(phi), atol=1e-12)


def test_thesis_orientation_reference_180_0_0_is_x_flip():
    q = rot.euler_zyx_to_quat(np.deg2rad([180.0, 0.0, 0.0]))
    _same_rotation(q, [0, 1, 0, 0], 1e-15)


@SETTINGS
@given(rotvecs())
def test_rotvec_round_trips(v):
    q = rot.rotvec_to_quat(v)
    np.testing.assert_allclose(rot.quat_to_rotvec(q), v, atol=1e-9)
    R = rot.rotvec_to_rotation_matrix(v)
    np.testing.assert_allclose(R, rot.quat_to_rotation_matrix(q), atol=1e-12)
    np.testing.assert_allclose(rot.rotation_matrix_to_rotvec(R), v, atol=1e-7)


@SETTINGS
@given(rotvecs(max_angle=3.0))
def test_exp_log_inverse(v):
    half = 0.5 * v
    np.testing.assert_allclose(rot.quat_log(rot.quat_exp(half)), half, atol=1e-12)
    q = rot.quat_exp(half)
    np.testing.assert_allclose(rot.quat_exp(rot.quat_log(q)), q, atol=1e-12)


@pytest.mark.parametrize("n", [0.0, 1e-12, 1e-8, 9.9e-7, 1.01e-6, 1e-4])
def test_small_angle_limits_are_smooth(n):
    v = n * np.array([0.6, 0.0, 0.8])
    q = rot.rotvec_to_quat(v)
    np.testing.assert_allclose(q, [np.cos(n / 2), *(np.sin(n / 2) * v / max(n, 1e-300))], atol=1e-16)
    np.testing.assert_allclose(rot.quat_to_rotvec(q), v, rtol=1e-10, atol=1e-20)
    R = rot.rotvec_to_rotation_matrix(v)
    np.testing.assert_allclose(R, np.eye(3) + rot.skew(v) + 0.5 * rot.skew(v) @ rot.skew(v), atol=1e-13)
    assert np.all(np.isfinite(rot.quat_log(np.array([1.0, 0.0, 0.0, 0.0]))))


def test_power_matches_eq_2_14():
    u, th = np.array([0.0, 0.6, 0.8]), 1.2
    q = np.array([np.cos(th / 2), *(u * np.sin(th / 2))])
    s = np.array([0.0, 0.25, 1.0, 2.0])
    np.testing.assert_allclose(rot.quat_power(q, s), rot.rotvec_to_quat(s[:, None] * th * u), atol=1e-12)


@SETTINGS
@given(unit_quats(), unit_quats())
def test_slerp_endpoints_shortest_path_and_constant_rate(q0, q1):
    s = np.linspace(0.0, 1.0, 11)
    path = rot.slerp(q0, q1, s)
    assert path.shape == (11, 4)
    np.testing.assert_allclose(np.linalg.norm(path, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(path[0], q0, atol=1e-12)
    _same_rotation(path[-1], q1, 1e-9)
    # rotation angle between consecutive samples is constant and the total is the shortest one (<= pi)
    steps = np.linalg.norm(rot.quat_to_rotvec(rot.quat_product(rot.quat_conjugate(path[:-1]), path[1:])), axis=-1)
    total = np.linalg.norm(rot.quat_to_rotvec(rot.quat_product(rot.quat_conjugate(q0), q1)))
    np.testing.assert_allclose(steps, total / 10, atol=1e-8)
    # equivalent closed form (5.25) on q0's hemisphere
    q1s = q1 if q0 @ q1 >= 0 else -q1
    dth = np.arccos(np.clip(q0 @ q1s, -1, 1))
    if dth > 1e-3:
        ref = (np.sin((1 - s) * dth)[:, None] * q0 + np.sin(s * dth)[:, None] * q1s) / np.sin(dth)
        np.testing.assert_allclose(path, ref, atol=1e-9)


def test_vectorised_over_leading_axes():
    qs = rot.quat_normalize(np.random.default_rng(1).normal(size=(2, 5, 4)))
    R = rot.quat_to_rotation_matrix(qs)
    assert R.shape == (2, 5, 3, 3) and rot.rotation_matrix_to_quat(R).shape == (2, 5, 4)
    assert rot.quat_to_euler_zyx(qs).shape == (2, 5, 3) and rot.quat_to_rotvec(qs).shape == (2, 5, 3)
    np.testing.assert_allclose(rot.quat_product(qs, qs)[1, 2], rot.quat_product(qs[1, 2], qs[1, 2]))


def test_zero_quaternion_raises():
    with pytest.raises(NumericalError):
        rot.quat_inverse(np.zeros(4))
    with pytest.raises(NumericalError):
        rot.quat_normalize(np.zeros((2, 4)))


@SETTINGS
@given(unit_quats(), unit_quats())
def test_error_vector_zero_at_reference_sign_invariant_and_small_angle(q, q_ref):
    np.testing.assert_allclose(rot.quat_error_vector(q_ref, q_ref), 0.0, atol=1e-15)
    np.testing.assert_allclose(rot.quat_error_vector(-q_ref, q_ref), 0.0, atol=1e-15)
    assume(abs(q_ref @ q) > 1e-6)  # exactly 180 degrees apart the sign of the error is undefined
    e = rot.quat_error_vector(q, q_ref)
    np.testing.assert_allclose(rot.quat_error_vector(-q, q_ref), e, atol=1e-15)
    np.testing.assert_allclose(rot.quat_error_vector(q, -q_ref), e, atol=1e-15)
    # (5.13): e = eta_r eps_h - eta_h eps_r - [eps_r]x eps_h up to the sign making the scalar part >= 0
    e513 = q_ref[0] * q[1:] - q[0] * q_ref[1:] - np.cross(q_ref[1:], q[1:])
    _same_rotation(np.r_[0.0, e], np.r_[0.0, e513], 1e-12)
    # small error: e ~ half the rotation vector from q_ref to q expressed in the reference frame
    dv = np.array([1e-4, -2e-4, 3e-4])
    np.testing.assert_allclose(
        rot.quat_error_vector(rot.quat_product(q_ref, rot.rotvec_to_quat(dv)), q_ref), dv / 2, atol=1e-11
    )


def _casadi_functions(sym):
    q, p, R = sym.sym("q", 4), sym.sym("p", 4), sym.sym("R", 3, 3)
    return (
        ca.Function("prod", [q, p], [rot.ca_quat_product(q, p)]),
        ca.Function("conj", [q], [rot.ca_quat_conjugate(q)]),
        ca.Function("R", [q], [rot.ca_quat_to_rotation_matrix(q)]),
        ca.Function("m2q", [R], [rot.ca_rotation_matrix_to_quat(R)]),
        ca.Function("err", [q, p], [rot.ca_quat_error_vector(q, p)]),
        ca.Function("dq_dR", [R], [ca.jacobian(rot.ca_rotation_matrix_to_quat(R), R)]),
    )


FUNCS = {"SX": _casadi_functions(ca.SX), "MX": _casadi_functions(ca.MX)}


@pytest.mark.parametrize("sym", ["SX", "MX"])
@settings(max_examples=30, deadline=None)
@given(q=unit_quats(), p=unit_quats())
def test_casadi_matches_numpy(sym, q, p):
    prod, conj, R_of, m2q, err, jac = FUNCS[sym]
    np.testing.assert_allclose(np.array(prod(q, p)).ravel(), rot.quat_product(q, p), atol=1e-14)
    np.testing.assert_allclose(np.array(conj(q)).ravel(), rot.quat_conjugate(q), atol=0)
    R = rot.quat_to_rotation_matrix(q)
    np.testing.assert_allclose(np.array(R_of(q)), R, atol=1e-14)
    np.testing.assert_allclose(np.array(m2q(R)).ravel(), rot.rotation_matrix_to_quat(R), atol=1e-12)
    assert np.all(np.isfinite(np.array(jac(R))))
    np.testing.assert_allclose(np.array(err(p, p)).ravel(), 0.0, atol=1e-15)
    assume(abs(q @ p) > 1e-6)  # exactly 180 degrees apart the sign of the error is undefined
    e = np.array(err(q, p)).ravel()
    np.testing.assert_allclose(e, rot.quat_error_vector(q, p), atol=1e-14)
    np.testing.assert_allclose(np.array(err(-q, p)).ravel(), e, atol=1e-14)


@pytest.mark.parametrize("sym", ["SX", "MX"])
def test_casadi_matrix_to_quat_branches_and_finite_jacobian(sym):
    *_, m2q, _, jac = FUNCS[sym]
    for v in [np.zeros(3), np.pi * np.eye(3)[0], np.pi * np.eye(3)[1], np.pi * np.eye(3)[2], [0.3, 2.9, -0.4]]:
        q = rot.rotvec_to_quat(np.asarray(v, float))
        R = rot.quat_to_rotation_matrix(q)
        _same_rotation(np.array(m2q(R)).ravel(), q, 1e-12)
        assert np.all(np.isfinite(np.array(jac(R))))


# ---- scipy.spatial.transform.Rotation as the oracle (scalar first, active matrices, intrinsic "ZYX") -------------
@SETTINGS
@given(unit_quats(), unit_quats(), arrays(float, 3, elements=FLOATS))
def test_quaternion_algebra_matches_scipy(q1, q2, x):
    r1, r2 = Rotation.from_quat(q1, scalar_first=True), Rotation.from_quat(q2, scalar_first=True)
    np.testing.assert_allclose(rot.quat_to_rotation_matrix(q1), r1.as_matrix(), atol=1e-12)
    _same_rotation(rot.quat_product(q1, q2), (r1 * r2).as_quat(scalar_first=True), 1e-12)
    _same_rotation(rot.quat_inverse(q1), r1.inv().as_quat(scalar_first=True), 1e-12)
    np.testing.assert_allclose(rot.quat_rotate(q1, x), r1.apply(x), atol=1e-12)


@SETTINGS
@given(unit_quats())
def test_matrix_to_quat_numpy_and_casadi_match_scipy(q):
    R = Rotation.from_quat(q, scalar_first=True).as_matrix()
    ref = Rotation.from_matrix(R).as_quat(canonical=True, scalar_first=True)
    ours = rot.rotation_matrix_to_quat(R)
    assert ours[0] >= 0
    _same_rotation(ours, ref, 1e-12)
    np.testing.assert_array_equal(np.array(FUNCS["SX"][3](R)).ravel(), ours)  # one formula: bit-identical


@SETTINGS
@given(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))
def test_euler_zyx_matches_scipy_intrinsic_zyx(phi, theta, psi):
    r = Rotation.from_euler("ZYX", [psi, theta, phi])
    _same_rotation(rot.euler_zyx_to_quat(np.array([phi, theta, psi])), r.as_quat(scalar_first=True), 1e-12)
    np.testing.assert_allclose(rot.quat_to_euler_zyx(r.as_quat(scalar_first=True)), r.as_euler("ZYX")[::-1], atol=1e-9)


@SETTINGS
@given(rotvecs())
def test_rotvec_maps_match_scipy(v):
    r = Rotation.from_rotvec(v)
    _same_rotation(rot.rotvec_to_quat(v), r.as_quat(scalar_first=True), 1e-12)
    np.testing.assert_allclose(rot.rotvec_to_rotation_matrix(v), r.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rot.quat_to_rotvec(r.as_quat(scalar_first=True)), r.as_rotvec(), atol=1e-9)
    np.testing.assert_allclose(rot.rotation_matrix_to_rotvec(r.as_matrix()), r.as_rotvec(), atol=1e-7)


@SETTINGS
@given(unit_quats(), unit_quats())
def test_slerp_matches_scipy(q0, q1):
    assume(1e-6 < abs(q0 @ q1) < 1 - 1e-9)  # 180 degrees apart both arcs are shortest
    s = np.linspace(0.0, 1.0, 7)
    ref = Slerp([0.0, 1.0], Rotation.from_quat(np.stack([q0, q1]), scalar_first=True))(s)
    for ours, theirs in zip(rot.slerp(q0, q1, s), ref.as_quat(scalar_first=True), strict=True):
        _same_rotation(ours, theirs, 1e-9)
