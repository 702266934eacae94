"""Feedback-linearised joint dynamics: nq decoupled double integrators qdd = u (eq. 5.2)."""

from __future__ import annotations

import numpy as np

from gpmpc.errors import ConfigError


def _check(nq: int, ts: float) -> tuple[int, float]:
    if isinstance(nq, bool) or not isinstance(nq, int | np.integer) or nq < 1:
        raise ConfigError("nq", f"must be an integer >= 1, got {nq!r}", "give the number of joints")
    ts = float(ts)
    if not (np.isfinite(ts) and ts > 0.0):
        raise ConfigError("ts", f"sampling time must be positive and finite, got {ts}", "e.g. ts: 0.01")
    return int(nq), ts


def continuous_double_integrator(nq: int) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time x = [q, qd]: xd = Ac x + Bc u with Ac (2nq, 2nq), Bc (2nq, nq)."""
    nq, _ = _check(nq, 1.0)
    eye, zero = np.eye(nq), np.zeros((nq, nq))
    return np.block([[zero, eye], [zero, zero]]), np.vstack([zero, eye])


def exact_discretisation(nq: int, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation (5.3)-(5.4): A = [[I, ts I], [0, I]], B = [ts^2/2 I; ts I]."""
    nq, ts = _check(nq, ts)
    eye, zero = np.eye(nq), np.zeros((nq, nq))
    A = np.block([[eye, ts * eye], [zero, eye]])  # (5.4)
    B = np.vstack([0.5 * ts**2 * eye, ts * eye])  # (5.4)
    return A, B


#: Alias of :func:`exact_discretisation` (the discrete double integrator (5.3)-(5.4)).
double_integrator = exact_discretisation


def disturbance_matrix(nq: int, ts: float) -> np.ndarray:
    """B_d = [0; ts I] (2nq, nq): the disturbance enters the velocity states only (5.8)."""
    nq, ts = _check(nq, ts)
    return np.vstack([np.zeros((nq, nq)), ts * np.eye(nq)])  # (5.8)
