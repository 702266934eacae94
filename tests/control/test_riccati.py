"""Discrete algebraic Riccati equation (3.7) and LQR gain (3.6)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.control.double_integrator import double_integrator
from gpmpc.control.riccati import dare_residual, lqr_gain, solve_dare
from gpmpc.errors import NumericalError

weights = st.lists(st.floats(0.1, 1000.0), min_size=2, max_size=2)


@settings(max_examples=30, deadline=None)
@given(q=weights, qd=weights, r=weights, ts=st.floats(1e-3, 0.1))
def test_dare_solution_satisfies_riccati_equation(q, qd, r, ts):
    A, B = double_integrator(2, ts)
    Q, R = np.diag(q + qd), np.diag(r)
    P = solve_dare(A, B, Q, R)
    # (3.7) written out independently of the library's residual helper
    rhs = Q + A.T @ P @ A - A.T @ P @ B @ np.linalg.inv(B.T @ P @ B + R) @ B.T @ P @ A
    assert np.max(np.abs(rhs - P)) <= 1e-9 * max(1.0, np.max(np.abs(P)))
    np.testing.assert_array_equal(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0.0
    assert dare_residual(P, A, B, Q, R) < 1e-9


def test_lqr_gain_formula_and_stability():
    A, B = double_integrator(2, 0.01)
    Q, R = np.diag([100.0, 100.0, 10.0, 10.0]), np.eye(2)
    K, P = lqr_gain(A, B, Q, R)
    np.testing.assert_allclose(K, np.linalg.solve(B.T @ P @ B + R, B.T @ P @ A), rtol=1e-12)  # (3.6)
    assert np.max(np.abs(np.linalg.eigvals(A - B @ K))) < 1.0


def test_residual_detects_a_wrong_solution():
    A, B = double_integrator(1, 0.01)
    Q, R = np.eye(2), np.eye(1)
    P = solve_dare(A, B, Q, R)
    assert dare_residual(1.01 * P, A, B, Q, R) > 1e-4


def test_unstabilisable_system_raises_numerical_error():
    A = np.diag([1.5, 0.5])
    B = np.array([[0.0], [1.0]])  # the unstable mode is not actuated
    with pytest.raises(NumericalError):
        solve_dare(A, B, np.eye(2), np.eye(1))
