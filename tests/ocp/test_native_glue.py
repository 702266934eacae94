"""The one-call C path of the native QP adapters (gpmpc/ocp/qp/native_glue.c) does exactly what their numpy path
does: the same plans, multipliers, statuses and iteration counts, bit for bit, for both C back ends, hard and soft
constraints, infinite bounds; the same errors."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from gpmpc.errors import SolverError
from gpmpc.ocp.rti import RTISolver
from tests.ocp.test_riccati import random_ocp

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
TOL5 = {"res_g_max": 1e-5, "res_b_max": 1e-5, "res_d_max": 1e-5, "res_m_max": 1e-5, "mode": "speed"}


def _pair(backend: str, seed: int, soft_x: bool, path: str, warm_start: int):
    solvers = []
    for _ in range(2):
        ocp, x0, ref = random_ocp(seed, soft_x, path)
        s = RTISolver(ocp, {"backend": backend, "hpipm": {**TOL5, "warm_start": warm_start}})
        s.reset(x0)
        solvers.append(s)
    assert solvers[0].qp._glue is not None
    solvers[1].qp._glue = None  # the numpy path of the same adapter
    return solvers, x0, ref


@pytest.mark.parametrize("backend", ["riccati", "hpipm"])
@pytest.mark.parametrize(("soft_x", "path"), [(False, "none"), (True, "soft"), (False, "hard")])
@pytest.mark.parametrize("warm_start", [1, 2])
def test_c_path_equals_the_numpy_path_bit_for_bit(backend, soft_x, path, warm_start):
    for seed in range(2):
        (glued, plain), x0, ref = _pair(backend, seed, soft_x, path, warm_start)
        for step in range(6):
            r = ref * (1.0 + 0.1 * np.sin(step))  # the data change every step
            a = (glued.prepare(r), glued.feedback(x0))[1]
            b = (plain.prepare(r), plain.feedback(x0))[1]
            assert (a.status, a.qp_iter, a.failed) == (b.status, b.qp_iter, b.failed), (seed, step)
            np.testing.assert_array_equal(glued._z, plain._z)
            np.testing.assert_array_equal(glued._y, plain._y)
            np.testing.assert_array_equal(glued.last_qp.y, plain.last_qp.y)
            assert glued.last_qp.obj == plain.last_qp.obj or np.isnan(glued.last_qp.obj + plain.last_qp.obj)
            x0 = a.x_plan[1]


@pytest.mark.parametrize("backend", ["riccati", "hpipm"])
def test_crossed_bounds_are_refused_as_on_the_numpy_path(backend):
    (glued, plain), x0, ref = _pair(backend, 0, False, "none", 2)
    for s in (glued, plain):
        s.prepare(ref)
        row = s._l.size - 1
        s._l[row], s._u[row] = 1.0, 0.0  # a bound row with l > u
        with pytest.raises(SolverError, match="l > u"):
            s.feedback(x0)


def test_arrays_the_c_side_cannot_read_fall_back_to_numpy():
    ocp, x0, ref = random_ocp(1, False, "none")
    s = RTISolver(ocp, {"backend": "riccati", "hpipm": TOL5})
    qp = s.qp
    q, Px, Ax, l, u, x, y = qp._bound_arrays
    qp.bind_arrays(q, Px, Ax, l.astype(np.float32), u, x, y)  # not float64: no C path
    assert qp._glue is None
    qp.bind_arrays(q, Px, Ax, l, u, x, y)
    assert qp._glue is not None
