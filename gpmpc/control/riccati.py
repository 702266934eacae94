"""Discrete algebraic Riccati equation (3.7) and the LQR gain (3.6)."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from gpmpc.errors import NumericalError


def dare_residual(
    P: np.ndarray, A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> float:
    """Relative Frobenius residual of (3.7): ||Q + A'PA - A'PB (B'PB + R)^-1 B'PA - P|| / max(1,
    ||P||)."""
    PA = P @ A
    PB = P @ B
    rhs = Q + A.T @ PA - PA.T @ B @ np.linalg.solve(B.T @ PB + R, PB.T @ A)  # (3.7)
    return float(np.linalg.norm(rhs - P) / max(1.0, np.linalg.norm(P)))


def solve_dare(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *, rtol: float = 1e-9
) -> np.ndarray:
    """Stabilising solution P (nx, nx) of (3.7); raises NumericalError if the relative residual
    exceeds rtol or P is not symmetric positive semidefinite."""
    try:
        P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise NumericalError(
            "discrete Riccati equation",
            str(exc),
            "check that (A, B) is stabilisable and Q >= 0, R > 0",
        ) from exc
    P = 0.5 * (P + P.T)
    res = dare_residual(P, A, B, Q, R)
    if not np.isfinite(res) or res > rtol:
        raise NumericalError(
            "discrete Riccati equation",
            f"relative residual {res:.3e} > {rtol:.1e}",
            "rescale Q/R or check the system matrices",
        )
    if np.linalg.eigvalsh(P).min() < -rtol * max(1.0, np.abs(P).max()):
        raise NumericalError(
            "discrete Riccati equation",
            "solution is not positive semidefinite",
            "check that Q >= 0 and (A, Q^1/2) is detectable",
        )
    return P


def lqr_gain(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *, rtol: float = 1e-9
) -> tuple[np.ndarray, np.ndarray]:
    """LQR gain K (nu, nx) of u = -K x (3.5)-(3.6) and the Riccati solution P (3.7)."""
    P = solve_dare(A, B, Q, R, rtol=rtol)
    K = np.linalg.solve(B.T @ P @ B + R, B.T @ P @ A)  # (3.6)
    return K, P
