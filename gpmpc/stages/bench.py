"""`gpmpc bench solver`: per-step RTI timing of each controller in closed loop (no logging in the timed loop).

Writes a list of records to ``<bench.out>.json`` and ``.csv``. All controllers run in the same process on the same
machine, and each record carries its ratio to the first controller listed (the baseline).
`gpmpc bench gp` (``bench.target: gp``) is gpmpc.stages.bench_gp.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf, open_dict

from gpmpc.atomic import atomic_write_text, output_group
from gpmpc.closed_loop import run_closed_loop
from gpmpc.errors import ConfigError, LogError
from gpmpc.stages import common
from gpmpc.stages.bench_checks import check_solver_settings
from gpmpc.stages.bench_machine import cpu_sample, cpu_shares, loadavg, machine, mark_slowdowns, probe_figures, probe_ns
from gpmpc.stages.initial_state import checked_initial_state
from gpmpc.stages.rollout import build_controller


class _Recorder:
    """Collects per-step solver results by wrapping a controller's feedback(), with the RTI solver's phase profile
    (:class:`gpmpc.ocp.rti_results.PhaseProfile`, read after the timed call) and whether the plan touches a bound."""

    def __init__(self, ctrl: Any, probe_iterations: int = 0) -> None:
        self.ctrl, self.results, self.profiles, self.active = ctrl, [], [], []
        self.probe_iterations, self.probe_times = int(probe_iterations), []
        self._solver = getattr(ctrl, "solver", None)
        self.input_kind = getattr(ctrl, "input_kind", "acceleration")
        self.horizon, self.nx, self.nu = ctrl.horizon, getattr(ctrl, "nx", None), getattr(ctrl, "nu", None)

        self.cost = 0.0  # closed-loop tracking cost sum_k ||x_k - r_k||_Q^2 + ||u_k||_R^2
        self._r0 = None

    def reset(self, x0: np.ndarray) -> None:
        self.ctrl.reset(x0)

    def prepare(self, ref: np.ndarray) -> float:
        self._r0 = ref[0]
        return self.ctrl.prepare(ref)

    def feedback(self, x0: np.ndarray):
        res = self.ctrl.feedback(x0)
        self.results.append(res)
        prof = getattr(self._solver, "profile", None)
        if prof is not None:
            self.profiles.append(
                (
                    prof.prep_ns,
                    prof.prep_qp_ns,
                    prof.prep_native_ns,
                    prof.feedback_ns,
                    prof.qp_ns,
                    prof.qp_data_ns,
                    prof.qp_core_ms,
                    prof.qp_calls,
                    prof.qp_iterations,
                    prof.presolved,
                )
            )
            self.active.append(self._solver.bounds_active())
        e = x0 - self._r0
        self.cost += float(e @ self.ctrl.Q @ e + res.u @ self.ctrl.R @ res.u)
        if self.probe_iterations:  # after the timed feedback: the machine's timing noise at this step
            self.probe_times.append(probe_ns(self.probe_iterations))
        return res


class _ConvergedSQP:
    """The controller with each step solved by SQP to convergence (after the RTI step), §7.2."""

    def __init__(self, ctrl: Any, max_iter: int, tol: float) -> None:
        self.ctrl, self.max_iter, self.tol = ctrl, int(max_iter), float(tol)
        self.horizon, self.Q, self.R = ctrl.horizon, ctrl.Q, ctrl.R
        self.input_kind = getattr(ctrl, "input_kind", "acceleration")
        self._ref = None

    def reset(self, x0: np.ndarray) -> None:
        self.ctrl.reset(x0)

    def prepare(self, ref: np.ndarray) -> float:
        self._ref = ref
        return self.ctrl.prepare(ref)

    def feedback(self, x0: np.ndarray):
        first = self.ctrl.feedback(x0)
        if first.failed:
            return first
        return self.ctrl.solver.solve_sqp(x0, self._ref, max_iter=self.max_iter, tol=self.tol).step


def run(cfg: DictConfig) -> dict[str, Any]:
    b = cfg.bench
    if str(b.get("target", "solver")) == "gp":
        from gpmpc.stages.bench_gp import run_gp

        return run_gp(cfg)
    if str(b.experiment) != str(cfg.experiment.name):
        raise ConfigError(
            "bench.experiment",
            f"'{b.experiment}' differs from experiment={cfg.experiment.name}",
            f"run `gpmpc bench solver experiment={b.experiment}`",
        )
    robot_name = str(OmegaConf.select(cfg, "robot.name", default=""))
    if robot_name and str(b.system) != robot_name:  # the label is a merge key: it would replace that robot's records
        raise ConfigError(
            "bench.system",
            f"'{b.system}' is not the robot of experiment={cfg.experiment.name} (robot '{robot_name}')",
            f"set bench.system={robot_name}",
        )
    if not isinstance(b.get("controllers"), DictConfig) or not b.controllers:
        raise ConfigError("bench.controllers", "must map names to controller configs", "see conf/bench/solver.yaml")
    check_solver_settings(b)
    out = str(b.out)
    read_records(Path(out + ".json"))  # a damaged merge target fails now, not after the runs
    records = []
    skip = {str(n) for n in (b.get("skip") or [])}
    systems = b.get("systems") or {}
    scales = b.get("reference_scale") or {}
    runs = [
        (name, ctrl_cfg)
        for name, ctrl_cfg in b.controllers.items()
        if str(name) not in skip and not (name in systems and str(b.system) not in [str(v) for v in systems[name]])
    ]
    if not runs:
        raise ConfigError(
            "bench.skip",
            f"no controller left to run on system '{b.system}' (bench.skip and bench.systems exclude all of "
            f"{sorted(map(str, b.controllers))})",
            "skip fewer controllers or list this system under bench.systems",
        )
    for name, ctrl_cfg in runs:
        scale = float(scales.get(name, 1.0))
        if not (np.isfinite(scale) and scale > 0):
            raise ConfigError(f"bench.reference_scale.{name}", f"must be a positive number, got {scale}", "e.g. 1.6")
        ccfg = cfg.copy()
        with open_dict(ccfg):
            ccfg.controller = ctrl_cfg
        robot = common.build_robot(ccfg)
        steps, N = common.n_steps(ccfg), common.horizon(ccfg)
        q0, qd0 = checked_initial_state(ccfg, robot.limits)
        t0 = time.perf_counter()
        ctrl, _ = build_controller(ccfg, robot)
        setup_s = time.perf_counter() - t0
        ref = common.controller_reference(ccfg, robot, ctrl, steps + N)
        if scale != 1.0:
            if getattr(ctrl, "reference_kind", "joint") != "joint":
                raise ConfigError(
                    f"bench.reference_scale.{name}",
                    "scales joint-space references only",
                    "drop it for task-space controllers",
                )
            ref = ref * scale  # [q, qd] scaled together: still a consistent trajectory
        rec = _Recorder(ctrl, b.get("noise_probe_iterations", 0))
        load0, cpu0 = loadavg(), cpu_sample()  # how busy the machine was meanwhile (gpmpc.stages.bench_machine)
        for _ in range(int(b.repeats)):
            sim = common.build_simulator(ccfg, robot)
            run_closed_loop(
                sim=sim,
                controller=rec,
                prior_inverse_dynamics=robot.prior_model.inverse_dynamics,
                reference=ref,
                q0=q0,
                qd0=qd0,
                steps=steps,
                writer=None,
            )
        quiet = {"loadavg_before": load0, "loadavg_after": loadavg(), **cpu_shares(cpu0, cpu_sample())}
        res = rec.results
        extra = {}
        if b.get("suboptimality", False):
            sqp = _Recorder(_ConvergedSQP(ctrl, b.get("sqp_max_iter", 30), b.get("sqp_tol", 1e-8)))
            run_closed_loop(
                sim=common.build_simulator(ccfg, robot),
                controller=sqp,
                prior_inverse_dynamics=robot.prior_model.inverse_dynamics,
                reference=ref,
                q0=q0,
                qd0=qd0,
                steps=steps,
                writer=None,
            )
            cost_rti = rec.cost / max(1, int(b.repeats))
            extra = {
                "cost_rti": cost_rti,
                "cost_sqp": sqp.cost,
                "rti_suboptimality_pct": 100.0 * (cost_rti - sqp.cost) / sqp.cost,
                "sqp_failures": int(sum(r.failed for r in sqp.results)),
            }
        tot = np.array([r.t_prep_ms + r.t_feedback_ms for r in res])
        records.append(
            {
                "system": str(b.system),
                "experiment": str(b.experiment),
                "controller": str(name),
                "horizon": N,
                "qp_solver": str(getattr(ctrl, "qp_solver", "osqp")),
                # independent blocks of the riccati back end's stage variables (hpipm.split; 1: one recursion)
                "qp_blocks": _qp_blocks(ctrl),
                "steps": len(res),
                "t_total_median_ms": float(np.median(tot)),
                "t_total_p99_ms": float(np.percentile(tot, 99)),
                "t_total_max_ms": float(np.max(tot)),
                "t_total_mean_ms": float(np.mean(tot)),
                "t_prep_median_ms": float(np.median([r.t_prep_ms for r in res])),
                "t_feedback_median_ms": float(np.median([r.t_feedback_ms for r in res])),
                "qp_iter_median": float(np.median([r.qp_iter for r in res])),
                # generation + gcc time of this build (0 when the cache had it or on the CasADi VM)
                "compile_s": float(getattr(getattr(ctrl, "solver", None), "compile_s", 0.0)),
                "codegen": bool(getattr(getattr(ctrl, "solver", None), "compiled", False)),
                "setup_s": setup_s,
                "failures": int(sum(r.failed for r in res)),
                "reference_scale": scale,
                **_profile_fields(rec),
                "machine": machine(),
                **quiet,
                **probe_figures(rec.probe_times),
                **extra,
            }
        )
        common.progress(
            f"[bench] {name}: median {records[-1]['t_total_median_ms']:.3f} ms, "
            f"p99 {records[-1]['t_total_p99_ms']:.3f} ms"
        )
    base = records[0]["t_total_median_ms"]
    for r in records:
        r["ratio_to_" + records[0]["controller"]] = r["t_total_median_ms"] / base
    _add_baseline_ratios(records, b.get("baselines") or {})
    for warning in mark_slowdowns(records, float(b.get("slowdown_warn", 1.3))):
        common.progress(f"[bench] warning: {warning}")
    merged = write_records(out, records, key=("system", "controller", "horizon", "qp_solver"))
    common.progress(f"[bench] wrote {out}.json ({len(records)} new of {len(merged)} records)")
    return {"records": records}


def _add_baseline_ratios(records: list[dict], baselines) -> None:
    """``baseline``, ``ratio_to_baseline`` and ``p99_ratio_to_baseline`` of every record whose controller has a
    baseline (``bench.baselines``) that ran in this invocation."""
    by_name = {r["controller"]: r for r in records}
    for name, base_name in dict(baselines).items():
        r, base = by_name.get(str(name)), by_name.get(str(base_name))
        if r is None or base is None:
            continue
        r["baseline"] = str(base_name)
        r["ratio_to_baseline"] = r["t_total_median_ms"] / base["t_total_median_ms"]
        r["p99_ratio_to_baseline"] = r["t_total_p99_ms"] / base["t_total_p99_ms"]


def _qp_blocks(ctrl: Any) -> int:
    """Independent blocks the riccati back end splits the stage variables into (1 on other back ends)."""
    blocks = getattr(getattr(getattr(ctrl, "solver", None), "qp", None), "blocks", None)
    return 1 if blocks is None else int(blocks.count)


def _profile_fields(rec: _Recorder) -> dict[str, Any]:
    """Per-step breakdown of the RTI phases (medians over the steps, ms): the QP solver call vs the Python around it
    (data movement, crossings, setup), iterations, solver calls, presolved steps and steps touching a bound."""
    if not rec.profiles:
        return {}
    p = np.array(rec.profiles, dtype=float)
    prep, prep_qp, prep_c, fb, qp, qp_data, core, calls, iters, pre = p.T
    med = lambda v: float(np.median(v))  # noqa: E731
    return {
        "t_qp_median_ms": med(qp) * 1e-6,  # the back end's solve() calls (0 on steps without a solver call)
        "t_qp_core_median_ms": med(core),  # the back end's own solve time (HPIPM: the C call)
        # feedback's bound-vector update and warm start (0 on riccati/hpipm: moved inside their one C call)
        "t_qp_data_median_ms": med(qp_data) * 1e-6,
        "t_python_overhead_median_ms": med(fb - qp) * 1e-6,  # feedback total minus the solve() calls
        "t_prep_qp_median_ms": med(prep_qp) * 1e-6,  # prepare's back-end update (matrices, q; OSQP: refactorisation)
        # the one C call of the whole preparation after the reference checks (0 where it runs in numpy)
        "t_prep_native_median_ms": med(prep_c) * 1e-6,
        # prepare total minus that update and that C call
        "t_prep_python_overhead_median_ms": med(prep - prep_qp - prep_c) * 1e-6,
        "qp_iterations_median": med(iters),
        "qp_iterations_p99": float(np.percentile(iters, 99)),  # deterministic, unlike the timings
        "qp_calls_mean": float(np.mean(calls)),
        "share_steps_presolved": float(np.mean(pre)),  # QP solved by the equality presolve, no solver call
        "share_steps_bounds_active": float(np.mean(rec.active)),  # plan on an x or u bound (RTISolver.bounds_active)
    }


def read_records(path: Path) -> list[dict]:
    """The records of an earlier run at ``path`` ([] when there is none); LogError when it is not a JSON list of
    objects (both benches)."""
    if not path.exists():
        return []
    fix = "delete it to start a fresh benchmark file"
    try:
        old = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError) as exc:  # unreadable, not UTF-8, not JSON
        raise LogError(path, f"not valid JSON ({exc})", fix) from None
    if not isinstance(old, list) or not all(isinstance(r, dict) for r in old):
        raise LogError(path, "expected a list of records", fix)
    return old


def merge_records(path: Path, new: list[dict], key: tuple[str, ...]) -> list[dict]:
    """Records of an earlier run at ``path`` (other systems, e.g. planar2 and ur10e benchmarked by separate
    invocations) followed by ``new``; an earlier record with the same ``key`` values is replaced."""
    fresh = {tuple(r.get(k) for k in key) for r in new}
    return [r for r in read_records(path) if tuple(r.get(k) for k in key) not in fresh] + list(new)


def write_records(out: str, new: list[dict], key: tuple[str, ...]) -> list[dict]:
    """Merge ``new`` into ``<out>.json`` (:func:`merge_records`) and write it and ``<out>.csv`` together (one
    :func:`gpmpc.atomic.output_group`: both or neither replace the previous pair); returns the merged records."""
    merged = merge_records(Path(out + ".json"), new, key)
    with output_group():
        atomic_write_text(out + ".json", json.dumps(merged, indent=2) + "\n")
        atomic_write_text(out + ".csv", pd.DataFrame(merged).to_csv(index=False))
    return merged
