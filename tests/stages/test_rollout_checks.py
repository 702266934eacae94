"""Controller settings the robot cannot serve are config errors before anything is built (gpmpc/stages/rollout.py)."""

from __future__ import annotations

import pytest

from gpmpc.errors import ConfigError
from gpmpc.stages import common, rollout
from tests.conftest import compose_cfg


@pytest.mark.parametrize("controller", ["linear_mpc", "nmpc"])
def test_a_pose_cost_on_a_robot_without_tool_kinematics_names_the_field(tmp_path, controller):
    cfg = compose_cfg(
        [
            "experiment=planar2_test",
            f"controller={controller}",
            "+tuning.task_space={pose_weight: [1, 1, 1, 1, 1, 1], terminal_scale: 1}",
        ],
        tmp_path,
    )
    with pytest.raises(ConfigError, match="controller.mpc.task_space.*no tool-pose kinematics"):
        rollout.build_controller(cfg, common.build_robot(cfg))
