"""Joint limits shared by controllers and simulators."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpmpc.errors import ConfigError


@dataclass(frozen=True)
class JointLimits:
    """Symmetric-or-not box limits on joint angle q [rad], velocity qd [rad/s], acceleration qdd [rad/s^2]."""

    q_min: np.ndarray
    q_max: np.ndarray
    qd_min: np.ndarray
    qd_max: np.ndarray
    qdd_min: np.ndarray
    qdd_max: np.ndarray

    @property
    def nq(self) -> int:
        return int(self.q_min.shape[0])

    @property
    def x_min(self) -> np.ndarray:
        return np.concatenate([self.q_min, self.qd_min])

    @property
    def x_max(self) -> np.ndarray:
        return np.concatenate([self.q_max, self.qd_max])

    @classmethod
    def symmetric(cls, q_max, qd_max, qdd_max, field: str = "robot.limits") -> JointLimits:
        arrs = {}
        for name, v in (("q_max", q_max), ("qd_max", qd_max), ("qdd_max", qdd_max)):
            a = np.asarray(v, dtype=float).reshape(-1)
            if np.any(~(a > 0)):
                raise ConfigError(
                    f"{field}.{name}",
                    f"limits must be positive, got {a.tolist()}",
                    "give positive magnitudes; the limits are applied as [-max, max]",
                )
            arrs[name] = a
        n = {a.shape[0] for a in arrs.values()}
        if len(n) != 1:
            raise ConfigError(
                field,
                f"q_max, qd_max, qdd_max lengths differ: {[a.shape[0] for a in arrs.values()]}",
                "give one value per joint in each list",
            )
        return cls(-arrs["q_max"], arrs["q_max"], -arrs["qd_max"], arrs["qd_max"], -arrs["qdd_max"], arrs["qdd_max"])
