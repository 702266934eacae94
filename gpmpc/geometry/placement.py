"""A frame placement given in the config as a position and Euler ZYX angles, validated once for every user."""

from __future__ import annotations

import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.geometry.rotations import euler_zyx_to_quat


def placement_from_config(position, rpy_deg, field: str, example: str) -> tuple[np.ndarray, np.ndarray]:
    """Position (3,) [m] and unit quaternion (4,) [w, x, y, z] of ``position`` and ``rpy_deg`` = Euler ZYX
    [roll, pitch, yaw] [deg] (A.1); None reads as zeros. ConfigError naming ``field`` (fix: ``example``) unless
    both are 3 finite numbers."""
    t = np.zeros(3) if position is None else np.asarray(list(position), dtype=float).reshape(-1)
    e = np.zeros(3) if rpy_deg is None else np.asarray(list(rpy_deg), dtype=float).reshape(-1)
    if t.shape != (3,) or e.shape != (3,) or not (np.all(np.isfinite(t)) and np.all(np.isfinite(e))):
        raise ConfigError(
            field, f"needs position (3,) [m] and rpy_deg (3,) [deg], got {t.tolist()} / {e.tolist()}", example
        )
    return t, euler_zyx_to_quat(np.deg2rad(e))
