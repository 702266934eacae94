"""Equality-constrained presolve of a time-invariant RTI QP (the first iterate of an active-set method).

For a convex QP  min 1/2 z'Pz + q'z  s.t.  A_eq z = b,  l_in <= A_in z <= u_in  whose P and A do not change from
step to step (linear MPC: affine dynamics, constant Hessian), the KKT matrix of the equality-constrained problem

    [P_m  A_eq'] [z_m]   [-q_m]
    [A_eq   0  ] [lam] = [ b  ]

is factorised once. Each step solves it by one sparse triangular solve; if its minimiser (with every slack at 0)
satisfies all inequality rows, it satisfies the KKT conditions of the full QP with zero inequality multipliers
(a slack's bound s >= 0 is then active with multiplier -l1 <= 0), so it IS the QP solution and the iterative
solver is skipped. Otherwise the caller solves the QP as usual. Exact, not an approximation.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from gpmpc.errors import SolverError


class EqualityPresolve:
    """Factorised KKT system of the equality-constrained part of a fixed QP.

    P_upper: (n, n) upper-triangular CSC Hessian (as the QP back ends take it); A: (m, n) CSC constraints whose
    first ``n_eq`` rows are equalities (l = u) and involve only the first ``n_main`` variables (the remaining
    variables are slacks, fixed at 0 here); tol: feasibility tolerance of the inequality rows (absolute).
    """

    def __init__(self, P_upper: sp.csc_matrix, A: sp.csc_matrix, n_main: int, n_eq: int, tol: float = 1e-9) -> None:
        if not (np.isfinite(tol) and tol >= 0):
            raise SolverError("presolve", f"tolerance must be >= 0, got {tol}", "use e.g. 1e-9")
        n = P_upper.shape[0]
        P = sp.triu(P_upper) + sp.triu(P_upper, 1).T
        Pm = sp.csc_matrix(P)[:n_main, :n_main]
        A = sp.csc_matrix(A)
        Aeq = A[:n_eq, :n_main]
        if A[:n_eq, n_main:].nnz:
            raise SolverError("presolve", "equality rows involve slack variables", "report this bug")
        K = sp.bmat([[Pm, Aeq.T], [Aeq, None]], format="csc")
        try:
            self._lu = splu(K)
        except RuntimeError as exc:  # singular: the reduced Hessian is not positive definite
            raise SolverError(
                "presolve",
                f"KKT matrix is singular ({exc})",
                "give the inputs a positive weight (R > 0) or disable unconstrained_first",
            ) from exc
        self.n, self.n_main, self.n_eq, self.tol = n, n_main, n_eq, float(tol)
        self._A_in = sp.csr_matrix(A[n_eq:, :n_main])  # inequality rows on the main variables (slacks = 0)
        self._rhs = np.zeros(n_main + n_eq)
        self.hits = 0  # steps solved here
        self.calls = 0

    def solve(self, q: np.ndarray, l: np.ndarray, u: np.ndarray, z_out: np.ndarray, y_out: np.ndarray) -> bool:
        """Try the step: q (n,), bounds l, u (m,) of the current QP. True (and z_out, y_out written) when the
        equality-constrained minimiser is feasible; False leaves the outputs untouched."""
        nm, ne = self.n_main, self.n_eq
        self.calls += 1
        self._rhs[:nm] = -q[:nm]
        self._rhs[nm:] = l[:ne]
        sol = self._lu.solve(self._rhs)
        z = sol[:nm]
        r = self._A_in @ z
        if not (np.all(r >= l[ne:] - self.tol) and np.all(r <= u[ne:] + self.tol) and np.isfinite(sol).all()):
            return False
        z_out[:nm] = z
        z_out[nm:] = 0.0
        y_out[:] = 0.0
        y_out[:ne] = sol[nm:]  # OSQP sign convention: P z + q + A' y = 0
        self.hits += 1
        return True
