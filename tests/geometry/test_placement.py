"""Config placements (position + Euler ZYX degrees) shared by the world-frame base, the floating base and PyBullet."""

import numpy as np
import pytest

from gpmpc.errors import ConfigError
from gpmpc.geometry.placement import placement_from_config
from gpmpc.geometry.rotations import quat_to_rotation_matrix


def test_placement_is_the_zyx_rotation_and_none_reads_as_zero():
    t, quat = placement_from_config([0, 0, 1], [90, 0, 0], "robot.base_initial", "")
    np.testing.assert_allclose(t, [0, 0, 1])
    np.testing.assert_allclose(quat_to_rotation_matrix(quat), [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)
    t0, q0 = placement_from_config(None, None, "f", "")
    np.testing.assert_allclose(np.r_[t0, q0], [0, 0, 0, 1, 0, 0, 0])


@pytest.mark.parametrize("position, rpy", [([0, 0], [0, 0, 0]), ([0, 0, 0], [0, np.nan, 0])])
def test_bad_placement_names_the_field(position, rpy):
    with pytest.raises(ConfigError, match="robot.base_in_world"):
        placement_from_config(position, rpy, "robot.base_in_world", "e.g. ...")
