"""The one-call C preparation (gpmpc/ocp/native_prepare.py, gpmpc/ocp/qp/prepare_glue.c) does what RTISolver's numpy
path does: with diagonal weights the same QP data, back-end buffers, plans and multipliers bit for bit (dynamics,
Gauss-Newton blocks, hard and soft path rows, CasADi margins, shift and no shift, both native back ends); with dense
weights the same to rounding; the same non-finite handling; and it runs exactly where it should."""

from __future__ import annotations

import dataclasses
import shutil

import casadi as ca
import numpy as np
import pytest

from gpmpc.ocp.rti import NON_FINITE_LINEARISATION, RTISolver
from tests.ocp.test_riccati import random_ocp

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
TOL5 = {"res_g_max": 1e-5, "res_b_max": 1e-5, "res_d_max": 1e-5, "res_m_max": 1e-5, "mode": "speed"}
CODEGEN = {"enabled": True}


def _margins(N: int, nx: int, nu: int) -> ca.Function:
    X, U = ca.SX.sym("X", nx, N + 1), ca.SX.sym("U", nu, N)
    u_last = ca.horzcat(U[0, :], U[0, -1])
    # below 0 near the origin and above the cap far from it: both clips of the margins are exercised
    return ca.Function("m", [X, U], [1.5 * (X**2 - 0.2) + 0.05 * ca.repmat(u_last, nx, 1) ** 2])


def _ocp(seed: int, soft_x: bool, path: str, margins: bool, diagonal: bool = True):
    ocp, x0, ref = random_ocp(seed, soft_x, path)
    over = {}
    if diagonal:
        over["Q"] = np.diag(np.diag(ocp.Q))
    if margins:
        over["margin_fn"] = _margins(ocp.N, ocp.nx, ocp.nu)
    return dataclasses.replace(ocp, **over), x0, ref


def _pair(backend: str, seed: int, soft_x: bool, path: str, margins: bool, diagonal: bool = True):
    solvers = []
    for _ in range(2):
        ocp, x0, ref = _ocp(seed, soft_x, path, margins, diagonal)
        s = RTISolver(ocp, {"backend": backend, "hpipm": TOL5}, codegen=CODEGEN)
        s.reset(x0)
        solvers.append(s)
    assert solvers[0]._native is not None
    solvers[1]._native = None  # the numpy path
    return solvers, x0, ref


def _qp_data(s: RTISolver) -> dict[str, np.ndarray]:
    out = {k: getattr(s, k).copy() for k in ("_q", "_l", "_u", "_Ax", "_zb", "_yb", "_margins", "_prep")}
    if s._gn is not None:
        out["_Px"] = s._Px.copy()
    out.update({f"buf.{k}": np.array(v, copy=True) for k, v in s.qp._buf.items()})  # what the solver reads
    return out


@pytest.mark.parametrize("backend", ["riccati", "hpipm"])
@pytest.mark.parametrize(
    ("soft_x", "path", "margins"),
    [(False, "none", False), (True, "soft", True), (False, "hard", True), (True, "none", False)],
)
def test_c_preparation_equals_the_numpy_path_bit_for_bit(backend, soft_x, path, margins):
    clipped = [not margins, not margins]  # some margin at 0, some at its cap
    for seed in range(2):
        (native, plain), x0, ref = _pair(backend, seed, soft_x, path, margins)
        for step in range(6):
            r = ref * (1.0 + 0.1 * np.sin(step))
            shift = step % 3 != 2
            native.prepare(r, shift=shift)
            plain.prepare(r, shift=shift)
            a_data, b_data = _qp_data(native), _qp_data(plain)
            if margins:
                clipped[0] |= bool(np.any(native._margins == 0.0))
                clipped[1] |= bool(np.any(native._margins == native._margin_cap))
            for key, val in a_data.items():
                np.testing.assert_array_equal(val, b_data[key], err_msg=f"{key} seed {seed} step {step}")
            a, b = native.feedback(x0), plain.feedback(x0)
            assert (a.status, a.qp_iter, a.failed) == (b.status, b.qp_iter, b.failed), (seed, step)
            np.testing.assert_array_equal(native._z, plain._z)
            np.testing.assert_array_equal(native._y, plain._y)
            x0 = a.x_plan[1]
    assert all(clipped)


