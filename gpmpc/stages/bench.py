"""`gpmpc bench solver`: per-step RTI timing of each controller in closed loop (no logging in the timed loop).

Writes a list of records to ``<bench.out>.json`` and ``.csv``. All controllers run in the same process on the same
machine, and each record carries its ratio to the first controller listed (the baseline).

`gpmpc bench gp` (``bench.target: gp``, conf/bench/gp.yaml): training time of all outputs and K-fold time-block CV
RMSE of each GP method, and the same two figures for an Adam baseline of that method, per data set.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf, open_dict

from gpmpc.atomic import atomic_write_text
from gpmpc.closed_loop import run_closed_loop
from gpmpc.errors import ConfigError, LogError
from gpmpc.gp.training import OBJECTIVE_REVISIONS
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


def _loadavg() -> list[float] | None:
    """1, 5 and 15 min load averages (None where the OS has none): other processes skew the timings."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover
        return None


def _bench_dataset(cfg: DictConfig, name: str):
    from gpmpc.gp import GPDataset
    from gpmpc.gp.synthetic import synthetic_arm_dataset
    from gpmpc.logs.reader import read_log
    from gpmpc.stages.train import dataset_from_log

    if name == "ur10e_synthetic":
        s = cfg.bench.synthetic
        return synthetic_arm_dataset(int(s.n), 6, tuple(float(v) for v in s.scales), int(s.components),
                                     float(s.noise_std), int(s.seed))
    log = read_log(common.collect_log_path(cfg, name), producer=f"gpmpc collect experiment={name}",
                   require_topics=("/state/measured", "/control/u"))
    if "config" in log.metadata.get("run", {}):  # the collect run's own sampling time
        ts = float(log.meta_json("run", "config")["sim"]["control_period"])
    else:  # a log written without the run config (e.g. by hand): this configuration's
        ts = float(cfg.sim.control_period)
        common.progress(f"[bench] {name}: the collect log records no config; sim.control_period = {ts} s assumed")
    data = dataset_from_log(log, ts)
    n_max = cfg.bench.get("max_samples")
    n = data.Z.shape[0]
    if n_max is not None and n > int(n_max):  # evenly spaced in time: the folds stay contiguous time blocks
        idx = np.unique(np.linspace(0, n - 1, int(n_max)).round().astype(int))
        data = GPDataset(data.Z[idx], data.Y[idx], input_names=data.input_names, output_names=data.output_names)
        common.progress(f"[bench] {name}: {idx.size} of {n} samples (evenly spaced, bench.max_samples)")
    return data


def _baseline_config(b: DictConfig, method: str, g: DictConfig) -> DictConfig:
    """gp config of the Adam baseline of ``method``: its own config with Adam for bench.baseline_iterations steps
    (full batch for exact/fitc/vfe, minibatches of batch_size for svgp) and bench.baseline_overrides.<method>."""
    base = g.copy()
    with open_dict(base):
        base.iterations = int(b.baseline_iterations)
        base.learning_rate = float(b.baseline_learning_rate)
        base.log_every = int(b.baseline_log_every)
        if method != "svgp":
            base.optimizer = "adam"
        for key, value in (b.get("baseline_overrides") or {}).get(method, {}).items():
            base[key] = value
    return base


LBFGS_ONLY_KEYS = ("tolerance", "tolerance_window", "grad_tolerance", "history_size")
#: keys left out of a cached fit's identity when they hold the value that reproduces the fit made before they existed
NEUTRAL_VALUES = {"restarts": 1}


