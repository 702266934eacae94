"""Multiple-shooting OCP: least-squares tracking cost and box bounds (eqs. 3.8, 5.5, 5.9).

    min  sum_{i<N} c (||x_i - r_i||_Q^2 + ||u_i||_R^2 [+ ||y(x_i, u_i, p_i)||_W^2] [+ slack cost_i])
         + ||x_N - r_N||_P^2 [+ ||y_N(x_N, p_N)||_{W_N}^2] [+ slack cost_N]        (5.11)-(5.17)
    s.t. x_{i+1} = F(x_i, u_i[, p_i]),  x_0 = x0,
         x_min + m_i <= x_i <= x_max - m_i  (i = 1..N),   u_min <= u_i <= u_max  (i = 0..N-1)
         h_min <= h(x_i, u_i[, p_i]) <= h_max  (i = 0..N-1, optional, hard or soft (5.16)-(5.17))

where the bound margins m_i (N+1, nx) >= 0 come from an optional hook evaluated on the linearisation
trajectory (chance-constraint tightening, eq. 4.51); stage 0 is fixed by x0 and never bounded. The
optional nonlinear least-squares residual y (e.g. the forward-dynamics acceleration of the NMPC
(5.6a)) enters the QP through its Gauss-Newton approximation (eq. 3.15). p_i (n_p,) are per-stage
parameters given to RTISolver.prepare (row i of an (N+1, n_p) array; row N is the terminal stage).
Path constraints h apply at stages 0..N-1; a state-only constraint on stage 0 is fixed by x0 (make it
soft), and x_N is not constrained by h (use the x box for the terminal state).

c = ``stage_scale`` is the cost scaling of the stages 0..N-1 (every stage term, slack penalties of stage-i
constraints included); the terminal stage N keeps scaling 1. acados' least-squares cost module does exactly this
with its default cost scaling [t_s, ..., t_s, 1]: c = t_s reproduces a controller tuned in acados (the thesis'
weights), c = 1 uses the weights as written (see :data:`COST_CONVENTIONS`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.ocp.problem_checks import _bounds, _weight

#: How the weights of a tuning enter the OCP: "acados" (stage terms x t_s, terminal x 1, as acados' default cost
#: scaling and the thesis' solver) or "as_written" (every term with its weight as written).
COST_CONVENTIONS = ("acados", "as_written")


def stage_cost_scale(convention: str, ts: float, field: str = "cost_convention") -> float:
    """The OCP's ``stage_scale`` of a cost convention (:data:`COST_CONVENTIONS`) at sampling time ts [s]."""
    if str(convention) not in COST_CONVENTIONS:
        raise ConfigError(
            field,
            f"unknown cost convention {convention!r}",
            f"use one of {list(COST_CONVENTIONS)} (acados: stage costs x t_s, terminal x 1, as the thesis' solver)",
        )
    return float(ts) if str(convention) == "acados" else 1.0


#: Margin hook: a casadi.Function (X (nx, N+1), U (nu, N)) -> margins (nx, N+1) [columns = stages],
#: or a Python callable (x (N+1, nx), u (N, nu)) -> margins (N+1, nx). Margins must be >= 0.
MarginHook = ca.Function | Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class StagewiseMargins:
    """A casadi margin hook split as margin_fn(X, U) = recursion(stage.map(N)(X[:, :N], U)).

    stage: casadi.Function (x (nx,1), u (nu,1)) -> t (n_t,1), the per-stage terms (e.g. GP variance and mean
    Jacobian); recursion: casadi.Function T (n_t, N) -> margins (nx, N+1). With it the fused preparation of
    large stages evaluates the terms inside the one stage function (sharing subexpressions with the dynamics
    linearisation, e.g. the GP kernel values) and runs only the recursion on the stacked terms.
    """

    stage: ca.Function
    recursion: ca.Function

    def padded(self, nx: int, nu: int, N: int) -> StagewiseMargins:
        """The split for the state [x; v] (v of size nu, zero margins), as margin_fn is padded by input-rate
        augmentation."""
        sym = ca.MX if self.stage.is_a("MXFunction") else ca.SX
        xa, u = sym.sym("xa", nx + nu), sym.sym("u", self.stage.size_in(1)[0])
        stage = ca.Function("margin_stage_rate", [xa, u], self.stage.call([xa[:nx], u]))
        rsym = ca.MX if self.recursion.is_a("MXFunction") else ca.SX
        T = rsym.sym("T", self.recursion.size_in(0))
        padded = ca.vertcat(self.recursion.call([T])[0], rsym.zeros(nu, N + 1))
        return StagewiseMargins(stage, ca.Function("margin_recursion_rate", [T], [padded]))


