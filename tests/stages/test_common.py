"""Progress lines users read during long runs: elapsed time, ETA and why training stopped."""

import re

from gpmpc.stages import common
from gpmpc.stages.train import stop_text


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
