"""`gpmpc bench solver`: per-step RTI timing of each controller in closed loop (no logging in the timed loop).

Writes a list of records to ``<bench.out>.json`` and ``.csv``. All controllers run in the same process on the same
machine, and each record carries its ratio to the first controller listed (the baseline).

`gpmpc bench gp` (``bench.target: gp``, conf/bench/gp.yaml): training time of all outputs and K-fold time-block CV
RMSE of each GP method, and the same two figures for an Adam baseline of that method, per data set.
"""

from __future__ import annotations

import json
import os
import platform
import time
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, open_dict

from gpmpc.atomic import atomic_write_text
from gpmpc.closed_loop import run_closed_loop
from gpmpc.errors import ConfigError
from gpmpc.stages import common
from gpmpc.stages.rollout import build_controller


class _Recorder:
    """Collects per-step solver results by wrapping a controller's feedback()."""

    def __init__(self, ctrl: Any) -> None:
        self.ctrl, self.results = ctrl, []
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
        e = x0 - self._r0
        self.cost += float(e @ self.ctrl.Q @ e + res.u @ self.ctrl.R @ res.u)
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


def _machine() -> str:
    return f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cpus".strip()


def _bench_dataset(cfg: DictConfig, name: str):
    from gpmpc.gp.synthetic import synthetic_arm_dataset
    from gpmpc.logs.reader import read_log
    from gpmpc.stages.train import dataset_from_log

    if name == "ur10e_synthetic":
        s = cfg.bench.synthetic
        return synthetic_arm_dataset(int(s.n), 6, tuple(float(v) for v in s.scales), int(s.components),
                                     float(s.noise_std), int(s.seed))
    log = read_log(common.collect_log_path(cfg, name), producer=f"gpmpc collect experiment={name}",
                   require_topics=("/state/measured", "/control/u"))
    return dataset_from_log(log, float(cfg.sim.control_period))


def run_gp(cfg: DictConfig) -> dict[str, Any]:
    """`gpmpc bench gp`: one record per (dataset, method); see conf/bench/gp.yaml."""
    from gpmpc.stages.cv import cross_validate, fit_from_config

    b = cfg.bench
    records = []
    for ds_name in b.datasets:
        data = _bench_dataset(cfg, str(ds_name))
        for method in b.compare:
            if method not in b.methods:
                raise ConfigError("bench.compare", f"no gp config for method '{method}'",
                                  "add it to the defaults of conf/bench/gp.yaml")
            g = b.methods[method].copy()
            g.num_inducing = int(b.num_inducing)
            model, train_s = fit_from_config(data, g, int(cfg.seed))
            folds = cross_validate(data, g, int(b.folds), int(cfg.seed))
            rec = {"dataset": str(ds_name), "method": str(method),
                   "optimizer": str(g.get("optimizer", "adam+natgrad" if method == "svgp" else "lbfgs")),
                   "n_train": data.num_samples, "n_inputs": data.input_dim, "n_outputs": data.output_dim,
                   "num_inducing": int(b.num_inducing), "train_s": train_s,
                   "iterations_run": int(model.metadata.get("iterations_run", -1)),
                   "cv_folds": int(b.folds), "cv_rmse": np.mean([f["rmse"] for f in folds], axis=0).tolist(),
                   "cv_train_s_mean": float(np.mean([f["train_s"] for f in folds])),
                   "baseline_optimizer": "adam", "baseline_iterations": int(b.baseline_iterations),
                   "baseline_train_s": None, "baseline_cv_rmse": None, "machine": _machine()}
            common.progress(f"[bench gp] {ds_name} {method}: {train_s:.2f} s, CV RMSE "
                            f"{np.round(rec['cv_rmse'], 4).tolist()}")
            if int(b.baseline_iterations) > 0:
                base = g.copy()
                base.iterations = int(b.baseline_iterations)
                base.learning_rate = float(b.baseline_learning_rate)
                base.log_every = int(b.baseline_iterations)
                if method != "svgp":
                    base.optimizer = "adam"
                _, rec["baseline_train_s"] = fit_from_config(data, base, int(cfg.seed))
                if bool(b.baseline_cv):
                    bf = cross_validate(data, base, int(b.folds), int(cfg.seed))
                    rec["baseline_cv_rmse"] = np.mean([f["rmse"] for f in bf], axis=0).tolist()
                common.progress(f"[bench gp] {ds_name} {method} Adam-{b.baseline_iterations} baseline: "
                                f"{rec['baseline_train_s']:.2f} s, CV RMSE {rec['baseline_cv_rmse']}")
            records.append(rec)
    out = str(b.out)
    atomic_write_text(out + ".json", json.dumps(records, indent=2) + "\n")
    atomic_write_text(out + ".csv", pd.DataFrame(records).to_csv(index=False))
    common.progress(f"[bench gp] wrote {out}.json")
    return {"records": records}