@dataclass
class OCP:
    """Problem data (numpy at the edges, CasADi for the dynamics).

    N: horizon (>= 1); nx, nu: state/input sizes; F: discrete dynamics casadi.Function (x (nx,1), u
    (nu,1)) -> x_next (nx,1) (first output used); affine: True when F is affine in (x, u) (constant
    Jacobians, no re-linearisation); Q (nx,nx), R (nu,nu), P (nx,nx): symmetric weights (Q, P PSD, R
    PD); x_min/x_max (nx,), u_min/u_max (nu,): bounds (+-inf allowed); margin_fn: optional
    :data:`MarginHook`; name: prefix for error messages; residual: optional nonlinear
    least-squares residual casadi.Function (x (nx,1), u (nu,1)) -> y (ny,1) of stages 0..N-1 with
    the symmetric PSD weight W (ny, ny) (required with residual); slack_l1, slack_l2: (nx,) >= 0
    linear and quadratic penalties of soft state bounds (eqs. 5.16-5.17): with either given, every
    x box row of stages 1..N gets a slack s >= 0, x_min + m - s <= x <= x_max - m + s, and the QP
    cost l1^T s + 0.5 s^T diag(l2) s (None, None = hard bounds).

    n_p: parameters per stage (default 0). With n_p > 0, F and residual may take p (n_p,1) as 3rd input
    (two-input functions ignore it). terminal_residual: optional casadi.Function (x (nx,1)[, p (n_p,1)])
    -> y_N (nyN,1) with the PSD weight W_N (nyN, nyN). path_constraint: optional casadi.Function
    (x, u[, p]) -> h (nh,1) of stages 0..N-1 with bounds h_min/h_max (nh,) (+-inf allowed; default -inf/
    +inf); h_slack_l1, h_slack_l2: (nh,) >= 0 penalties making every row soft (one slack per row and
    stage, h_min - s <= h <= h_max + s, cost l1^T s + 0.5 s^T diag(l2) s; None, None = hard).
    stage_scale: > 0 factor of every stage (0..N-1) term, see the module docstring; the ``*_stage`` properties and
    :meth:`slack_penalties` give the scaled weights every consumer uses. margin_cap: in (0, 1], the largest share of
    a state box's half-width a bound margin may take (the tightened box never collapses below (1 - margin_cap) of it).
    """

    N: int
    nx: int
    nu: int
    F: ca.Function
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    x_min: np.ndarray
    x_max: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    affine: bool = False
    margin_fn: MarginHook | None = None
    name: str = field(default="ocp")
    residual: ca.Function | None = None
    W: np.ndarray | None = None
    slack_l1: np.ndarray | None = None
    slack_l2: np.ndarray | None = None
    n_p: int = 0
    terminal_residual: ca.Function | None = None
    W_N: np.ndarray | None = None
    path_constraint: ca.Function | None = None
    h_min: np.ndarray | None = None
    h_max: np.ndarray | None = None
    h_slack_l1: np.ndarray | None = None
    h_slack_l2: np.ndarray | None = None
    margin_stages: StagewiseMargins | None = None
    stage_scale: float = 1.0
    margin_cap: float = 0.9

    def __post_init__(self) -> None:
        p = self.name
        for attr, hi, fix in (("stage_scale", np.inf, "1 or t_s (acados)"), ("margin_cap", 1.0, "e.g. 0.9")):
            v = getattr(self, attr)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float | np.number)
                or not (0 < v <= hi and np.isfinite(v))
            ):
                raise ConfigError(f"{p}.{attr}", f"must be a number in (0, {hi}], got {v!r}", fix)
            setattr(self, attr, float(v))
        for attr in ("N", "nx", "nu"):
            v = getattr(self, attr)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ConfigError(f"{p}.{attr}", f"must be an integer >= 1, got {v!r}", "give a positive integer")
            setattr(self, attr, int(v))
        if isinstance(self.n_p, bool) or not isinstance(self.n_p, int | np.integer) or self.n_p < 0:
            raise ConfigError(f"{p}.n_p", f"must be an integer >= 0, got {self.n_p!r}", "e.g. n_p: 0")
        self.n_p = int(self.n_p)
        self._check_dynamics()
        self.Q = _weight(self.Q, self.nx, f"{p}.Q", definite=False)
        self.R = _weight(self.R, self.nu, f"{p}.R", definite=True)
        self.P = _weight(self.P, self.nx, f"{p}.P", definite=False)
        self.x_min, self.x_max = _bounds(self.x_min, self.x_max, self.nx, f"{p}.x_min", f"{p}.x_max")
        self.u_min, self.u_max = _bounds(self.u_min, self.u_max, self.nu, f"{p}.u_min", f"{p}.u_max")
        self.affine = bool(self.affine)
        self._check_margin_fn()
        self._check_residual()
        self._check_terminal_residual()
        self._check_slacks()
        self._check_path_constraint()

    # ---- weights as the QP sees them: stage terms scaled by stage_scale, the terminal by 1 ----
    @property
    def Q_stage(self) -> np.ndarray:
        return self.stage_scale * self.Q

    @property
    def R_stage(self) -> np.ndarray:
        return self.stage_scale * self.R

    @property
    def W_stage(self) -> np.ndarray | None:
        return None if self.W is None else self.stage_scale * self.W

    def slack_penalties(self) -> tuple[np.ndarray, np.ndarray]:
        """(l1, l2), each (N, nx): the soft x-box penalties of stages 1..N (row i-1 = stage i); the stages 1..N-1
        scaled by stage_scale, the terminal stage N by 1 (zeros with hard bounds)."""
        N, nx = self.N, self.nx
        if not self.soft:
            return np.zeros((N, nx)), np.zeros((N, nx))
        scale = np.full((N, 1), self.stage_scale)
        scale[-1] = 1.0
        return scale * self.slack_l1, scale * self.slack_l2

    def h_slack_penalties(self) -> tuple[np.ndarray, np.ndarray]:
        """(l1, l2), each (N, nh): the soft path-constraint penalties of stages 0..N-1, scaled by stage_scale."""
        N, nh = self.N, self.nh
        if not self.h_soft:
            return np.zeros((N, nh)), np.zeros((N, nh))
        return (
            np.tile(self.stage_scale * self.h_slack_l1, (N, 1)),
            np.tile(self.stage_scale * self.h_slack_l2, (N, 1)),
        )

    @property
    def soft(self) -> bool:
        """True when the state bounds are soft (slack penalties given)."""
        return self.slack_l1 is not None or self.slack_l2 is not None

    def _check_slacks(self, attrs: tuple[str, str] = ("slack_l1", "slack_l2"), n: int | None = None) -> None:
        n = self.nx if n is None else n
        if all(getattr(self, a) is None for a in attrs):
            return
        for attr in attrs:
            v = getattr(self, attr)
            a = np.zeros(n) if v is None else np.asarray(v, dtype=float).reshape(-1)
            if a.size == 1:
                a = np.full(n, float(a[0]))
            if a.shape != (n,) or not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ConfigError(
                    f"{self.name}.{attr}",
                    f"needs {n} finite non-negative penalties (or one scalar)",
                    "e.g. slack_l1: 1.0e3, slack_l2: 1.0e4",
                )
            setattr(self, attr, a)
        if not np.any(getattr(self, attrs[0]) + getattr(self, attrs[1]) > 0):
            raise ConfigError(f"{self.name}.{attrs[0]}", "all slack penalties are zero", "give positive penalties")

    @property
    def nh(self) -> int:
        """Rows of the path constraint h (0 without one)."""
        return 0 if self.path_constraint is None else int(self.path_constraint.size1_out(0))

    @property
    def h_soft(self) -> bool:
        """True when the path constraints are soft (slack penalties given)."""
        return self.h_slack_l1 is not None or self.h_slack_l2 is not None

    def _check_path_constraint(self) -> None:
        h, fld = self.path_constraint, f"{self.name}.path_constraint"
        if h is None:
            for a in ("h_min", "h_max", "h_slack_l1", "h_slack_l2"):
                if getattr(self, a) is not None:
                    raise ConfigError(f"{self.name}.{a}", "given without a path_constraint", f"drop {a}")
            return
        self._check_stage_fn(h, fld, ("x", "u"), "h")
        nh = self.nh
        lo = np.full(nh, -np.inf) if self.h_min is None else self.h_min
        hi = np.full(nh, np.inf) if self.h_max is None else self.h_max
        self.h_min, self.h_max = _bounds(lo, hi, nh, f"{self.name}.h_min", f"{self.name}.h_max")
        self._check_slacks(("h_slack_l1", "h_slack_l2"), nh)

    def _check_stage_fn(self, f, fld: str, names: tuple[str, ...], out: str) -> None:
        """f must be a casadi.Function of (names...) or, with n_p > 0, (names..., p), one column output."""
        sizes = {"x": self.nx, "u": self.nu}
        k = len(names)
        sig = ", ".join(names)
        arities = (k, k + 1) if self.n_p else (k,)
        if not isinstance(f, ca.Function) or f.n_in() not in arities or f.n_out() < 1:
            extra = f" or ({sig}, p)" if self.n_p else ""
            raise ConfigError(
                fld,
                f"must be a casadi.Function ({sig}){extra} -> {out}",
                f"e.g. casadi.Function('{out}', [{sig}], [expr])",
            )
        want = [(sizes[nm], 1) for nm in names] + ([(self.n_p, 1)] if f.n_in() > k else [])
        got = [f.size_in(j) for j in range(f.n_in())]
        if got != want or f.size2_out(0) != 1:
            raise ConfigError(fld, f"input shapes {got}, expected {want}, output a column", "fix shapes")

    @property
    def ny(self) -> int:
        """Size of the nonlinear least-squares residual (0 without one)."""
        return 0 if self.residual is None else int(self.residual.size1_out(0))

    def _check_residual(self) -> None:
        r, fld = self.residual, f"{self.name}.residual"
        if r is None:
            if self.W is not None:
                raise ConfigError(f"{self.name}.W", "given without a residual", "drop W or add residual")
            return
        self._check_stage_fn(r, fld, ("x", "u"), "y")
        if self.W is None:
            raise ConfigError(f"{self.name}.W", "missing residual weight", "give W (ny, ny)")
        self.W = _weight(self.W, self.ny, f"{self.name}.W", definite=False)

    @property
    def ny_N(self) -> int:
        """Size of the terminal residual (0 without one)."""
        return 0 if self.terminal_residual is None else int(self.terminal_residual.size1_out(0))

    def _check_terminal_residual(self) -> None:
        r = self.terminal_residual
        if r is None:
            if self.W_N is not None:
                raise ConfigError(f"{self.name}.W_N", "given without a terminal_residual", "drop W_N")
            return
        self._check_stage_fn(r, f"{self.name}.terminal_residual", ("x",), "y_N")
        if self.W_N is None:
            raise ConfigError(f"{self.name}.W_N", "missing terminal residual weight", "give W_N (nyN, nyN)")
        self.W_N = _weight(self.W_N, self.ny_N, f"{self.name}.W_N", definite=False)

    def _check_dynamics(self) -> None:
        f, fld = self.F, f"{self.name}.F"
        if not isinstance(f, ca.Function):
            raise ConfigError(
                fld,
                f"must be a casadi.Function, got {type(f).__name__}",
                "wrap the dynamics as casadi.Function('F', [x, u], [x_next])",
            )
        arities = (2, 3) if self.n_p else (2,)
        if f.n_in() not in arities or f.n_out() < 1:
            raise ConfigError(
                fld,
                f"needs inputs (x, u[, p if n_p > 0]) and output x_next, has {f.n_in()} in/{f.n_out()} out",
                "define F(x, u) -> x_next (or F(x, u, p) with n_p > 0)",
            )
        if f.n_out() >= 3 and (f.size_out(1), f.size_out(2)) != ((self.nx, self.nx), (self.nx, self.nu)):
            raise ConfigError(
                fld,
                f"Jacobian outputs have shapes {f.size_out(1)}, {f.size_out(2)}",
                f"return (x_next, A ({self.nx}, {self.nx}), B ({self.nx}, {self.nu})) or x_next only",
            )
        got = tuple(f.size_in(j) for j in range(f.n_in())) + (f.size_out(0),)
        want = ((self.nx, 1), (self.nu, 1)) + (((self.n_p, 1),) if f.n_in() == 3 else ()) + ((self.nx, 1),)
        if got != want:
            raise ConfigError(
                fld, f"shapes (x, u, x_next) are {got}, expected {want}", "use column vectors of sizes nx, nu, nx"
            )

    def _check_margin_fn(self) -> None:
        h = self.margin_fn
        fld = f"{self.name}.margin_fn"
        if self.margin_stages is not None and not isinstance(h, ca.Function):
            raise ConfigError(
                f"{self.name}.margin_stages",
                "needs a casadi margin_fn (the whole-horizon form of the same margins)",
                "pass margin_fn=casadi.Function or margin_stages=None",
            )
        if h is None:
            return
        if isinstance(h, ca.Function):
            want_in = ((self.nx, self.N + 1), (self.nu, self.N))
            if h.n_in() != 2 or (h.size_in(0), h.size_in(1)) != want_in or h.size_out(0) != (self.nx, self.N + 1):
                raise ConfigError(
                    fld,
                    "casadi margin function must map X (nx, N+1), U (nu, N) -> (nx, N+1)",
                    "build it over the whole horizon with stages as columns",
                )
        elif not callable(h):
            raise ConfigError(
                fld,
                f"must be a casadi.Function or callable, got {type(h).__name__}",
                "pass None to disable bound tightening",
            )
        sm = self.margin_stages
        if sm is None:
            return
        fld = f"{self.name}.margin_stages"
        n_t = sm.stage.size_out(0)[0] if sm.stage.n_out() == 1 else -1
        if (
            sm.stage.n_in() != 2
            or (sm.stage.size_in(0), sm.stage.size_in(1)) != ((self.nx, 1), (self.nu, 1))
            or sm.stage.size_out(0)[1] != 1
            or sm.recursion.size_in(0) != (n_t, self.N)
            or sm.recursion.size_out(0) != (self.nx, self.N + 1)
        ):
            raise ConfigError(
                fld,
                "stage must map x (nx,1), u (nu,1) -> t (n_t,1) and recursion T (n_t, N) -> margins (nx, N+1)",
                "build it with gpmpc.control.chance.stagewise_margins",
            )