class _FitCache:
    """Per-fit results (fold RMSE, train_s) of the expensive baseline fits, one JSON file per fit under ``root``
    (None: no cache). The key hashes the data set shape and content, the full gp config, the seed and the part
    (``full`` or the fold index), so a later invocation reuses a fit only if nothing that affects it changed
    (including the method's objective revision, gpmpc.gp.training.OBJECTIVE_REVISIONS)."""

    def __init__(self, root: str | None) -> None:
        self.root = None if root in (None, "", "null") else Path(str(root))

    def path(self, data, ds_name: str, method: str, g: DictConfig, seed: int, part: str) -> Path | None:
        if self.root is None:
            return None
        gp = OmegaConf.to_container(g, resolve=True)
        if gp.get("optimizer") == "adam":  # L-BFGS-only settings do not affect an Adam fit
            gp = {k: v for k, v in gp.items() if k not in LBFGS_ONLY_KEYS}
        gp = {k: v for k, v in gp.items() if not (k in NEUTRAL_VALUES and v == NEUTRAL_VALUES[k])}
        revision = OBJECTIVE_REVISIONS.get(method, 1)
        if revision != 1:  # revision 1 predates the field: its fits keep their identity
            gp["objective_revision"] = revision
        ident = json.dumps({"n": data.num_samples, "d": data.input_dim, "p": data.output_dim,
                            "z": float(np.sum(data.Z)), "y": float(np.sum(data.Y)), "seed": seed, "part": part,
                            "gp": gp}, sort_keys=True)
        digest = hashlib.sha256(ident.encode()).hexdigest()[:12]
        return self.root / f"{ds_name}_{method}_{part}_{digest}.json"

    def get(self, path: Path | None) -> dict | None:
        if path is None or not path.exists():
            return None
        return json.loads(path.read_text())

    def put(self, path: Path | None, value: dict) -> None:
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(path, json.dumps(value) + "\n")


def _parts(b: DictConfig, folds: int) -> list[str]:
    """Which baseline fits this invocation may run: bench.baseline_parts (``full`` and/or fold indices) or all."""
    parts = b.get("baseline_parts")
    allp = ["full", *[str(k) for k in range(folds)]]
    if parts is None:
        return allp
    out = [str(p) for p in parts]
    bad = [p for p in out if p not in allp]
    if bad:
        raise ConfigError("bench.baseline_parts", f"unknown parts {bad}", f"choose from {allp} (or null = all)")
    return out


def _objective(model) -> list[float] | None:
    """Per-output training objective of a fitted full-batch model (log marginal likelihood / bound, nats); None
    for SVGP (its minibatch ELBO has no deterministic final value)."""
    return np.asarray(model.objective()).tolist() if hasattr(model, "objective") else None


def _baseline(cfg: DictConfig, data, ds_name: str, method: str, base: DictConfig, cache: _FitCache) -> dict:
    """Baseline figures, reusing cached fits; parts not in bench.baseline_parts and not cached stay missing."""
    from gpmpc.stages.cv import cross_validate_fold, fit_from_config, time_block_folds

    b, seed = cfg.bench, int(cfg.seed)
    allowed = _parts(b, int(b.folds))
    todo = ["full", *[str(k) for k in range(int(b.folds))]] if bool(b.baseline_cv) else ["full"]
    folds = time_block_folds(data.num_samples, int(b.folds))
    got: dict[str, dict] = {}
    for part in todo:
        path = cache.path(data, ds_name, method, base, seed, part)
        hit = cache.get(path)
        if hit is None and part in allowed:
            common.progress(f"[bench gp] {ds_name} {method} Adam-{b.baseline_iterations} baseline: fit '{part}' "
                            f"(load {_loadavg()})")
            if part == "full":
                model, secs = fit_from_config(data, base, seed)
                hit = {"train_s": secs, "iterations_run": int(model.metadata.get("iterations_run", -1)),
                       "objective": _objective(model)}
            else:
                row = cross_validate_fold(data, base, folds[int(part)], seed)
                hit = {"train_s": row["train_s"], "rmse": np.asarray(row["rmse"]).tolist()}
            hit.update(loadavg=_loadavg(), machine=_machine())
            cache.put(path, hit)
        if hit is not None:
            got[part] = hit
    cv_parts = [str(k) for k in range(int(b.folds))]
    have_cv = bool(b.baseline_cv) and all(p in got for p in cv_parts)
    fold_rmse = [got[p]["rmse"] for p in cv_parts] if have_cv else None
    return {
        "baseline_cv_rmse_folds": fold_rmse,
        "baseline_train_s": got["full"]["train_s"] if "full" in got else None,
        "baseline_objective": got["full"].get("objective") if "full" in got else None,
        "baseline_cv_rmse": np.mean(fold_rmse, axis=0).tolist() if have_cv else None,
        "baseline_cv_train_s_mean": float(np.mean([got[p]["train_s"] for p in cv_parts])) if have_cv else None,
        "baseline_parts_done": sorted(got, key=lambda p: (p != "full", p)),
    }