def run(cfg: DictConfig) -> dict[str, Any]:
    b = cfg.bench
    if str(b.get("target", "solver")) == "gp":
        return run_gp(cfg)
    if str(b.experiment) != str(cfg.experiment.name):
        raise ConfigError("bench.experiment", f"'{b.experiment}' differs from experiment={cfg.experiment.name}",
                          f"run `gpmpc bench solver experiment={b.experiment}`")
    if not isinstance(b.get("controllers"), DictConfig) or not b.controllers:
        raise ConfigError("bench.controllers", "must map names to controller configs",
                          "see conf/bench/solver.yaml")
    records = []
    skip = {str(n) for n in (b.get("skip") or [])}
    for name, ctrl_cfg in b.controllers.items():
        if str(name) in skip:
            continue
        ccfg = cfg.copy()
        with open_dict(ccfg):
            ccfg.controller = ctrl_cfg
        robot = common.build_robot(ccfg)
        steps, N = common.n_steps(ccfg), common.horizon(ccfg)
        _, ref = common.state_reference(ccfg, robot, steps + N)
        q0, qd0 = common.initial_state(ccfg, robot.limits.nq)
        t0 = time.perf_counter()
        ctrl, _ = build_controller(ccfg, robot)
        setup_s = time.perf_counter() - t0
        rec = _Recorder(ctrl)
        for _ in range(int(b.repeats)):
            sim = common.build_simulator(ccfg, robot)
            run_closed_loop(sim=sim, controller=rec, prior_inverse_dynamics=robot.prior_model.inverse_dynamics,
                            reference=ref, q0=q0, qd0=qd0, steps=steps, writer=None)
        res = rec.results
        extra = {}
        if b.get("suboptimality", False):
            sqp = _Recorder(_ConvergedSQP(ctrl, b.get("sqp_max_iter", 30), b.get("sqp_tol", 1e-8)))
            run_closed_loop(sim=common.build_simulator(ccfg, robot), controller=sqp,
                            prior_inverse_dynamics=robot.prior_model.inverse_dynamics,
                            reference=ref, q0=q0, qd0=qd0, steps=steps, writer=None)
            cost_rti = rec.cost / max(1, int(b.repeats))
            extra = {"cost_rti": cost_rti, "cost_sqp": sqp.cost,
                     "rti_suboptimality_pct": 100.0 * (cost_rti - sqp.cost) / sqp.cost,
                     "sqp_failures": int(sum(r.failed for r in sqp.results))}
        tot = np.array([r.t_prep_ms + r.t_feedback_ms for r in res])
        records.append({
            "system": str(b.system), "controller": str(name), "horizon": N,
            "qp_solver": str(getattr(ctrl, "qp_solver", "osqp")),
            "steps": len(res),
            "t_total_median_ms": float(np.median(tot)), "t_total_p99_ms": float(np.percentile(tot, 99)),
            "t_total_max_ms": float(np.max(tot)), "t_total_mean_ms": float(np.mean(tot)),
            "t_prep_median_ms": float(np.median([r.t_prep_ms for r in res])),
            "t_feedback_median_ms": float(np.median([r.t_feedback_ms for r in res])),
            "qp_iter_median": float(np.median([r.qp_iter for r in res])),
            # generation + gcc time of this build (0 when the cache had it or on the CasADi VM)
            "compile_s": float(getattr(getattr(ctrl, "solver", None), "compile_s", 0.0)),
            "codegen": bool(getattr(getattr(ctrl, "solver", None), "compiled", False)),
            "setup_s": setup_s,
            "failures": int(sum(r.failed for r in res)),
            "machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cpus".strip(),
            **extra,
        })
        common.progress(f"[bench] {name}: median {records[-1]['t_total_median_ms']:.3f} ms, "
                        f"p99 {records[-1]['t_total_p99_ms']:.3f} ms")
    base = records[0]["t_total_median_ms"]
    for r in records:
        r["ratio_to_" + records[0]["controller"]] = r["t_total_median_ms"] / base
    out = str(b.out)
    atomic_write_text(out + ".json", json.dumps(records, indent=2) + "\n")
    atomic_write_text(out + ".csv", pd.DataFrame(records).to_csv(index=False))
    common.progress(f"[bench] wrote {out}.json")
    return {"records": records}
