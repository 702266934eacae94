"""Discrete algebraic Riccati equation (3.7) and the LQR gain (3.6)."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from gpmpc.errors import NumericalError


def dare_residual(P: np.ndarray, A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> float:
    """Relative Frobenius residual of (3.7): ||Q + A'PA - A'PB (B'PB + R)^-1 B'PA - P|| / max(1,
    ||P||)."""
    PA = P @ A
    PB = P @ B
    rhs = Q + A.T @ PA - PA.T @ B @ np.linalg.solve(B.T @ PB + R, PB.T @ A)  # (3.7)
    return float(np.linalg.norm(rhs - P) / max(1.0, np.linalg.norm(P)))


def _pbh_rank_deficient(A: np.ndarray, M: np.ndarray, side: str) -> list[complex]:
    """Eigenvalues lambda of A on or outside the unit circle at which the PBH test fails: rank [A - lambda I, M] < n
    (side "input", M = B: not stabilisable) or rank [A - lambda I; M] < n (side "output", M = Q^1/2: not
    detectable). Ranks from singular values relative to the matrices' scale (exact zeros for decoupled systems)."""
    n = A.shape[0]
    scale = max(1.0, float(np.abs(A).max()), float(np.abs(M).max()) if M.size else 0.0)
    bad = []
    for lam in np.linalg.eigvals(A):
        if abs(lam) < 1.0 - 1e-9:
            continue
        shifted = A - lam * np.eye(n)
        stack = np.hstack([shifted, M]) if side == "input" else np.vstack([shifted, M])
        sv = np.linalg.svd(stack, compute_uv=False)
        if sv.size < n or sv[n - 1] <= 1e-10 * scale:
            bad.append(complex(lam))
    return bad


def check_dare_well_posed(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> None:
    """Raise NumericalError unless (3.7) has a unique stabilising solution: R > 0, Q >= 0, (A, B) stabilisable and
    (A, Q^1/2) detectable (PBH tests on the eigenvalues with |lambda| >= 1). Decided from the data alone, so the
    answer does not depend on how a library's solver happens to behave on an ill-posed equation."""
    if np.linalg.eigvalsh(0.5 * (R + R.T)).min() <= 0.0:
        raise NumericalError("discrete Riccati equation", "R is not positive definite", "use input weights > 0")
    w, V = np.linalg.eigh(0.5 * (Q + Q.T))
    if w.min() < -1e-12 * max(1.0, float(np.abs(Q).max())):
        raise NumericalError("discrete Riccati equation", "Q is not positive semidefinite", "use weights >= 0")
    root = (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T  # Q^1/2
    if _pbh_rank_deficient(A, B, "input"):
        raise NumericalError(
            "discrete Riccati equation",
            "(A, B) is not stabilisable",
            "every unstable or marginal mode must be actuated",
        )
    undetectable = sorted({round(v.real, 6) for v in _pbh_rank_deficient(A, root, "output")})
    if undetectable:
        raise NumericalError(
            "discrete Riccati equation",
            f"(A, Q^1/2) is not detectable: the mode(s) at eigenvalue(s) {undetectable} "
            "carry no state weight, so no stabilising infinite-horizon cost exists",
            "weight every joint angle (q_weight > 0 on each joint) or give the terminal weight explicitly",
        )


def solve_dare(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *, rtol: float = 1e-9) -> np.ndarray:
    """Stabilising solution P (nx, nx) of (3.7). Raises NumericalError when the equation is ill-posed
    (:func:`check_dare_well_posed`), or if the relative residual exceeds rtol or P is not symmetric positive
    semidefinite."""
    check_dare_well_posed(A, B, Q, R)
    try:
        P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise NumericalError(
            "discrete Riccati equation", str(exc), "check that (A, B) is stabilisable and Q >= 0, R > 0"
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
