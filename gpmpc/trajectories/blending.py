"""Trajectory blending of thesis §5.2: smooth approach from an initial state/pose to a reference trajectory.

A blend maps time t [s] to the phase s = clip(t / T_b, 0, 1) and a shape beta(s) in [0, 1] with beta(0) = 0 and
beta(1) = 1: logistic (5.19)-(5.20) or third-order exponential (5.21)-(5.22). Positions and joint angles are
blended by linear interpolation (5.18) with rate (5.23); quaternions by SLERP (5.24).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.geometry.rotations import slerp

BLEND_KINDS = ("logistic", "exponential")


def logistic_beta(s: np.ndarray, k: float) -> np.ndarray:
    """Logistic blend beta_l(s) = a / (1 + exp(-k s)) - b (5.19), a, b of (5.20); s (...) in [0, 1], k > 0 [-]."""
    a, b = _logistic_ab(k)
    return a / (1.0 + np.exp(-k * np.asarray(s, float))) - b


def logistic_dbeta_ds(s: np.ndarray, k: float) -> np.ndarray:
    """d beta_l / ds = a k exp(-k s) / (1 + exp(-k s))^2, derivative of (5.19)."""
    a, _ = _logistic_ab(k)
    e = np.exp(-k * np.asarray(s, float))
    return a * k * e / (1.0 + e) ** 2


def _logistic_ab(k: float) -> tuple[float, float]:
    if not k > 0:
        raise ConfigError("blending.steepness", f"logistic steepness k must be > 0, got {k}", "use e.g. k = 10")
    b = (1.0 + np.exp(-k)) / (1.0 - np.exp(-k))  # (5.20)
    return 2.0 * b, b


def exponential_beta(s: np.ndarray, alpha: float) -> np.ndarray:
    """Third-order exponential blend beta_e(s) = c (1 - exp(-(alpha s)^3)) (5.21), c of (5.22); alpha > 0 [-]."""
    c = _exponential_c(alpha)
    return c * (1.0 - np.exp(-((alpha * np.asarray(s, float)) ** 3)))


def exponential_dbeta_ds(s: np.ndarray, alpha: float) -> np.ndarray:
    """d beta_e / ds = 3 c alpha^3 s^2 exp(-(alpha s)^3) (§5.2.1, after 5.23)."""
    c = _exponential_c(alpha)
    s = np.asarray(s, float)
    return 3.0 * c * alpha**3 * s * s * np.exp(-((alpha * s) ** 3))


def _exponential_c(alpha: float) -> float:
    if not alpha > 0:
        raise ConfigError("blending.steepness", f"exponential shape alpha must be > 0, got {alpha}", "use e.g. 2")
    return 1.0 / (1.0 - np.exp(-(alpha**3)))  # (5.22)


class BlendShape(Protocol):
    def beta(self, s: np.ndarray) -> np.ndarray:
        """beta(s) (...) for s (...) in [0, 1]."""

    def dbeta_ds(self, s: np.ndarray) -> np.ndarray:
        """d beta / ds (...)."""


@dataclass(frozen=True)
class LogisticShape:
    """Logistic shape (5.19). ``k``: steepness [-] (thesis gives no value; 10 is our default). Initial rate > 0."""

    k: float = 10.0

    def beta(self, s: np.ndarray) -> np.ndarray:
        return logistic_beta(s, self.k)

    def dbeta_ds(self, s: np.ndarray) -> np.ndarray:
        return logistic_dbeta_ds(s, self.k)


@dataclass(frozen=True)
class ExponentialShape:
    """Third-order exponential shape (5.21). ``alpha``: shape [-] (thesis gives no value; 2 is our default).

    Starts with zero rate; its rate at s = 1 is 3 c alpha^3 exp(-alpha^3) (about 0.008 for alpha = 2).
    """

    alpha: float = 2.0

    def beta(self, s: np.ndarray) -> np.ndarray:
        return exponential_beta(s, self.alpha)

    def dbeta_ds(self, s: np.ndarray) -> np.ndarray:
        return exponential_dbeta_ds(s, self.alpha)


@dataclass(frozen=True)
class Blend:
    """Time blend: s = clip(t / duration, 0, 1), returns beta(s) and beta_dot = dbeta/ds * ds/dt (§5.2.1).

    ``duration``: blending time T_b [s] (>= 0; 0 means no blending, beta = 1).
    """

    shape: BlendShape
    duration: float = 5.0

    def __post_init__(self) -> None:
        if not self.duration >= 0:
            raise ConfigError("blending.duration", f"T_b must be >= 0 s, got {self.duration}", "use e.g. 5.0")

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """beta (T,) [-] and beta_dot (T,) [1/s] at times t (T,) [s]."""
        t = np.asarray(t, float)
        if self.duration == 0.0:
            return np.ones_like(t), np.zeros_like(t)
        s = np.clip(t / self.duration, 0.0, 1.0)
        active = (t >= 0.0) & (t < self.duration)
        beta = np.where(t >= self.duration, 1.0, self.shape.beta(s))
        return beta, np.where(active, self.shape.dbeta_ds(s) / self.duration, 0.0)


def make_blend(kind: str, duration: float, steepness: float | None = None) -> Blend:
    """Blend by name: ``kind`` 'logistic' (steepness = k of 5.19) or 'exponential' (steepness = alpha of 5.21).

    ``duration``: T_b [s]. ``steepness``: None uses the shape's default. Unknown kinds raise ConfigError.
    """
    if kind == "logistic":
        shape: BlendShape = LogisticShape() if steepness is None else LogisticShape(float(steepness))
    elif kind == "exponential":
        shape = ExponentialShape() if steepness is None else ExponentialShape(float(steepness))
    else:
        raise ConfigError("blending.kind", f"unknown blending kind '{kind}'", f"use one of {', '.join(BLEND_KINDS)}")
    return Blend(shape, float(duration))


def blend_from_config(cfg: Any, field: str = "trajectory.blending") -> Blend | None:
    """Blend from a config mapping {kind, duration [s], steepness (optional)}; None if ``cfg`` is None."""
    if cfg is None:
        return None
    kind = require(cfg, "kind", field)
    return make_blend(str(kind), float(require(cfg, "duration", field)), cfg.get("steepness"))


def require(cfg: Any, key: str, field: str) -> Any:
    """``cfg[key]`` of a dict/DictConfig, or ConfigError naming ``field.key``."""
    value = cfg.get(key) if hasattr(cfg, "get") else None
    if value is None:
        raise ConfigError(f"{field}.{key}", "missing parameter", f"set {field}.{key} (see conf/trajectory/*.yaml)")
    return value


def blend_linear(
    t: np.ndarray, start: np.ndarray, target: np.ndarray, target_rate: np.ndarray, blend: Blend
) -> tuple[np.ndarray, np.ndarray]:
    """Linear blend (5.18) and its rate (5.23) of a position or joint trajectory.

    t (T,) [s]; start (d,); target, target_rate (T, d): the desired trajectory and its time derivative.
    Returns value = start + beta (target - start) and rate = beta_dot (target - start) + beta target_rate, (T, d).
    Starting at rest at ``start`` needs target(0) = start or beta_dot(0) = 0 (exponential shape).
    """
    beta, beta_dot = blend(t)
    start, target = np.asarray(start, float), np.asarray(target, float)
    diff = target - start
    return start + beta[:, None] * diff, beta_dot[:, None] * diff + beta[:, None] * np.asarray(target_rate, float)


def blend_orientation(t: np.ndarray, q_start: np.ndarray, q_target: np.ndarray, blend: Blend) -> np.ndarray:
    """SLERP blend (5.24) from unit quaternion q_start (4,) to q_target (4,) or (T, 4) at times t (T,) -> (T, 4).

    Shortest path; the result keeps q_start's sign (it may equal -q_target, the same rotation, once blended).
    """
    beta, _ = blend(t)
    return slerp(np.asarray(q_start, float), np.asarray(q_target, float), beta)