def test_dense_weights_agree_to_rounding():
    (native, plain), x0, ref = _pair("riccati", 3, True, "hard", False, diagonal=False)
    for step in range(5):
        r = ref * (1.0 + 0.2 * np.cos(step))
        native.prepare(r)
        plain.prepare(r)
        # the gradient's sums may round differently from numpy's BLAS; the plans, and so the linearisations, follow
        np.testing.assert_allclose(native._q, plain._q, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(native._Ax, plain._Ax, rtol=1e-9, atol=1e-9)
        a, b = native.feedback(x0), plain.feedback(x0)
        np.testing.assert_allclose(a.x_plan, b.x_plan, atol=1e-8)
        x0 = a.x_plan[1]


def test_non_finite_linearisation_is_reported_as_on_the_numpy_path():
    (native, plain), x0, ref = _pair("riccati", 0, False, "hard", True)
    for s in (native, plain):
        s.prepare(ref)
        s.feedback(x0)
        s._z[13] = np.nan  # a state of stage 3 (stage 2 after the shift): its linearisation is not finite
    before = native._Ax.copy()
    native.prepare(ref)
    plain.prepare(ref)
    np.testing.assert_array_equal(native._Ax, before)  # nothing after the cost gradient is written
    np.testing.assert_array_equal(native._q, plain._q)
    a, b = native.feedback(x0), plain.feedback(x0)
    assert a.status == b.status == NON_FINITE_LINEARISATION and a.failed and b.failed
    np.testing.assert_array_equal(a.u_plan, b.u_plan)


def test_the_c_preparation_runs_where_every_piece_is_ours():
    ocp, x0, ref = _ocp(0, False, "none", True)
    assert RTISolver(ocp, {"backend": "hpipm"}, codegen=CODEGEN)._native is not None
    assert RTISolver(ocp, {"backend": "osqp"}, codegen=CODEGEN)._native is None  # no C gather to hand over to
    assert RTISolver(ocp, {"backend": "riccati"})._native is None  # the stage function runs on the CasADi VM
    numpy_hook = dataclasses.replace(ocp, margin_fn=lambda x, u: np.full_like(x, 0.01))
    assert RTISolver(numpy_hook, {"backend": "riccati"}, codegen=CODEGEN)._native is None
    A, B = np.eye(2) + 0.1 * np.eye(2, k=1), np.array([[0.0], [0.1]])
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    linear = dataclasses.replace(
        ocp,
        nx=2,
        nu=1,
        F=ca.Function("F", [x, u], [A @ x + B @ u]),
        affine=True,
        Q=np.eye(2),
        R=np.eye(1),
        P=np.eye(2),
        x_min=[-1.0, -1.0],
        x_max=[1.0, 1.0],
        u_min=[-1.0],
        u_max=[1.0],
        residual=None,
        W=None,
        margin_fn=None,
    )
    s = RTISolver(linear, {"backend": "riccati"})  # nothing to linearise: no generated code needed
    assert s._native is not None
    s.reset(np.array([0.5, 0.0]))
    s.prepare(np.zeros((s.N + 1, 2)))
    assert s.profile.prep_native_ns > 0 and s.profile.prep_qp_ns == 0
    assert not s.feedback(np.array([0.5, 0.0])).failed


def test_any_reference_layout_is_read():
    (native, plain), x0, ref = _pair("riccati", 1, False, "none", False)
    fortran = np.asfortranarray(ref * 0.7)
    native.prepare(fortran)
    plain.prepare(np.ascontiguousarray(fortran))
    np.testing.assert_array_equal(native._q, plain._q)
    native.prepare((ref * 0.5).astype(np.float32))
    plain.prepare((ref * 0.5).astype(np.float32))
    np.testing.assert_array_equal(native._q, plain._q)
