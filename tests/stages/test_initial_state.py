"""The state a run starts from, refused outside the robot's joint limits."""

import numpy as np
import pytest

from gpmpc.errors import ConfigError
from gpmpc.stages import common
from gpmpc.stages.initial_state import checked_initial_state, initial_state
from tests.conftest import compose_cfg


@pytest.mark.parametrize(
    "override, field",
    [("experiment.q0_deg=[1000,0]", "experiment.q0_deg"), ("experiment.qd0=[1e6,0]", "experiment.qd0")],
)
def test_a_start_outside_the_joint_limits_is_refused(override, field):
    cfg = compose_cfg(["experiment=planar2_train", override])
    robot = common.build_robot(cfg)
    with pytest.raises(ConfigError) as err:
        checked_initial_state(cfg, robot.limits)
    assert err.value.field == field and "joint 1" in str(err.value)
    ok = compose_cfg(["experiment=planar2_train"])
    q0, qd0 = checked_initial_state(ok, robot.limits)
    assert np.array_equal(q0, initial_state(ok, 2)[0])
