"""Linear MPC on the feedback-linearised arm (eq. 5.5) with a Riccati terminal cost (3.7)."""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import numpy as np

from gpmpc.control.base import RTIController
from gpmpc.control.cost_options import apply_cost_options, configure_cost_options
from gpmpc.control.double_integrator import double_integrator
from gpmpc.control.riccati import lqr_gain
from gpmpc.errors import ConfigError, NumericalError
from gpmpc.ocp.problem import OCP, stage_cost_scale
from gpmpc.ocp.rti import RTISolver
from gpmpc.robots.limits import JointLimits


def _fld(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def per_joint(values, nq: int, field: str, *, positive: bool = False) -> np.ndarray:
    """Per-joint weight list (list/tuple/ndarray/OmegaConf ListConfig) -> (nq,) float array,
    validated."""
    if isinstance(values, str | bytes) or not hasattr(values, "__iter__"):
        raise ConfigError(field, f"expected a list of {nq} numbers, got {values!r}", f"e.g. {field}: {[1.0] * nq}")
    try:
        a = np.asarray(list(values), dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ConfigError(field, f"not a list of numbers: {values!r}", f"e.g. {field}: {[1.0] * nq}") from exc
    if a.shape != (nq,):
        raise ConfigError(
            field, f"has {a.shape[0]} entries, expected one per joint ({nq})", f"e.g. {field}: {[1.0] * nq}"
        )
    if not np.all(np.isfinite(a)):
        raise ConfigError(field, "contains non-finite values", "use finite weights")
    if positive and np.any(a <= 0):
        raise ConfigError(field, f"weights must be > 0, got {a.tolist()}", "use strictly positive input weights")
    if np.any(a < 0):
        raise ConfigError(field, f"weights must be >= 0, got {a.tolist()}", "use non-negative weights")
    return a


def check_horizon_ts(horizon, ts, prefix: str = "") -> tuple[int, float]:
    """Validate N >= 1 (integer) and ts > 0."""
    if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
        raise ConfigError(_fld(prefix, "horizon"), f"must be an integer >= 1, got {horizon!r}", "e.g. horizon: 24")
    try:
        ts_f = float(ts)
    except (TypeError, ValueError) as exc:
        raise ConfigError(_fld(prefix, "ts"), f"not a number: {ts!r}", "e.g. ts: 0.01") from exc
    if not (np.isfinite(ts_f) and ts_f > 0):
        raise ConfigError(_fld(prefix, "ts"), f"sampling time must be > 0, got {ts!r}", "e.g. ts: 0.01")
    return int(horizon), ts_f


def tracking_weights(q_weight, qd_weight, r_weight, nq: int, prefix: str = "") -> tuple[np.ndarray, np.ndarray]:
    """Q = diag(q_weight ++ qd_weight) (2nq, 2nq), R = diag(r_weight) (nq, nq) of (5.5a)."""
    q = per_joint(q_weight, nq, _fld(prefix, "q_weight"))
    qd = per_joint(qd_weight, nq, _fld(prefix, "qd_weight"))
    r = per_joint(r_weight, nq, _fld(prefix, "r_weight"), positive=True)
    return np.diag(np.concatenate([q, qd])), np.diag(r)


def terminal_weight(
    terminal, A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, prefix: str = ""
) -> tuple[np.ndarray, np.ndarray | None]:
    """Terminal weight P and the LQR gain K (None unless terminal == "riccati").

    terminal: "riccati" (P from the DARE (3.7) with the weights Q, R as given, the unconstrained infinite-horizon
    cost), or the terminal weight itself: a list of nx diagonal entries or an (nx, nx) symmetric PSD matrix. An
    ill-posed Riccati equation (e.g. a joint without angle weight) is a ConfigError naming the field.
    """
    fld = _fld(prefix, "terminal")
    nx = Q.shape[0]
    if isinstance(terminal, str):
        if terminal != "riccati":
            raise ConfigError(fld, f"unknown terminal cost '{terminal}'", "use 'riccati' or a list of nx weights")
        try:
            K, P = lqr_gain(A, B, Q, R)
        except NumericalError as exc:
            raise ConfigError(
                fld,
                f"the Riccati terminal cost (3.7) cannot be computed: {exc.problem}",
                f"{exc.fix}; e.g. {fld}={[1.0e3] * nx} (diagonal weights)",
            ) from None
        return P, K
    try:
        P = np.asarray([list(r) if hasattr(r, "__iter__") else r for r in terminal], dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(fld, f"not a weight: {terminal!r}", "use 'riccati' or a list of nx weights") from exc
    if P.ndim == 1:
        if P.shape != (nx,) or np.any(P < 0) or not np.all(np.isfinite(P)):
            raise ConfigError(
                fld,
                f"needs {nx} non-negative finite diagonal weights, got {P.tolist()}",
                "use 'riccati' or a list of nx weights",
            )
        return np.diag(P), None
    if (
        P.shape != (nx, nx)
        or not np.all(np.isfinite(P))
        or not np.allclose(P, P.T)
        or np.linalg.eigvalsh(0.5 * (P + P.T)).min() < -1e-12 * max(1.0, np.abs(P).max())
    ):
        raise ConfigError(fld, f"must be a symmetric PSD ({nx}, {nx}) matrix", "use 'riccati' or a list")
    return 0.5 * (P + P.T), None


_LIMIT_FIELDS = ("q_min", "q_max", "qd_min", "qd_max", "qdd_min", "qdd_max")


def check_limits(limits, prefix: str = "") -> JointLimits:
    """JointLimits as given, or rebuilt from a mapping with its six fields (hydra's ``instantiate``
    turns a JointLimits keyword argument into a DictConfig)."""
    fld = _fld(prefix, "limits")
    if isinstance(limits, JointLimits):
        return limits
    get = limits.get if hasattr(limits, "get") else None
    if get is None or any(get(k) is None for k in _LIMIT_FIELDS):
        raise ConfigError(
            fld,
            f"expected JointLimits, got {type(limits).__name__}",
            "build it with JointLimits.symmetric(q_max, qd_max, qdd_max)",
        )
    arrs = {k: np.asarray(list(get(k)), dtype=float).reshape(-1) for k in _LIMIT_FIELDS}
    nq = arrs["q_min"].shape[0]
    if nq < 1 or any(a.shape != (nq,) for a in arrs.values()):
        raise ConfigError(fld, "limit vectors have different lengths", "give one value per joint")
    for lo, hi in (("q_min", "q_max"), ("qd_min", "qd_max"), ("qdd_min", "qdd_max")):
        if np.any(np.isnan(arrs[lo])) or np.any(np.isnan(arrs[hi])) or np.any(arrs[lo] > arrs[hi]):
            raise ConfigError(f"{fld}.{lo}", f"must be <= {hi} and not NaN", "check the limits")
    return JointLimits(**arrs)


class LinearMPC(RTIController):
    """Linear MPC (5.5) on x = [q, qd], u = joint acceleration qdd (feedback linearisation
    (5.1)-(5.2)).

    limits: joint limits (x box on stages 1..N, u box = qdd limits); ts: sampling time [s]; horizon:
    N; q_weight, qd_weight, r_weight: per-joint weights (Q = diag(q ++ qd), R = diag(r)); terminal:
    "riccati" (default, DARE (3.7)) or the terminal weight; qp: OSQP settings (see RTISolver);
    qp_solver: QP back end, "osqp" (default here; the configs choose "riccati"), "riccati" (our generated Riccati
    interior-point solver), "hpipm" (HPIPM's C API) or "hpipm_casadi" (HPIPM through CasADi);
    hpipm: interior-point settings (see :data:`gpmpc.ocp.qp.riccati.DEFAULT_RICCATI_SETTINGS`), used by the last
    three; codegen: code-generation settings of the linearisation (see :func:`gpmpc.ocp.codegen.codegen_settings`,
    None = CasADi VM); soft_state: None (hard state bounds, default) or {l1, l2} slack penalties
    (5.16)-(5.17) of soft state bounds; jerk_weight: None or (nu,) S of the jerk cost by input-rate
    augmentation (§5.1.2); task_space: None (joint-space tracking) or {pose_weight (6,), terminal_scale} of the
    pose-error cost (5.14) with the prior ``kinematics`` (see gpmpc/control/cost_options.py);
    unconstrained_first: solve the equality-constrained problem first and skip the QP solver when no bound is
    active (exact; joint space only, see :mod:`gpmpc.ocp.eq_presolve`); cost_convention: "as_written" (default) or
    "acados" (every stage term x t_s, the terminal x 1, as the thesis' solver; :data:`gpmpc.ocp.problem.
    COST_CONVENTIONS`); field_prefix: prefix of the config field names in errors (e.g. "controller.mpc").

    The Riccati terminal weight is the DARE (3.7) of Q and R as given under either convention (under "acados" the
    terminal is then 1/t_s heavier relative to the stages than the infinite-horizon cost, as in the thesis). In
    task space there is no joint-space terminal: the pose terminal replaces it.

    The dynamics are constant, so one warm-started QP solve per step changes only q (reference) and
    l/u (x0).
    """

    name = "linear_mpc"

    def __init__(
        self,
        *,
        limits: JointLimits,
        ts: float,
        horizon: int,
        q_weight,
        qd_weight,
        r_weight,
        terminal="riccati",
        qp: Mapping | None = None,
        qp_solver: str = "osqp",
        hpipm: Mapping | None = None,
        codegen: Mapping | None = None,
        soft_state: Mapping | None = None,
        jerk_weight=None,
        task_space: Mapping | None = None,
        kinematics=None,
        unconstrained_first: bool = True,
        cost_convention: str = "as_written",
        field_prefix: str = "",
    ) -> None:
        init_joint_space(
            self,
            limits,
            ts,
            horizon,
            qp_solver,
            soft_state,
            field_prefix,
            cost_convention=cost_convention,
            jerk_weight=jerk_weight,
            task_space=task_space,
            kinematics=kinematics,
        )
        if not isinstance(unconstrained_first, bool):
            raise ConfigError(
                _fld(field_prefix, "unconstrained_first"),
                f"must be true or false, got {unconstrained_first!r}",
                "true: skip the QP solver when no bound is active",
            )
        feedback_linearised_weights(self, q_weight, qd_weight, r_weight, terminal, field_prefix)
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        F = ca.Function("double_integrator", [x, u], [ca.mtimes(ca.DM(self.A), x) + ca.mtimes(ca.DM(self.B), u)])
        self.solver = RTISolver(
            tracking_ocp(self, F, affine=True, field_prefix=field_prefix),
            backend_settings(self.qp_solver, qp, hpipm, field_prefix),
            codegen=codegen,
            unconstrained_first=unconstrained_first,
        )


def init_joint_space(
    ctrl,
    limits,
    ts,
    horizon,
    qp_solver,
    soft_state,
    field_prefix: str,
    *,
    cost_convention: str = "as_written",
    **cost_options,
) -> None:
    """Validate and set what every joint-space controller holds: limits, t_s, N, QP back end, slack penalties,
    the sizes nq, nx = 2 nq (x = [q, qd]), nu = nq, the cost convention (``cost_convention``, ``stage_scale``: the
    factor of every stage term, :func:`gpmpc.ocp.problem.stage_cost_scale`) and the optional cost terms
    (``cost_options``: jerk_weight, task_space, kinematics; see
    :func:`gpmpc.control.cost_options.configure_cost_options`)."""
    ctrl.limits = check_limits(limits, field_prefix)
    ctrl.qp_solver = check_qp_solver(qp_solver, field_prefix)
    ctrl.slack_l1, ctrl.slack_l2 = soft_penalties(soft_state, field_prefix)
    ctrl.horizon, ctrl.ts = check_horizon_ts(horizon, ts, field_prefix)
    ctrl.stage_scale = stage_cost_scale(cost_convention, ctrl.ts, _fld(field_prefix, "cost_convention"))
    ctrl.cost_convention = str(cost_convention)
    nq = ctrl.limits.nq
    ctrl.nq, ctrl.nx, ctrl.nu = nq, 2 * nq, nq
    configure_cost_options(ctrl, field_prefix=field_prefix, **cost_options)


def check_no_joint_tracking(ctrl, Q: np.ndarray, prefix: str = "") -> None:
    """A task-space controller's cost is the pose error (5.14/5.15): its joint-space tracking weights must be zero
    (its state reference is unweighted zeros)."""
    if ctrl.task is not None and np.any(Q != 0):
        raise ConfigError(
            _fld(prefix, "q_weight"),
            "a task-space cost (task_space set) replaces the joint-space "
            f"tracking, but the joint weights are {np.diag(Q).tolist()}",
            "set tuning.q_weight and tuning.qd_weight to zeros, or task_space: null for joint space",
        )


def feedback_linearised_weights(ctrl, q_weight, qd_weight, r_weight, terminal, prefix: str = "") -> None:
    """Set Q, R (5.5a), the double integrator A, B (5.3)-(5.4) and the terminal weight P with the LQR gain K of a
    feedback-linearised controller. Joint space: P from ``terminal`` (the Riccati equation (3.7) of the weights as
    given); task space: no joint-space terminal (P = 0, K = None), the pose terminal P = terminal_scale Q_pose
    replaces it (§6.2.2.1)."""
    nq = ctrl.nq
    ctrl.Q, ctrl.R = tracking_weights(q_weight, qd_weight, r_weight, nq, prefix)
    ctrl.A, ctrl.B = double_integrator(nq, ctrl.ts)  # (5.3)-(5.4)
    if ctrl.task is not None:
        check_no_joint_tracking(ctrl, ctrl.Q, prefix)
        ctrl.P, ctrl.K = np.zeros_like(ctrl.Q), None
        return
    ctrl.P, ctrl.K = terminal_weight(terminal, ctrl.A, ctrl.B, ctrl.Q, ctrl.R, prefix)


def tracking_ocp(
    ctrl,
    F: ca.Function,
    *,
    affine: bool,
    margin_fn=None,
    margin_stages=None,
    margin_cap: float = 0.9,
    field_prefix: str = "",
    n_p: int = 0,
) -> OCP:
    """The joint-space tracking OCP (5.5 / 5.9) of a feedback-linearised controller with weights Q, R, P,
    state box from ``ctrl.limits`` (soft with ``ctrl.slack_l1/l2`` when set) and the acceleration input
    bounded by qdd limits; n_p stage parameters taken by F as its 3rd input (0: none)."""
    lim = ctrl.limits
    ocp = OCP(
        N=ctrl.horizon,
        nx=ctrl.nx,
        nu=ctrl.nu,
        F=F,
        Q=ctrl.Q,
        R=ctrl.R,
        P=ctrl.P,
        x_min=lim.x_min,
        x_max=lim.x_max,
        u_min=lim.qdd_min,
        u_max=lim.qdd_max,
        affine=affine,
        margin_fn=margin_fn,
        margin_stages=margin_stages,
        name=_fld(field_prefix, "ocp") if field_prefix else "ocp",
        slack_l1=getattr(ctrl, "slack_l1", None),
        slack_l2=getattr(ctrl, "slack_l2", None),
        stage_scale=ctrl.stage_scale,
        margin_cap=margin_cap,
        n_p=n_p,
    )
    return apply_cost_options(ctrl, ocp, field_prefix)


QP_SOLVERS = ("osqp", "hpipm", "hpipm_casadi", "riccati")


def soft_penalties(soft_state, prefix: str = "") -> tuple:
    """The ``soft_state`` knob -> (slack_l1, slack_l2) of :class:`~gpmpc.ocp.problem.OCP`: None for
    hard state bounds, or a mapping {l1, l2} (scalars or per-state lists) of eqs. (5.16)-(5.17)."""
    if soft_state is None:
        return None, None
    fld = _fld(prefix, "soft_state")
    if not hasattr(soft_state, "get") or set(map(str, soft_state.keys())) - {"l1", "l2"}:
        raise ConfigError(
            fld,
            f"expected a mapping with l1 and/or l2, got {soft_state!r}",
            "e.g. soft_state: {l1: 1.0e3, l2: 10.0} (null = hard bounds)",
        )

    def vec(v):
        return None if v is None else np.asarray(list(v) if hasattr(v, "__iter__") else [v], float)

    return vec(soft_state.get("l1")), vec(soft_state.get("l2"))


def check_qp_solver(qp_solver, prefix: str = "") -> str:
    """Validate the ``qp_solver`` knob (one of :data:`QP_SOLVERS`)."""
    if str(qp_solver) not in QP_SOLVERS:
        raise ConfigError(
            _fld(prefix, "qp_solver"), f"unknown QP back end {qp_solver!r}", f"use one of {', '.join(QP_SOLVERS)}"
        )
    return str(qp_solver)


def backend_settings(qp_solver: str, qp: Mapping | None, hpipm: Mapping | None, prefix: str) -> dict:
    """RTISolver ``qp_settings`` for the selected back end: the ``qp`` (OSQP) or ``hpipm`` mapping
    plus ``backend``."""
    if qp_solver in ("hpipm", "hpipm_casadi", "riccati"):
        return {**_qp_settings(hpipm, _fld(prefix, "hpipm")), "backend": qp_solver}
    return {**_qp_settings(qp, prefix), "backend": "osqp"}


def _qp_settings(qp: Mapping | None, prefix: str) -> dict:
    if qp is None:
        return {}
    if not isinstance(qp, Mapping) and not hasattr(qp, "items"):
        raise ConfigError(
            _fld(prefix, "qp"),
            f"expected a mapping of solver settings, got {type(qp).__name__}",
            "e.g. qp: {eps_abs: 1e-5}",
        )
    return {str(k): v for k, v in qp.items()}
