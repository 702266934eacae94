"""Back-end-neutral sparse QP interface (qpsolvers style: one adapter per back end).

The QP is   min 0.5 z^T P z + q^T z   s.t.   l <= A z <= u with P (n, n) and A (m, n) scipy CSC
matrices of FIXED sparsity. Only the data arrays (``Px``, ``Ax``) and the vectors q, l, u change
between solves. Adapters return a :class:`QPResult` with canonical status strings.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from gpmpc.errors import ConfigError

# Canonical status vocabulary shared by every back end.
SOLVED = "solved"
SOLVED_INACCURATE = "solved_inaccurate"
PRIMAL_INFEASIBLE = "primal_infeasible"
PRIMAL_INFEASIBLE_INACCURATE = "primal_infeasible_inaccurate"
DUAL_INFEASIBLE = "dual_infeasible"
DUAL_INFEASIBLE_INACCURATE = "dual_infeasible_inaccurate"
MAX_ITER_REACHED = "max_iter_reached"
TIME_LIMIT_REACHED = "time_limit_reached"
NON_CONVEX = "non_convex"
INTERRUPTED = "interrupted"
UNSOLVED = "unsolved"


@dataclass
class QPResult:
    """Outcome of one QP solve.

    x: (n,) primal solution, y: (m,) constraint multipliers (both copies owned by the caller),
    status: canonical status string (see module constants), status_raw: the back end's own code,
    iterations: solver iterations, solve_ms / setup_ms / update_ms: back-end timings [ms] of the
    last solve / setup / data update, wall_ms: wall-clock time of the solve call measured in Python
    [ms], obj: objective value 0.5 z^T P z + q^T z (nan when not solved).
    """

    x: np.ndarray
    y: np.ndarray
    status: str
    status_raw: int
    iterations: int
    solve_ms: float
    setup_ms: float
    update_ms: float
    wall_ms: float
    obj: float

    @property
    def solved(self) -> bool:
        """True for ``solved`` only (``solved_inaccurate`` is not included)."""
        return self.status == SOLVED


class QPBackend(ABC):
    """A sparse QP solver with fixed sparsity, data updates and warm starts."""

    name: str = "abstract"

    @abstractmethod
    def setup(self, P: sp.csc_matrix, q: np.ndarray, A: sp.csc_matrix, l: np.ndarray, u: np.ndarray) -> float:
        """Set the problem up. P must be the UPPER triangle of the Hessian (CSC). Returns elapsed
        ms."""

    @abstractmethod
    def update(
        self,
        *,
        q: np.ndarray | None = None,
        l: np.ndarray | None = None,
        u: np.ndarray | None = None,
        Px: np.ndarray | None = None,
        Ax: np.ndarray | None = None,
    ) -> float:
        """Replace vectors and/or CSC data arrays (sparsity of setup()). Returns elapsed ms."""

    @abstractmethod
    def warm_start(self, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        """Set the primal (n,) and/or dual (m,) starting point of the next solve."""

    @abstractmethod
    def solve(self) -> QPResult:
        """Solve the current problem; never raises for infeasible/unsolved problems (see
        ``status``)."""

    def bind_arrays(
        self, q: np.ndarray, Px: np.ndarray, Ax: np.ndarray, l: np.ndarray, u: np.ndarray, x: np.ndarray, y: np.ndarray
    ) -> None:
        """Name the caller's data arrays (q, the CSC data Px, Ax), bound vectors l, u and warm start x, y, updated in
        place between calls, that :meth:`update_bound` and :meth:`solve_feedback` read (back ends with a C path
        read them there)."""
        self._bound_arrays = (q, Px, Ax, l, u, x, y)

    def update_bound(self, *, q: bool = False, Px: bool = False, Ax: bool = False) -> float:
        """update() with the bound arrays named True (changed since the last call). Returns elapsed ms."""
        bq, bP, bA = self._bound_arrays[:3]
        return self.update(q=bq if q else None, Px=bP if Px else None, Ax=bA if Ax else None)

    def solve_feedback(self) -> QPResult:
        """update(l, u), warm_start(x, y) and solve() on the arrays of :meth:`bind_arrays`; ``update_ms`` of the
        result is the time of the first two."""
        l, u, x, y = self._bound_arrays[3:]
        t0 = time.perf_counter()
        self.update(l=l, u=u)
        self.warm_start(x=x, y=y)
        data_ms = (time.perf_counter() - t0) * 1e3
        res = self.solve()
        res.update_ms = data_ms
        return res


def make_qp_backend(name: str = "osqp", settings: Mapping | None = None) -> QPBackend:
    """Create the adapter called ``name`` with back-end ``settings``: ``"osqp"``, ``"hpipm"`` (HPIPM's C API,
    :mod:`gpmpc.ocp.qp.hpipm_native`), ``"hpipm_casadi"`` (HPIPM through CasADi's conic interface,
    :mod:`gpmpc.ocp.qp.hpipm_`) or ``"riccati"`` (our generated Riccati interior-point solver,
    :mod:`gpmpc.ocp.qp.riccati`). All but OSQP also need the OCP layout in ``settings``; RTISolver adds it."""
    if name == "osqp":
        from gpmpc.ocp.qp.osqp_ import OSQPBackend

        return OSQPBackend(settings)
    if name == "hpipm":
        from gpmpc.ocp.qp.hpipm_native import HPIPMNativeBackend

        return HPIPMNativeBackend(settings)
    if name == "hpipm_casadi":
        from gpmpc.ocp.qp.hpipm_ import HPIPMBackend

        return HPIPMBackend(settings)
    if name == "riccati":
        from gpmpc.ocp.qp.riccati import RiccatiBackend

        return RiccatiBackend(settings)
    raise ConfigError("qp.backend", f"unknown QP back end '{name}'", "use 'osqp', 'hpipm', 'hpipm_casadi' or 'riccati'")


__all__ = [
    "QPBackend",
    "QPResult",
    "make_qp_backend",
    "SOLVED",
    "SOLVED_INACCURATE",
    "PRIMAL_INFEASIBLE",
    "PRIMAL_INFEASIBLE_INACCURATE",
    "DUAL_INFEASIBLE",
    "DUAL_INFEASIBLE_INACCURATE",
    "MAX_ITER_REACHED",
    "TIME_LIMIT_REACHED",
    "NON_CONVEX",
    "INTERRUPTED",
    "UNSOLVED",
]
