"""`gpmpc bench gp` (``bench.target: gp``, conf/bench/gp.yaml): training time of all outputs and K-fold time-block
CV RMSE of each GP method, and the same two figures for an Adam baseline of that method, per data set.

The CV comparison is repeated for ``bench.cv_seeds`` seeds (k-means initialisation of the inducing inputs, SVGP
minibatch order) on both sides: one fit of either optimiser lands in one of several basins of the marginal
likelihood, and on the UR10e data the basin moves a single output's CV RMSE by more than the optimisers differ.
Writes a list of records to ``<bench.out>.json`` and ``.csv``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, open_dict

from gpmpc.errors import ConfigError
from gpmpc.stages import common
from gpmpc.stages.bench import read_records, write_records
from gpmpc.stages.bench_checks import check_gp_data, check_gp_settings
from gpmpc.stages.bench_gp_data import LBFGS_ONLY_KEYS as LBFGS_ONLY_KEYS
from gpmpc.stages.bench_gp_data import NEUTRAL_VALUES as NEUTRAL_VALUES
from gpmpc.stages.bench_gp_data import PRIOR_KEYS as PRIOR_KEYS
from gpmpc.stages.bench_gp_data import _baseline_config, _bench_dataset, _FitCache, _parts
from gpmpc.stages.bench_gp_numerics import NUMERICS_KEYS, numerics_figures, reference_figures
from gpmpc.stages.bench_machine import loadavg, machine


def _objective(model) -> list[float] | None:
    """Per-output training objective of a fitted full-batch model (log marginal likelihood / bound, nats); None
    for SVGP (its minibatch ELBO has no deterministic final value)."""
    return np.asarray(model.objective()).tolist() if hasattr(model, "objective") else None


def _seeds(b: DictConfig, seed: int) -> list[int]:
    """The CV seeds: ``seed``, ``seed + 1``, ... (bench.cv_seeds of them); the full-data fits use the first."""
    n = int(b.get("cv_seeds", 1))
    if n < 1:
        raise ConfigError("bench.cv_seeds", f"must be >= 1, got {n}", "set bench.cv_seeds=1 (one seed) or more")
    return [seed + i for i in range(n)]


def _cv_summary(rmse: np.ndarray, prefix: str) -> dict:
    """The per-seed, per-fold CV RMSE (S, K, P) as record fields: all folds, per-seed means, overall means."""
    return {
        f"{prefix}cv_rmse_folds": rmse.tolist(),
        f"{prefix}cv_rmse_seeds": rmse.mean(1).tolist(),
        f"{prefix}cv_rmse": rmse.mean((0, 1)).tolist(),
    }


def _baseline(
    cfg: DictConfig, data, ds_name: str, method: str, base: DictConfig, cache: _FitCache, seeds: list[int]
) -> dict:
    """Baseline figures, reusing cached fits; parts not in bench.baseline_parts and not cached stay missing.
    Fold parts run for every CV seed (named ``<seed>/<fold>`` in baseline_parts_done), ``full`` for the first."""
    from gpmpc.stages.cv import cross_validate_fold, fit_from_config, time_block_folds

    b, K = cfg.bench, int(cfg.bench.folds)
    allowed = _parts(b, K)
    cv_parts = [(s, str(k)) for s in seeds for k in range(K)] if bool(b.baseline_cv) else []
    todo = [(seeds[0], "full"), *cv_parts]
    folds = time_block_folds(data.num_samples, K)
    got: dict[tuple[int, str], dict] = {}
    for seed, part in todo:
        path = cache.path(data, ds_name, method, base, seed, part)
        hit = cache.get(path, part, data.output_dim)
        if hit is None and part in allowed:
            common.progress(
                f"[bench gp] {ds_name} {method} Adam-{b.baseline_iterations} baseline: seed {seed} "
                f"fit '{part}' (load {loadavg()})"
            )
            if part == "full":
                model, secs = fit_from_config(data, base, seed)
                hit = {
                    "train_s": secs,
                    "iterations_run": int(model.metadata.get("iterations_run", -1)),
                    "objective": _objective(model),
                }
            else:
                row = cross_validate_fold(data, base, folds[int(part)], seed)
                hit = {"train_s": row["train_s"], "rmse": np.asarray(row["rmse"]).tolist()}
            hit.update(loadavg=loadavg(), machine=machine())
            cache.put(path, hit)
        if hit is not None:
            got[(seed, part)] = hit
    have_cv = bool(cv_parts) and all(p in got for p in cv_parts)
    full = got.get((seeds[0], "full"))
    out = {
        "baseline_cv_rmse_folds": None,
        "baseline_cv_rmse_seeds": None,
        "baseline_cv_rmse": None,
        "baseline_cv_train_s_mean": None,
        "baseline_train_s": full["train_s"] if full else None,
        "baseline_objective": full.get("objective") if full else None,
        "baseline_parts_done": ["full"] * bool(full) + [f"{s}/{p}" for s, p in cv_parts if (s, p) in got],
    }
    if have_cv:
        rmse = np.array([[got[(s, str(k))]["rmse"] for k in range(K)] for s in seeds])  # (S, K, P)
        out.update(
            _cv_summary(rmse, "baseline_"),
            baseline_cv_train_s_mean=float(np.mean([got[p]["train_s"] for p in cv_parts])),
        )
    return out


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


def _main_figures(data, g: DictConfig, b: DictConfig, seeds: list[int]) -> dict:
    """Our fit of all outputs on the whole data set (timed; first seed) and K-fold CV for every seed."""
    from gpmpc.gp.kernels import resolve_threads
    from gpmpc.stages.cv import cross_validate, fit_from_config

    load0 = loadavg()
    model, train_s = fit_from_config(data, g, seeds[0])
    load1 = loadavg()
    numerics = numerics_figures(model, data)
    ref = b.get("reference", {}).get(str(g.method)) if b.get("reference") is not None else None
    numerics.update(reference_figures(data, g, ref, seeds[0], numerics))
    cv = [cross_validate(data, g, int(b.folds), s) for s in seeds]
    rmse = np.array([[f["rmse"] for f in folds] for folds in cv])  # (S, K, P)
    return {
        "train_s": train_s,
        "loadavg_after_fit": load1,
        **numerics,
        **_cv_summary(rmse, ""),
        "objective": _objective(model),
        "iterations_run": int(model.metadata.get("iterations_run", -1)),
        "stop_reason": model.metadata.get("stop_reason"),
        "cv_folds": int(b.folds),
        "cv_train_s_mean": float(np.mean([f["train_s"] for folds in cv for f in folds])),
        "num_threads": resolve_threads(g.get("num_threads")),
        "output_workers": resolve_threads(g.get("output_workers")) if "output_workers" in g else None,
        "loadavg_before": load0,
        "loadavg_after": loadavg(),
    }


def run_gp(cfg: DictConfig) -> dict[str, Any]:
    """`gpmpc bench gp`: one record per (dataset, method); see conf/bench/gp.yaml."""
    b = cfg.bench
    check_gp_settings(b)
    cache = _FitCache(b.get("baseline_cache"))
    seeds = _seeds(b, int(cfg.seed))
    read_records(Path(str(b.out) + ".json"))  # a damaged merge target fails now, not after the fits
    datasets = {str(name): _bench_dataset(cfg, str(name)) for name in b.datasets}
    for name, data in datasets.items():
        check_gp_data(b, name, data.num_samples)
    _warm_up(b)
    records = []
    for ds_name, data in datasets.items():
        for method in b.compare:
            g = b.methods[method].copy()
            g.num_inducing = int(b.num_inducing)
            rec = {
                "dataset": str(ds_name),
                "method": str(method),
                "optimizer": str(g.get("optimizer", "adam+natgrad" if method == "svgp" else "lbfgs")),
                "n_train": data.num_samples,
                "n_inputs": data.input_dim,
                "n_outputs": data.output_dim,
                "num_inducing": int(b.num_inducing),
                "seeds": seeds,
                "train_s": None,
                "cv_rmse": None,
                "baseline_train_s": None,
                "baseline_cv_rmse": None,
            }
            if not bool(b.get("baseline_only", False)):
                rec.update(_main_figures(data, g, b, seeds))
                if rec.get("objective_jitter_free") is not None:
                    common.progress(
                        f"[bench gp] {ds_name} {method}: bound {np.round(rec['objective'], 1).tolist()}, "
                        f"jitter-free {np.round(rec['objective_jitter_free'], 1).tolist()}, reference "
                        f"{np.round(rec.get('reference_objective_jitter_free') or [], 1).tolist()}; effective rank "
                        f"{rec['effective_rank']}; export variance rel. error {rec['export_var_rel_err_max']:.1e}"
                    )
                common.progress(
                    f"[bench gp] {ds_name} {method}: {rec['train_s']:.2f} s "
                    f"({rec['iterations_run']} it, {rec['stop_reason']}), CV RMSE "
                    f"{np.round(rec['cv_rmse'], 4).tolist()} over seeds {seeds} "
                    f"(load {rec['loadavg_after']})"
                )
            rec.update(
                baseline_optimizer="adam",
                baseline_iterations=int(b.baseline_iterations),
                baseline_learning_rate=float(b.baseline_learning_rate),
                machine=machine(),
            )
            if int(b.baseline_iterations) > 0:
                rec.update(
                    _baseline(cfg, data, str(ds_name), str(method), _baseline_config(b, str(method), g), cache, seeds)
                )
                base_cv = rec["baseline_cv_rmse"]
                common.progress(
                    f"[bench gp] {ds_name} {method} Adam-{b.baseline_iterations} baseline: "
                    f"{rec['baseline_train_s']} s, CV RMSE "
                    f"{None if base_cv is None else np.round(base_cv, 4).tolist()} "
                    f"(parts done {rec['baseline_parts_done']})"
                )
            rec = _merge_previous(str(b.out), rec)
            rec.update(_verdict(rec, float(b.noise_sems)))
            records.append(rec)
            # after every record: a long run leaves its finished part; records of (dataset, method) pairs this
            # invocation did not run are kept from the previous file, so partial invocations add up
            write_records(str(b.out), records, key=("dataset", "method"))
    common.progress(f"[bench gp] wrote {b.out}.json")
    return {"records": records}


MAIN_KEYS = (
    "train_s",
    "loadavg_after_fit",
    *NUMERICS_KEYS,
    "cv_rmse",
    "cv_rmse_folds",
    "cv_rmse_seeds",
    "objective",
    "iterations_run",
    "stop_reason",
    "cv_folds",
    "cv_train_s_mean",
    "num_threads",
    "output_workers",
    "loadavg_before",
    "loadavg_after",
)


def _verdict(rec: dict, noise_sems: float) -> dict:
    """Per output: CV RMSE / baseline CV RMSE (both averaged over seeds and folds) and whether it is no worse
    (<= 1); the paired difference d_k = mean over seeds of (ours - baseline) on fold k, its mean and standard error
    over the K folds, and whether the mean is within ``noise_sems`` standard errors of no difference or below. With
    two or more seeds also the baseline's spread against itself: the largest ratio of one seed's CV RMSE (mean over
    the folds) to the other seeds' (``baseline_seed_ratio_max``), i.e. how much worse the baseline is than itself
    with another k-means start -- the resolution of any per-output comparison with it."""
    keys = (
        "cv_rmse_ratio",
        "cv_no_worse",
        "cv_diff_mean",
        "cv_diff_sem",
        "cv_no_worse_within_noise",
        "baseline_seed_ratio_max",
    )
    if rec.get("cv_rmse") is None or rec.get("baseline_cv_rmse") is None:
        return dict.fromkeys(keys)
    ours, base = np.asarray(rec["cv_rmse"]), np.asarray(rec["baseline_cv_rmse"])
    out = dict.fromkeys(keys) | {"cv_rmse_ratio": (ours / base).tolist(), "cv_no_worse": (ours <= base).tolist()}
    a, c = np.asarray(rec.get("cv_rmse_folds")), np.asarray(rec.get("baseline_cv_rmse_folds"))
    if a.ndim == 3 and a.shape == c.shape:  # (S, K, P) on both sides, the same seeds and folds
        d = (a - c).mean(0)  # (K, P)
        mean, sem = d.mean(0), d.std(0, ddof=1) / np.sqrt(len(d))
        out.update(
            cv_diff_mean=mean.tolist(),
            cv_diff_sem=sem.tolist(),
            cv_no_worse_within_noise=(mean <= noise_sems * sem).tolist(),
        )
    if c.ndim == 3 and c.shape[0] > 1:
        per_seed = c.mean(1)  # (S, P)
        others = (per_seed.sum(0) - per_seed) / (len(per_seed) - 1)
        out["baseline_seed_ratio_max"] = (per_seed / others).max(0).tolist()
    return out


def _merge_previous(out: str, rec: dict) -> dict:
    """With bench.baseline_only the main figures are not measured: take them from the previous <out>.json (its
    record of the same data set, method and seeds)."""
    if rec["train_s"] is not None:
        return rec
    for old in read_records(Path(out + ".json")):
        key = ("dataset", "method", "seeds")
        if all(old.get(k) == rec[k] for k in key) and old.get("train_s"):
            return {**rec, **{k: old[k] for k in MAIN_KEYS if k in old}}
    return rec
