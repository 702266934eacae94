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


def test_a_folder_where_the_log_belongs_is_found_before_the_run(tmp_path):
    import errno

    cfg = compose_cfg(["experiment=planar2_test", "controller=linear_mpc", "experiment.duration=600"], tmp_path)
    log = common.evaluation_log_path(cfg)
    log.mkdir(parents=True)
    with pytest.raises(IsADirectoryError) as err:  # at once: a 600 s run would take minutes
        rollout.run_evaluate(cfg)
    assert err.value.errno == errno.EISDIR and err.value.filename == str(log)
