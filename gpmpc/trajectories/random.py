"""Seeded random held-out references (issue 21): a ``kind: random`` trajectory config and a reference seed become the
ordinary trajectory config that the existing builders take, plus the initial state the robot starts in.

Families (``family`` of conf/trajectory/random_*.yaml):

- ``planar_curve``: a random Lissajous (6.2) or trefoil (6.1) closed curve of the planar arm, inside an annulus of
  the reachable workspace (away from the base and from the fully stretched arm), blended (5.18)/(5.23);
- ``fourier``: a random Fourier series of the form (6.4)-(6.5) (UR10e, Table 6.9; space manipulator, Table 6.19),
  each joint's coefficients scaled so that q, qd, qdd stay within ``safety`` x the robot's limits;
- ``pose_curve``: a random 3-D trefoil (6.6) or spatial Lissajous curve (D.1) with a fixed orientation
  (:mod:`gpmpc.trajectories.random_pose`).

Every reference starts where the robot starts, at rest: the initial joint angles are the reference at t = 0 (the
Fourier centre, the inverse kinematics of the curve's first point), and the exponential blend (5.21), whose rate is
zero at t = 0, ramps the reference velocity up from zero. A draw is accepted only when the reference the existing
builder makes from it keeps ``safety`` x the limits on a dense grid (``check_dt`` over ``check_duration``) and
(every ``input_check_dt``) when the simulated plant can follow it within the controllers' input bounds: the
acceleration input u* that makes the TRUE model (friction included) move along the reference under the
controllers' computed-torque law tau = ID_prior(q, qd, u) (5.2), u* = FD_prior(q, qd, ID_true(q, qd, qdd_ref)),
keeps ``safety`` x the qdd limits too (:func:`within_input_limits`). Without it a reference can ask for more than
any controller may command where the prior and the true model differ most. Measured on the 20 UR10e study seeds
before the check existed: over the 40 s window 8 draws needed |u*| > 10 rad/s^2 on joint 5 (the prior's last link
weighs about twice the true one, Table 6.8), and in the 5 s study runs of 3 of them linear MPC, NMPC and GP-MPC all
held joint 5's input at its bound for 33-100 % of the steps, with 5-20x the other seeds' RMSE. A rejected draw is
redrawn from the same seeded stream (at most ``max_attempts``), so a seed always gives the same reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gpmpc.errors import ConfigError, GpmpcError
from gpmpc.trajectories.blending import require

#: the trajectory kind of a random family config
RANDOM_KIND = "random"
FAMILIES = ("planar_curve", "fourier", "pose_curve")
FIELD = "trajectory"


@dataclass(frozen=True)
class SampledReference:
    """A drawn reference: ``trajectory`` the ordinary trajectory config (a plain dict the existing builders take),
    ``q0`` (nq,) [rad] the initial joint angles (the reference at t = 0; the robot starts there at rest) and
    ``attempts`` how many draws the seed needed."""

    trajectory: dict[str, Any]
    q0: np.ndarray
    attempts: int


def is_random(traj_cfg: Any) -> bool:
    """Whether a trajectory config is a random family (``kind: random``)."""
    return hasattr(traj_cfg, "get") and traj_cfg.get("kind") == RANDOM_KIND


def _get(cfg: Any, key: str, field: str = FIELD) -> Any:
    return require(cfg, key, field)


def interval(cfg: Any, key: str, field: str = FIELD) -> tuple[float, float]:
    """A [low, high] range of the family config (ConfigError naming the field when malformed)."""
    value = _get(cfg, key, field)
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{field}.{key}", f"expected [low, high], got {value!r}", "e.g. [0.1, 0.4]") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise ConfigError(f"{field}.{key}", f"expected finite low <= high, got [{lo}, {hi}]", "e.g. [0.1, 0.4]")
    return lo, hi


def positive(cfg: Any, key: str, field: str = FIELD) -> float:
    value = _get(cfg, key, field)
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{field}.{key}", f"expected a number, got {value!r}", "see conf/trajectory/random_*.yaml"
        ) from None
    if not (np.isfinite(out) and out > 0):
        raise ConfigError(f"{field}.{key}", f"must be > 0, got {out}", "see conf/trajectory/random_*.yaml")
    return out


def check_settings(cfg: Any) -> tuple[float, np.ndarray, int, int | None]:
    """(safety factor, dense check grid t (T,) [s], max attempts, input-check stride (:func:`input_check_stride`))
    of a family config, every knob checked before the first draw."""
    safety = positive(cfg, "safety")
    if safety > 1.0:
        raise ConfigError(f"{FIELD}.safety", f"must be in (0, 1], got {safety}", "e.g. 0.8 of the limits")
    dt, duration = positive(cfg, "check_dt"), positive(cfg, "check_duration")
    attempts = int(_get(cfg, "max_attempts"))
    if attempts < 1:
        raise ConfigError(f"{FIELD}.max_attempts", f"must be >= 1, got {attempts}", "e.g. 200")
    return safety, np.arange(int(np.floor(duration / dt)) + 1) * dt, attempts, input_check_stride(cfg)


def within_limits(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, limits: Any, safety: float) -> bool:
    """Whether joint angles, rates and accelerations (T, nq) keep ``safety`` x the (symmetric) limits."""
    ok_q = np.all(q <= safety * limits.q_max) and np.all(q >= safety * limits.q_min)
    ok_qd = np.all(np.abs(qd) <= safety * np.minimum(limits.qd_max, -limits.qd_min))
    ok_qdd = np.all(np.abs(qdd) <= safety * np.minimum(limits.qdd_max, -limits.qdd_min))
    return bool(ok_q and ok_qd and ok_qdd and np.all(np.isfinite(q)) and np.all(np.isfinite(qd)))


def required_input(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, robot: Any) -> np.ndarray:
    """u* (T, nq) [rad/s^2]: the acceleration input that makes ``robot.true_model`` follow (q, qd, qdd) (T, nq) under
    the computed-torque law tau = ID_prior(q, qd, u) (5.2): u* = FD_prior(q, qd, ID_true(q, qd, qdd))."""
    true, prior = robot.true_model, robot.prior_model
    return np.array(
        [prior.forward_dynamics(a, b, true.inverse_dynamics(a, b, c)) for a, b, c in zip(q, qd, qdd, strict=True)]
    )


def within_input_limits(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, robot: Any, safety: float) -> bool:
    """Whether the input the plant needs along the reference (:func:`required_input`) keeps ``safety`` x the qdd
    limits (the controllers' input bounds)."""
    lim = robot.limits
    u = required_input(q, qd, qdd, robot)
    return bool(np.all(np.isfinite(u)) and np.all(np.abs(u) <= safety * np.minimum(lim.qdd_max, -lim.qdd_min)))


def input_check_stride(cfg: Any) -> int | None:
    """Every how many points of the dense check grid the input check runs (``input_check_dt`` / ``check_dt``,
    rounded; at least 1); None when ``input_check_dt`` is null (no input check)."""
    if "input_check_dt" not in cfg:
        _get(cfg, "input_check_dt")  # the missing-parameter ConfigError
    step = cfg["input_check_dt"]
    if step is None:
        return None
    try:
        step = float(step)
    except (TypeError, ValueError):
        step = float("nan")
    if not (np.isfinite(step) and step > 0):
        raise ConfigError(f"{FIELD}.input_check_dt", f"must be a positive step [s] or null, got {step}", "e.g. 0.05")
    return max(1, int(round(step / positive(cfg, "check_dt"))))


def within_input_check(
    stride: int | None, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, robot: Any, safety: float
) -> bool:
    """:func:`within_input_limits` on every ``stride``-th point of the grid (True when stride is None: no check)."""
    return stride is None or within_input_limits(q[::stride], qd[::stride], qdd[::stride], robot, safety)


def trackable(stride: int | None, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, robot: Any, safety: float) -> bool:
    """The acceptance test of every family: :func:`within_limits` on the dense grid and, where they hold,
    :func:`within_input_check` (``stride`` from :func:`check_settings`)."""
    return within_limits(q, qd, qdd, robot.limits, safety) and within_input_check(stride, q, qd, qdd, robot, safety)


def derivative(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Time derivative (T, d) of samples x (T, d) on the grid t (second-order finite differences)."""
    return np.gradient(x, t, axis=0)


def blending_config(cfg: Any) -> dict[str, Any]:
    """The family's blending (5.18)-(5.24) as a plain dict; it must be exponential (zero rate at t = 0)."""
    blend = cfg.get("blending")
    if blend is None or blend.get("kind") != "exponential":
        raise ConfigError(
            f"{FIELD}.blending",
            "a random reference starts at rest on itself, which needs the exponential blend (zero rate at t = 0)",
            "set blending: {kind: exponential, duration: 2.0, steepness: 2.0}",
        )
    return {"kind": "exponential", "duration": positive(blend, "duration", f"{FIELD}.blending"),
            "steepness": positive(blend, "steepness", f"{FIELD}.blending")}  # fmt: skip


def _rng(seed: Any) -> np.random.Generator:
    try:
        s = int(seed)
    except (TypeError, ValueError):
        raise ConfigError(f"{FIELD}.seed", f"expected an integer, got {seed!r}", "e.g. trajectory.seed=3") from None
    if s < 0:
        raise ConfigError(f"{FIELD}.seed", f"must be >= 0, got {s}", "e.g. trajectory.seed=3")
    return np.random.default_rng([s, 21])  # stream 21: independent of the noise / GP seeds


# ---- planar arm ------------------------------------------------------------------------------------------------
def _draw_planar(cfg: Any, rng: np.random.Generator, blend: dict[str, Any]) -> dict[str, Any]:
    shapes = [str(s) for s in _get(cfg, "shapes")]
    shape = shapes[int(rng.integers(len(shapes)))]
    if shape not in ("lissajous", "trefoil"):
        raise ConfigError(f"{FIELD}.shapes", f"unknown planar shape '{shape}'", "use lissajous and/or trefoil")
    rad = rng.uniform(*interval(cfg, "centre_radius"))
    ang = np.deg2rad(rng.uniform(*interval(cfg, "centre_angle_deg")))
    centre = [float(rad * np.cos(ang)), float(rad * np.sin(ang))]
    p = _get(cfg, shape)
    field = f"{FIELD}.{shape}"
    omega = float(rng.uniform(*interval(p, "omega", field)))
    if shape == "trefoil":
        return {"name": "trefoil", "a": float(rng.uniform(*interval(p, "a", field))), "omega": omega,
                "centre": centre, "blending": blend}  # fmt: skip
    ratios = [float(v) for v in _get(p, "n", field)]
    return {
        "name": "lissajous",
        "a": float(rng.uniform(*interval(p, "a", field))),
        "b": float(rng.uniform(*interval(p, "b", field))),
        "omega": omega,
        "phi": float(rng.uniform(0.0, 2.0 * np.pi)),
        "n": ratios[int(rng.integers(len(ratios)))],
        "centre": centre,
        "blending": blend,
    }


def planar_joint_reference(traj: dict[str, Any], robot: Any, t: np.ndarray) -> np.ndarray | None:
    """The joint state reference (T, 4) the existing planar builder makes of ``traj`` (None: not reachable)."""
    from gpmpc.trajectories.planar import curve_from_config, joint_reference

    try:
        return joint_reference(curve_from_config(_Cfg(traj)), robot.prior_model, t, elbow=robot.ik_elbow)
    except GpmpcError:
        return None


def _sample_planar(cfg: Any, rng: np.random.Generator, robot: Any, q_nominal: np.ndarray) -> SampledReference:
    safety, t, attempts, stride = check_settings(cfg)
    blend = blending_config(cfg)
    r_lo, r_hi = interval(cfg, "radius")
    for attempt in range(1, attempts + 1):
        traj = _draw_planar(cfg, rng, blend)
        from gpmpc.trajectories.planar import curve_from_config

        r = np.linalg.norm(curve_from_config(_Cfg(traj)).position(t), axis=-1)
        if r.min() < r_lo or r.max() > r_hi:
            continue
        x = planar_joint_reference(traj, robot, t)
        if x is None:
            continue
        q, qd = x[:, :2], x[:, 2:]
        if trackable(stride, q, qd, derivative(qd, t), robot, safety):
            return SampledReference(traj, q[0].copy(), attempt)
    raise _exhausted(attempts)


# ---- Fourier series (6.4)-(6.5) ----------------------------------------------------------------------------------
def fourier_joint_reference(traj: dict[str, Any], t: np.ndarray) -> np.ndarray:
    """The blended joint state reference (T, 2 nq) the existing Fourier builder makes of ``traj``."""
    from gpmpc.trajectories.fourier import FourierTrajectory

    return FourierTrajectory.from_config(_Cfg(traj)).joint_state_reference(t)


def _sample_fourier(cfg: Any, rng: np.random.Generator, robot: Any, q_nominal: np.ndarray) -> SampledReference:
    safety, t, attempts, stride = check_settings(cfg)
    blend = blending_config(cfg)
    L = int(_get(cfg, "n_harmonics"))
    if L < 1:
        raise ConfigError(f"{FIELD}.n_harmonics", f"must be >= 1, got {L}", "e.g. 5 (thesis §6.2.1)")
    omega_f = positive(cfg, "omega_f")
    decay = float(_get(cfg, "decay"))
    lo, hi = interval(cfg, "intensity")
    amp_max = positive(cfg, "amplitude_max")
    spread = np.deg2rad(float(_get(cfg, "q0_spread_deg")))
    lim = robot.limits
    nq = lim.nq
    if q_nominal.shape != (nq,):
        raise ConfigError("experiment.q0_deg", f"expected {nq} values, got {q_nominal.shape}", "one per joint")
    for attempt in range(1, attempts + 1):
        q0 = q_nominal + rng.uniform(-spread, spread, nq)
        std = np.arange(1, L + 1, dtype=float) ** -decay
        a, b = rng.normal(size=(nq, L)) * std, rng.normal(size=(nq, L)) * std
        raw = {"name": "random_fourier", "kind": "fourier", "n_harmonics": L, "omega_f": omega_f,
               "q0_deg": np.rad2deg(q0).tolist(), "a": a.tolist(), "b": b.tolist(), "blending": None}  # fmt: skip
        x = fourier_joint_reference(raw, t)
        dev = np.max(np.abs(x[:, :nq] - q0), axis=0)
        qd_peak, qdd_peak = np.max(np.abs(x[:, nq:]), axis=0), np.max(np.abs(derivative(x[:, nq:], t)), axis=0)
        room = np.minimum(safety * lim.q_max - q0, q0 - safety * lim.q_min)
        if np.any(room <= 0):
            continue
        scale = np.min(
            [np.minimum(room, amp_max) / dev, safety * lim.qd_max / qd_peak, safety * lim.qdd_max / qdd_peak], axis=0
        ) * rng.uniform(lo, hi, nq)  # the largest admissible scale per joint, times a drawn intensity
        a, b = a * scale[:, None], b * scale[:, None]
        for _shrink in range(20):  # the blend adds rate and acceleration: shrink until the blended reference fits
            traj = {**raw, "a": a.tolist(), "b": b.tolist(), "blending": blend}
            x = fourier_joint_reference(traj, t)
            q, qd = x[:, :nq], x[:, nq:]
            qdd = derivative(qd, t)
            if not within_limits(q, qd, qdd, lim, safety):
                a, b = 0.9 * a, 0.9 * b
                continue
            if within_input_check(stride, q, qd, qdd, robot, safety):
                return SampledReference(traj, q0, attempt)
            break  # the plant cannot follow this draw within the input bounds: a new draw
    raise _exhausted(attempts)


# ---- dispatch ----------------------------------------------------------------------------------------------------
class _Cfg(dict):
    """A dict with attribute access (the planar builder reads ``cfg.a``), what a DictConfig offers."""

    def __getattr__(self, key: str) -> Any:
        try:
            return self[key]
        except KeyError:
            raise AttributeError(key) from None


def _exhausted(attempts: int) -> ConfigError:
    return ConfigError(
        f"{FIELD}.max_attempts",
        f"no draw of the reference family kept the limits in {attempts} attempts",
        "widen the family's ranges (radius, intensity, amplitudes), lower safety's strictness or raise max_attempts",
    )


def sample_reference(cfg: Any, robot: Any, q_nominal: np.ndarray) -> SampledReference:
    """Draw the reference of ``cfg`` (a ``kind: random`` trajectory config, its ``seed``) for ``robot`` (limits,
    prior model, kinematics). ``q_nominal`` (nq,) [rad]: the experiment's q0 (the centre the Fourier draws spread
    around, the start of the pose curves' inverse kinematics)."""
    if not is_random(cfg):
        raise ConfigError(f"{FIELD}.kind", f"expected '{RANDOM_KIND}', got '{cfg.get('kind')}'", "a random family")
    family = str(_get(cfg, "family"))
    rng = _rng(_get(cfg, "seed"))
    q_nominal = np.asarray(q_nominal, float)
    if family == "planar_curve":
        return _sample_planar(cfg, rng, robot, q_nominal)
    if family == "fourier":
        return _sample_fourier(cfg, rng, robot, q_nominal)
    if family == "pose_curve":
        from gpmpc.trajectories.random_pose import sample_pose

        return sample_pose(cfg, rng, robot, q_nominal)
    raise ConfigError(f"{FIELD}.family", f"unknown random family '{family}'", f"choose one of {list(FAMILIES)}")