def _warm_up(b: DictConfig) -> None:
    """One tiny fit per method before any timing: the first torch.optim step of a process imports torch._dynamo
    (~4 s here), a one-time start-up cost that is not training time."""
    from gpmpc.gp import GPDataset
    from gpmpc.stages.cv import fit_from_config

    rng = np.random.default_rng(0)
    tiny = GPDataset(rng.normal(size=(16, 2)), rng.normal(size=(16, 1)))
    for method in b.compare:
        for g in (b.methods[method].copy(), _baseline_config(b, str(method), b.methods[method])):
            with open_dict(g):
                g.num_inducing, g.iterations, g.log_every = 2, 2, 1
                g.exact_ml_iterations = 2
            fit_from_config(tiny, g, 0)


def run_gp(cfg: DictConfig) -> dict[str, Any]:
    """`gpmpc bench gp`: one record per (dataset, method); see conf/bench/gp.yaml."""
    from gpmpc.gp.kernels import resolve_threads
    from gpmpc.stages.cv import cross_validate, fit_from_config

    b = cfg.bench
    cache = _FitCache(b.get("baseline_cache"))
    _warm_up(b)
    records = []
    for ds_name in b.datasets:
        data = _bench_dataset(cfg, str(ds_name))
        for method in b.compare:
            if method not in b.methods:
                raise ConfigError("bench.compare", f"no gp config for method '{method}'",
                                  "add it to the defaults of conf/bench/gp.yaml")
            g = b.methods[method].copy()
            g.num_inducing = int(b.num_inducing)
            rec = {"dataset": str(ds_name), "method": str(method),
                   "optimizer": str(g.get("optimizer", "adam+natgrad" if method == "svgp" else "lbfgs")),
                   "n_train": data.num_samples, "n_inputs": data.input_dim, "n_outputs": data.output_dim,
                   "num_inducing": int(b.num_inducing), "train_s": None, "cv_rmse": None,
                   "baseline_train_s": None, "baseline_cv_rmse": None}
            if not bool(b.get("baseline_only", False)):
                load0 = _loadavg()
                model, train_s = fit_from_config(data, g, int(cfg.seed))
                folds = cross_validate(data, g, int(b.folds), int(cfg.seed))
                rec.update(train_s=train_s, cv_rmse=np.mean([f["rmse"] for f in folds], axis=0).tolist(),
                           cv_rmse_folds=[np.asarray(f["rmse"]).tolist() for f in folds],
                           objective=_objective(model),
                           iterations_run=int(model.metadata.get("iterations_run", -1)),
                           stop_reason=model.metadata.get("stop_reason"), cv_folds=int(b.folds),
                           cv_train_s_mean=float(np.mean([f["train_s"] for f in folds])),
                           num_threads=resolve_threads(g.get("num_threads")), loadavg_before=load0,
                           loadavg_after=_loadavg())
                common.progress(f"[bench gp] {ds_name} {method}: {train_s:.2f} s "
                                f"({rec['iterations_run']} it, {rec['stop_reason']}), CV RMSE "
                                f"{np.round(rec['cv_rmse'], 4).tolist()} (load {rec['loadavg_after']})")
            rec.update(baseline_optimizer="adam", baseline_iterations=int(b.baseline_iterations),
                       baseline_learning_rate=float(b.baseline_learning_rate), machine=_machine())
            if int(b.baseline_iterations) > 0:
                rec.update(_baseline(cfg, data, str(ds_name), str(method), _baseline_config(b, str(method), g),
                                     cache))
                common.progress(f"[bench gp] {ds_name} {method} Adam-{b.baseline_iterations} baseline: "
                                f"{rec['baseline_train_s']} s, CV RMSE {rec['baseline_cv_rmse']} "
                                f"(parts done {rec['baseline_parts_done']})")
            rec = _merge_previous(str(b.out), rec)
            rec.update(_verdict(rec))
            records.append(rec)
            _write_gp(str(b.out), records)  # after every record: a long run leaves its finished part
    common.progress(f"[bench gp] wrote {b.out}.json")
    return {"records": records}


