"""Helpers of every stage: progress lines (elapsed time, ETA, why training stopped) and the checked initial state."""

import re

import numpy as np
import pytest

from gpmpc.stages import common
from gpmpc.stages.train import stop_text
from tests.conftest import compose_cfg


def test_progress_line_extrapolates_the_mean_rate(monkeypatch):
    clock = common.ProgressClock()
    monkeypatch.setattr(common.time, "perf_counter", lambda: clock.start + 62.0)
    line = clock.line(250, 1000, "steps")
    assert line == " 25% (250/1000 steps), elapsed 0:01:02, ETA 0:03:06"
    assert clock.line(0, 1000, "steps").endswith("ETA -")
    assert re.search(r"100% \(7/7 fits\), elapsed 0:01:02, ETA 0:00:00$", clock.line(7, 7, "fits"))


def test_stop_reason_is_said_in_words():
    assert stop_text({"stop_reason": "tolerance"}, 1000).startswith("stopped: the objective's relative change")
    assert "gp.iterations" in stop_text({"stop_reason": "iterations"}, 1000)
    assert stop_text({}, 5000) == "ran all 5000 iterations"
    assert (
        stop_text({"stop_reason": ["tolerance", "grad_tolerance"]}, 10)
        == "stopped per output: 0: tolerance, 1: grad_tolerance"
    )


@pytest.mark.parametrize(
    "override, field",
    [("experiment.q0_deg=[1000,0]", "experiment.q0_deg"), ("experiment.qd0=[1e6,0]", "experiment.qd0")],
)
def test_a_start_outside_the_joint_limits_is_refused(override, field):
    from gpmpc.errors import ConfigError

    cfg = compose_cfg(["experiment=planar2_train", override])
    robot = common.build_robot(cfg)
    with pytest.raises(ConfigError) as err:
        common.checked_initial_state(cfg, robot.limits)
    assert err.value.field == field and "joint 1" in str(err.value)
    ok = compose_cfg(["experiment=planar2_train"])
    q0, qd0 = common.checked_initial_state(ok, robot.limits)
    assert np.array_equal(q0, common.initial_state(ok, 2)[0])
