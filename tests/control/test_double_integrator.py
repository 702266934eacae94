"""Exact discretisation of the double integrator (5.3)-(5.4) and the disturbance matrix (5.8)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.control.double_integrator import (
    continuous_double_integrator,
    disturbance_matrix,
    double_integrator,
    exact_discretisation,
)
from gpmpc.errors import ConfigError


@settings(max_examples=25, deadline=None)
@given(nq=st.integers(1, 4), ts=st.floats(1e-4, 1.0))
def test_exact_discretisation_equals_expm(nq, ts):
    Ac, Bc = continuous_double_integrator(nq)
    nx = 2 * nq
    M = np.zeros((nx + nq, nx + nq))
    M[:nx, :nx], M[:nx, nx:] = Ac, Bc
    E = scipy.linalg.expm(M * ts)  # ZOH: [[Ad, Bd], [0, I]] = expm([[Ac, Bc], [0, 0]] ts)
    A, B = exact_discretisation(nq, ts)
    assert double_integrator is exact_discretisation
    np.testing.assert_allclose(A, E[:nx, :nx], atol=1e-12)
    np.testing.assert_allclose(B, E[:nx, nx:], atol=1e-12)


def test_disturbance_matrix_acts_on_velocities_only():
    Bd = disturbance_matrix(3, 0.02)
    np.testing.assert_array_equal(Bd[:3], 0.0)
    np.testing.assert_allclose(Bd[3:], 0.02 * np.eye(3))


@pytest.mark.parametrize("nq, ts, field", [(0, 0.01, "nq"), (2, 0.0, "ts"), (2, -1.0, "ts"), (2, np.inf, "ts")])
def test_bad_arguments(nq, ts, field):
    with pytest.raises(ConfigError) as exc:
        double_integrator(nq, ts)
    assert exc.value.field == field
