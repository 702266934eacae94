"""`gpmpc bench solver`: per-step RTI timing of each controller in closed loop (no logging in the timed loop).

Writes a list of records to ``<bench.out>.json`` and ``.csv``. All controllers run in the same process on the same
machine, and each record carries its ratio to the first controller listed (the baseline).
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
        self.horizon, self.nx, self.nu = ctrl.horizon, getattr(ctrl, "nx", None), getattr(ctrl, "nu", None)

    def reset(self, x0: np.ndarray) -> None:
        self.ctrl.reset(x0)

    def prepare(self, ref: np.ndarray) -> float:
        return self.ctrl.prepare(ref)

    def feedback(self, x0: np.ndarray):
        res = self.ctrl.feedback(x0)
        self.results.append(res)
        return res


def run(cfg: DictConfig) -> dict[str, Any]:
    b = cfg.bench
    if str(b.experiment) != str(cfg.experiment.name):
        raise ConfigError("bench.experiment", f"'{b.experiment}' differs from experiment={cfg.experiment.name}",
                          f"run `gpmpc bench solver experiment={b.experiment}`")
    if not isinstance(b.get("controllers"), DictConfig) or not b.controllers:
        raise ConfigError("bench.controllers", "must map names to controller configs",
                          "see conf/bench/solver.yaml")
    records = []
    for name, ctrl_cfg in b.controllers.items():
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
        tot = np.array([r.t_prep_ms + r.t_feedback_ms for r in res])
        records.append({
            "system": str(b.system), "controller": str(name), "horizon": N, "qp_solver": "osqp",
            "steps": len(res),
            "t_total_median_ms": float(np.median(tot)), "t_total_p99_ms": float(np.percentile(tot, 99)),
            "t_total_max_ms": float(np.max(tot)), "t_total_mean_ms": float(np.mean(tot)),
            "t_prep_median_ms": float(np.median([r.t_prep_ms for r in res])),
            "t_feedback_median_ms": float(np.median([r.t_feedback_ms for r in res])),
            "qp_iter_median": float(np.median([r.qp_iter for r in res])),
            "compile_s": 0.0,  # no code generation yet: CasADi virtual machine
            "setup_s": setup_s,
            "failures": int(sum(r.failed for r in res)),
            "machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cpus".strip(),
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
