"""Simulator interface shared by all back ends."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class Measurement:
    """What the controller sees at a sampling instant: joint angles and (noisy) joint velocities."""

    q: np.ndarray
    qd: np.ndarray

    @property
    def x(self) -> np.ndarray:
        return np.concatenate([self.q, self.qd])


class Simulator(Protocol):
    """A simulated robot driven by joint torques held constant over one control period."""

    control_period: float

    def reset(self, q0: np.ndarray, qd0: np.ndarray) -> None: ...

    def step(self, tau: np.ndarray) -> None:
        """Advance one control period with constant torque ``tau``."""

    def measure(self) -> Measurement:
        """Sample the sensors (velocity noise added here)."""

    @property
    def true_state(self) -> np.ndarray:
        """Noise-free state [q, qd]."""
