"""What a benchmark record says about the machine it ran on: its name, the load averages, and how busy the other
processes (and, on a virtual machine, the host) kept the CPUs while it ran.

Timings are only comparable on a quiet machine; these fields let a record show whether it was one. :func:`probe_ns`
times a fixed piece of CPU-bound work; run once per closed-loop step (outside the controller's timed phases), the
spread of its times over the run (``noise_probe_p99_ratio``: p99 / median) measures the machine's own timing noise
during the run, which the counters below cannot see where the host does not report stolen time. From
``/proc/stat`` (Linux; None elsewhere): ``cpu_other_share`` is the CPU time all cores spent on anything but this
process (busy time minus this process's own user and system time), and ``cpu_steal_share`` the time the hypervisor
gave to other guests, each as a share of the cores' wall time over the interval. The probe's median also shows a
machine that was slower as a whole for part of an invocation (a busy host): :func:`mark_slowdowns` gives each record
``noise_probe_slowdown``, its probe median over the smallest of the same invocation (1 for the quietest record).
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import dataclass

import numpy as np


def machine() -> str:
    """Architecture, processor and core count, e.g. ``x86_64 2 cpus``."""
    return f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cpus".strip()


def loadavg() -> list[float] | None:
    """1, 5 and 15 min load averages (None where the OS has none): other processes skew the timings."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover
        return None


@dataclass(frozen=True)
class CpuSample:
    """Cumulative CPU times [s] of all cores (busy, stolen), of this process (own), and the wall clock."""

    wall: float
    busy: float
    steal: float
    own: float
    cores: int


def cpu_sample(stat: str = "/proc/stat") -> CpuSample | None:
    """The counters now; None where ``stat`` cannot be read or parsed (not Linux)."""
    try:
        with open(stat, encoding="ascii") as f:
            fields = f.readline().split()
    except OSError:
        return None
    if len(fields) < 9 or fields[0] != "cpu":
        return None
    try:
        user, nice, system, _idle, _iowait, irq, softirq, steal = (int(v) for v in fields[1:9])
    except ValueError:
        return None
    hz = os.sysconf("SC_CLK_TCK")
    t = os.times()
    return CpuSample(
        wall=time.monotonic(),
        busy=(user + nice + system + irq + softirq) / hz,
        steal=steal / hz,
        own=t.user + t.system,
        cores=os.cpu_count() or 1,
    )


def cpu_shares(before: CpuSample | None, after: CpuSample | None) -> dict[str, float | None]:
    """``cpu_other_share`` and ``cpu_steal_share`` between two samples (module docstring), clipped to [0, 1]."""
    if before is None or after is None or after.wall <= before.wall:
        return {"cpu_other_share": None, "cpu_steal_share": None}
    span = (after.wall - before.wall) * after.cores
    other = (after.busy - before.busy) - (after.own - before.own)
    clip = lambda v: round(min(1.0, max(0.0, v / span)), 4)  # noqa: E731
    return {"cpu_other_share": clip(other), "cpu_steal_share": clip(after.steal - before.steal)}


def probe_ns(iterations: int) -> int:
    """Wall time [ns] of ``iterations`` multiply-adds in the interpreter (fixed work, no allocation that survives)."""
    t0 = time.perf_counter_ns()
    acc = 0
    for i in range(iterations):
        acc += i * i
    return time.perf_counter_ns() - t0


def probe_figures(times_ns: list[int]) -> dict[str, float | None]:
    """``noise_probe_median_us`` and ``noise_probe_p99_ratio`` (p99 / median) of the probe's times over a run."""
    if not times_ns:
        return {"noise_probe_median_us": None, "noise_probe_p99_ratio": None}
    t = np.asarray(times_ns, dtype=float)
    med = float(np.median(t))
    return {"noise_probe_median_us": med * 1e-3, "noise_probe_p99_ratio": float(np.percentile(t, 99)) / med}


def mark_slowdowns(records: list[dict], warn_above: float) -> list[str]:
    """Set ``noise_probe_slowdown`` (this record's probe median / the smallest among ``records``; None without a
    probe) on every record, and return a warning for each record above ``warn_above``: its timings were taken on a
    machine that slowed down and are not comparable with the others'."""
    medians = [r.get("noise_probe_median_us") for r in records]
    quietest = min((m for m in medians if m), default=None)
    warnings = []
    for r, m in zip(records, medians, strict=True):
        r["noise_probe_slowdown"] = m / quietest if m and quietest else None
        if r["noise_probe_slowdown"] is not None and r["noise_probe_slowdown"] > warn_above:
            warnings.append(
                f"{r['controller']} ran while the machine was {r['noise_probe_slowdown']:.2f}x slower than for this "
                f"run's quietest record (noise probe median {m:.1f} us against {quietest:.1f} us): its timings are not "
                "comparable with the others'; rerun it on a quiet machine"
            )
    return warnings
