"""The machine fields of benchmark records (gpmpc.stages.bench_machine): /proc/stat parsed, shares computed and
clipped, a busy other process seen."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from gpmpc.stages.bench_machine import CpuSample, cpu_sample, cpu_shares, loadavg, machine


def test_shares_between_two_samples():
    a = CpuSample(wall=10.0, busy=100.0, steal=1.0, own=5.0, cores=2)
    b = CpuSample(wall=12.0, busy=102.5, steal=1.4, own=6.0, cores=2)  # 4 core-seconds: 1.5 others, 0.4 stolen
    assert cpu_shares(a, b) == {"cpu_other_share": 0.375, "cpu_steal_share": 0.1}
    assert cpu_shares(a, None) == {"cpu_other_share": None, "cpu_steal_share": None}
    assert cpu_shares(b, a)["cpu_other_share"] is None  # no time passed
    worse = CpuSample(wall=12.0, busy=99.0, steal=9.0, own=9.0, cores=2)  # counters out of step: clipped
    assert cpu_shares(a, worse) == {"cpu_other_share": 0.0, "cpu_steal_share": 1.0}


def test_proc_stat_parsed_or_none(tmp_path):
    stat = tmp_path / "stat"
    stat.write_text("cpu  300 10 60 5000 7 2 3 25 0 0\ncpu0 1 2 3\n")
    s = cpu_sample(str(stat))
    hz = os.sysconf("SC_CLK_TCK")
    assert s.busy == pytest.approx((300 + 10 + 60 + 2 + 3) / hz) and s.steal == pytest.approx(25 / hz)
    for bad in ("", "intr 1 2 3\n", "cpu 1 2 x 4 5 6 7 8\n", "cpu 1 2 3\n"):
        stat.write_text(bad)
        assert cpu_sample(str(stat)) is None
    assert cpu_sample(str(tmp_path / "missing")) is None


@pytest.mark.skipif(not Path("/proc/stat").exists(), reason="no /proc/stat")
def test_a_busy_other_process_shows_in_the_other_share():
    quiet0 = cpu_sample()
    child = subprocess.Popen([sys.executable, "-c", "import time\nt = time.time()\nwhile time.time() - t < 1.0: pass"])
    busy0 = cpu_sample()
    child.wait()
    busy = cpu_shares(busy0, cpu_sample())["cpu_other_share"]
    assert busy is not None and busy > 0.1 / (busy0.cores / 2), busy  # one spinning core of the machine's
    assert quiet0.cores >= 1 and isinstance(machine(), str)
    assert loadavg() is None or len(loadavg()) == 3


def test_probe_figures():
    from gpmpc.stages.bench_machine import probe_figures, probe_ns

    assert probe_ns(0) >= 0 and probe_ns(1000) > 0
    times = [1000] * 99 + [3000]
    fig = probe_figures(times)
    assert fig["noise_probe_median_us"] == 1.0
    assert fig["noise_probe_p99_ratio"] == pytest.approx((0.99 * 1000 + 0.01 * 3000) / 1000)
    assert probe_figures([]) == {"noise_probe_median_us": None, "noise_probe_p99_ratio": None}


def test_a_record_taken_while_the_machine_slowed_down_is_marked():
    from gpmpc.stages.bench_machine import mark_slowdowns

    records = [
        {"controller": "a", "noise_probe_median_us": 14.0},
        {"controller": "b", "noise_probe_median_us": 23.8},  # the host busy meanwhile: 1.7x
        {"controller": "c", "noise_probe_median_us": 15.4},
        {"controller": "d", "noise_probe_median_us": None},  # probe off
    ]
    warnings = mark_slowdowns(records, 1.3)
    assert [r["noise_probe_slowdown"] for r in records] == [1.0, pytest.approx(1.7), pytest.approx(1.1), None]
    assert len(warnings) == 1 and warnings[0].startswith("b ran while the machine was 1.70x slower")
    assert "23.8 us against 14.0 us" in warnings[0] and "rerun" in warnings[0]
    assert mark_slowdowns(records, 2.0) == []
    none = [{"controller": "x", "noise_probe_median_us": None}]
    assert mark_slowdowns(none, 1.3) == [] and none[0]["noise_probe_slowdown"] is None