MAIN_KEYS = ("train_s", "cv_rmse", "cv_rmse_folds", "objective", "iterations_run", "stop_reason",
             "cv_folds", "cv_train_s_mean", "num_threads", "loadavg_before", "loadavg_after")


def _verdict(rec: dict) -> dict:
    """Per output: CV RMSE / baseline CV RMSE and whether it is no worse (<= 1), and the paired fold-by-fold
    difference (mean and its standard error over the K folds) -- the scale of what "no worse" can resolve."""
    if rec.get("cv_rmse") is None or rec.get("baseline_cv_rmse") is None:
        return {"cv_rmse_ratio": None, "cv_no_worse": None, "cv_diff_mean": None, "cv_diff_sem": None}
    ours, base = np.asarray(rec["cv_rmse"]), np.asarray(rec["baseline_cv_rmse"])
    out = {"cv_rmse_ratio": (ours / base).tolist(), "cv_no_worse": (ours <= base).tolist(),
           "cv_diff_mean": None, "cv_diff_sem": None}
    if rec.get("cv_rmse_folds") is not None and rec.get("baseline_cv_rmse_folds") is not None:
        diff = np.asarray(rec["cv_rmse_folds"]) - np.asarray(rec["baseline_cv_rmse_folds"])  # (K, P)
        out.update(cv_diff_mean=diff.mean(0).tolist(), cv_diff_sem=(diff.std(0, ddof=1) / np.sqrt(len(diff))).tolist())
    return out


def _merge_previous(out: str, rec: dict) -> dict:
    """With bench.baseline_only the main figures are not measured: take them from the previous <out>.json."""
    path = Path(out + ".json")
    if rec["train_s"] is not None or not path.exists():
        return rec
    for old in json.loads(path.read_text()):
        if (old.get("dataset"), old.get("method")) == (rec["dataset"], rec["method"]) and old.get("train_s"):
            return {**rec, **{k: old[k] for k in MAIN_KEYS if k in old}}
    return rec


def _write_gp(out: str, records: list[dict]) -> None:
    """Write <out>.json/.csv; records of (dataset, method) pairs this invocation did not run are kept from the
    previous file, so partial invocations (other datasets, methods or baseline parts) add up."""
    path = Path(out + ".json")
    path.parent.mkdir(parents=True, exist_ok=True)
    merged = {(r["dataset"], r["method"]): r for r in (json.loads(path.read_text()) if path.exists() else [])}
    merged.update({(r["dataset"], r["method"]): r for r in records})
    rows = list(merged.values())
    atomic_write_text(path, json.dumps(rows, indent=2) + "\n")
    atomic_write_text(out + ".csv", pd.DataFrame(rows).to_csv(index=False))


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
        q0, qd0 = common.initial_state(ccfg, robot.limits.nq)
        t0 = time.perf_counter()
        ctrl, _ = build_controller(ccfg, robot)
        setup_s = time.perf_counter() - t0
        ref = common.controller_reference(ccfg, robot, ctrl, steps + N)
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
            "system": str(b.system), "experiment": str(b.experiment), "controller": str(name), "horizon": N,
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
    merged = _merge_records(Path(out + ".json"), records, key=("system", "controller", "horizon", "qp_solver"))
    atomic_write_text(out + ".json", json.dumps(merged, indent=2) + "\n")
    atomic_write_text(out + ".csv", pd.DataFrame(merged).to_csv(index=False))
    common.progress(f"[bench] wrote {out}.json ({len(records)} new of {len(merged)} records)")
    return {"records": records}


def _merge_records(path: Path, new: list[dict], key: tuple[str, ...]) -> list[dict]:
    """Records of an earlier run at ``path`` (other systems, e.g. planar2 and ur10e benchmarked by separate
    invocations) followed by ``new``; an earlier record with the same ``key`` values is replaced."""
    if not path.exists():
        return list(new)
    try:
        old = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise LogError(path, f"not valid JSON ({exc})", "delete it to start a fresh benchmark file") from None
    if not isinstance(old, list):
        raise LogError(path, "expected a list of records", "delete it to start a fresh benchmark file")
    fresh = {tuple(r.get(k) for k in key) for r in new}
    return [r for r in old if tuple(r.get(k) for k in key) not in fresh] + list(new)
