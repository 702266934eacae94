"""`gpmpc cv`: K-fold cross-validation of the GP methods on one experiment's collect log (Fig. 6.14, Fig. 6.31).

Folds are contiguous time blocks (see conf/cv/default.yaml for why). Two studies:
* ``methods``: every method of ``cv.compare`` (FITC vs VFE vs SVGP, Fig. 6.31) with its own gp config;
* ``inducing``: the M~ sweep of ``cv.sweep_method`` over ``cv.sweep_num_inducing`` (Fig. 6.14).
Each writes results/<experiment>/cv_<study>.csv (per output: RMSE mean and std over folds, training time)
and cv_<study>_folds.csv (one row per fold and output) and a figure results/figures/cv_<study>_<experiment>.png.
Training times are for all P outputs at once (one batched torch computation); ``train_s_per_output`` = train_s / P.
"""

from __future__ import annotations

import contextlib
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, ListConfig

from gpmpc.atomic import atomic_write_text, output_group
from gpmpc.errors import ConfigError
from gpmpc.gp import GPDataset, GPModel, fit_gp
from gpmpc.gp.training import with_exact_ml_hyperparameters
from gpmpc.logs.reader import read_log
from gpmpc.stages import common
from gpmpc.stages.config_check import refuse_repeats
from gpmpc.stages.provenance import check_collect_log

STUDIES = ("methods", "inducing")


def time_block_folds(n: int, k: int) -> list[np.ndarray]:
    """Test indices of ``k`` contiguous, near-equal time blocks covering 0..n-1 (in order)."""
    if not isinstance(k, int) or k < 2 or k > n:
        raise ConfigError("cv.folds", f"must be an integer in [2, N={n}], got {k!r}", "use e.g. cv.folds=5")
    return np.array_split(np.arange(n), k)


# gp/<method>.yaml keys passed to fit_gp only when the config sets them (absent -> fit_gp's documented default)
OPTIONAL_GP_KEYS = (
    "optimizer",
    "tolerance",
    "grad_tolerance",
    "tolerance_window",
    "history_size",
    "jitter",
    "num_threads",
    "train_inducing",
    "init_lengthscale",
    "init_signal_var",
    "init_noise_var",
    "init_q",
    "q_update",
    "natgrad_step",
    "final_lr_fraction",
    "final_q",
    "restarts",
    "warm_start_steps",
    "warm_start_learning_rate",
    "lbfgs_outputs",
    "lengthscale_prior_std",
    "lengthscale_prior_median",
    "reinit_rounds",
    "reinit_tolerance",
    "output_workers",
)


def optional_gp_args(g: DictConfig) -> dict[str, Any]:
    """The OPTIONAL_GP_KEYS that ``g`` sets, as fit_gp keyword arguments."""
    return {k: g[k] for k in OPTIONAL_GP_KEYS if k in g}


def fit_from_config(data: GPDataset, g: DictConfig, seed: int) -> tuple[GPModel, float]:
    """Train the GP described by one gp/<method>.yaml config (as `gpmpc train` does); returns (model, seconds)."""
    model, _, seconds = fit_with_history(data, g, seed)
    return model, seconds


def fit_with_history(data: GPDataset, g: DictConfig, seed: int, progress=None) -> tuple[GPModel, Any, float]:
    """:func:`fit_from_config` with the training history and ``progress(iteration, total, objective)``; returns
    (model, history, seconds), the exact-ML hyperparameter step of gp.hyperparameters included."""
    t0 = time.perf_counter()
    model, history = fit_gp(
        data,
        str(g.method),
        num_inducing=int(g.num_inducing),
        iterations=int(g.iterations),
        learning_rate=float(g.learning_rate),
        batch_size=int(g.batch_size),
        noise_std_floor=float(g.noise_std_floor),
        init_inducing=str(g.init_inducing),
        seed=seed,
        log_every=int(g.log_every),
        device=str(g.device),
        progress=progress,
        **optional_gp_args(g),
    )
    hyper = str(g.get("hyperparameters", "elbo"))
    if hyper == "exact_ml" and g.method == "svgp":
        model = with_exact_ml_hyperparameters(
            model, data, iterations=int(g.exact_ml_iterations), seed=seed, noise_std_floor=float(g.noise_std_floor)
        )
    elif hyper not in ("elbo", "exact_ml"):
        raise ConfigError("gp.hyperparameters", f"unknown choice '{hyper}'", "use 'elbo' or 'exact_ml'")
    return model, history, time.perf_counter() - t0


def cross_validate_fold(data: GPDataset, g: DictConfig, test: np.ndarray, seed: int) -> dict[str, Any]:
    """Train on all samples but ``test`` (indices), evaluate on ``test``: n_train, n_test, rmse (P,), train_s."""
    train = np.setdiff1d(np.arange(data.num_samples), test)
    tr = GPDataset(data.Z[train], data.Y[train], data.input_names, data.output_names)
    model, secs = fit_from_config(tr, g, seed)
    mean, _ = model.predict(data.Z[test])
    rmse = np.sqrt(np.mean((mean - data.Y[test]) ** 2, axis=0))
    return {"n_train": int(train.size), "n_test": int(test.size), "rmse": rmse, "train_s": secs}


def cross_validate(data: GPDataset, g: DictConfig, k: int, seed: int) -> list[dict[str, Any]]:
    """K-fold time-block CV of one gp config. One record per fold: fold, n_train, n_test, rmse (P,), train_s."""
    return [
        {"fold": i, **cross_validate_fold(data, g, test, seed)}
        for i, test in enumerate(time_block_folds(data.num_samples, k))
    ]


def summarise(label: dict[str, Any], folds: list[dict[str, Any]], outputs: list[str]) -> tuple[list, list]:
    """(summary rows per output, fold rows per output) for one CV run; ``label`` columns prefix every row."""
    rmse = np.array([f["rmse"] for f in folds])  # (K, P)
    secs = np.array([f["train_s"] for f in folds])
    P = rmse.shape[1]
    summary = [
        {
            **label,
            "output": name,
            "rmse_mean": float(rmse[:, j].mean()),
            "rmse_std": float(rmse[:, j].std()),
            "train_s_mean": float(secs.mean()),
            "train_s_std": float(secs.std()),
            "train_s_per_output": float(secs.mean() / P),
            "folds": len(folds),
        }
        for j, name in enumerate(outputs)
    ]
    per_fold = [
        {
            **label,
            "fold": f["fold"],
            "output": name,
            "rmse": float(f["rmse"][j]),
            "train_s": f["train_s"],
            "n_train": f["n_train"],
            "n_test": f["n_test"],
        }
        for f in folds
        for j, name in enumerate(outputs)
    ]
    return summary, per_fold


def _method_cfg(cfg: DictConfig, name: str, field: str) -> DictConfig:
    """The gp config ``cv.methods.<name>`` that the user's ``field`` (cv.compare / cv.sweep_method) asks for."""
    methods = cfg.cv.get("methods")
    if not isinstance(methods, DictConfig) or not methods:
        raise ConfigError(
            "cv.methods",
            f"must map method names to gp configs, got {methods!r}",
            "keep conf/cv/default.yaml's defaults, e.g. `- /gp@methods.fitc: fitc`",
        )
    known = [str(m) for m in methods]
    if name not in methods:
        raise ConfigError(
            field,
            f"unknown method '{name}' (the methods of cv.methods are {known})",
            f"choose from {known}, or add a gp config to cv.methods "
            "(conf/cv/default.yaml defaults, e.g. `- /gp@methods.exact: exact`)",
        )
    g = methods[name]
    if not isinstance(g, DictConfig) or "method" not in g:
        raise ConfigError(
            f"cv.methods.{name}",
            f"must be a gp config (a gp/<method>.yaml mapping with a 'method' key), got {g!r}",
            f"drop the override of cv.methods.{name}, or set its keys, e.g. cv.methods.{name}.iterations=100",
        )
    return g


@contextlib.contextmanager
def _gp_fields_as(prefix: str, num_inducing_field: str | None = None) -> Iterator[None]:
    """Re-label a ConfigError of the shared gp code (field ``gp.<key>``, as `gpmpc train` names it) with the cv field
    the user set: ``<prefix>.<key>`` (e.g. cv.methods.vfe.num_inducing), ``num_inducing_field`` for gp.num_inducing
    when the M~ comes from elsewhere (cv.sweep_num_inducing)."""
    try:
        yield
    except ConfigError as err:
        if not err.field.startswith("gp."):
            raise

        def cv_field(key: str) -> str:
            return num_inducing_field if key == "num_inducing" and num_inducing_field else f"{prefix}.{key}"

        field = cv_field(err.field[len("gp.") :])
        fix = re.sub(r"\bgp\.(\w+)", lambda m: cv_field(m.group(1)), err.fix)
        if field not in fix:
            fix = f"{fix} (set {field})" if fix else f"set {field}"
        raise ConfigError(field, err.problem, fix) from err


def _write(exp_dir: Path, study: str, summary: list, per_fold: list, figure) -> dict[str, Any]:
    """A study's tables and its figure (``figure(summary DataFrame)`` -> path), replaced together (and, under
    `gpmpc cv`, together with the other study's: pipeline/cv.py runs the stage grouped)."""
    exp_dir.mkdir(parents=True, exist_ok=True)
    path = exp_dir / f"cv_{study}.csv"
    with output_group():
        atomic_write_text(exp_dir / f"cv_{study}_folds.csv", pd.DataFrame(per_fold).to_csv(index=False))
        atomic_write_text(path, pd.DataFrame(summary).to_csv(index=False))
        fig = figure(pd.DataFrame(summary))
    return {"csv": str(path), "figure": str(fig), "summary": summary}


def _as_list(value: Any, field: str, example: str) -> list:
    """A non-empty list without repeated entries (a repeat would run, and tabulate, the same CV twice)."""
    if not isinstance(value, ListConfig | list) or not value:
        raise ConfigError(field, f"must be a non-empty list, got {value!r}", f"e.g. {field}={example}")
    items = list(value)
    refuse_repeats([str(v) for v in items], field, f"list each entry once, e.g. {field}={example}")
    return items


def _inducing_in_range(m: Any, n_train: int, field: str, fix: str) -> int:
    if isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= n_train:
        raise ConfigError(
            field, f"{m!r} is not an integer in [1, {n_train}] (the smallest fold's training samples)", fix
        )
    return m


def _check_studies(cfg: DictConfig, studies: list, n_train: int) -> tuple[list[str], list[int]]:
    """Every method and M~ of the chosen studies before any fit (each fold trains on at least ``n_train``); returns
    (methods compared, M~ of the sweep), empty for a study not run."""
    c = cfg.cv
    compare, sweep = [], []
    if "methods" in studies:
        compare = [str(n) for n in _as_list(c.get("compare"), "cv.compare", "[fitc,vfe,svgp]")]
        for name in compare:
            g = _method_cfg(cfg, name, "cv.compare")
            if str(g.method) != "exact":  # the exact GP ignores num_inducing
                field = f"cv.methods.{name}.num_inducing"
                _inducing_in_range(
                    g.get("num_inducing"), n_train, field, f"use at most {n_train}, e.g. {field}={min(20, n_train)}"
                )
    if "inducing" in studies:
        g = _method_cfg(cfg, str(c.get("sweep_method")), "cv.sweep_method")
        if str(g.method) == "exact":
            raise ConfigError(
                "cv.sweep_method",
                f"'{c.sweep_method}' is the exact GP, which has no inducing points",
                "e.g. cv.sweep_method=vfe",
            )
        sweep = _as_list(c.get("sweep_num_inducing"), "cv.sweep_num_inducing", "[5,10,20]")
        for m in sweep:
            _inducing_in_range(m, n_train, "cv.sweep_num_inducing", "e.g. cv.sweep_num_inducing=[5,10,20]")
    return compare, sweep


def run(cfg: DictConfig) -> dict[str, Any]:
    from gpmpc.stages.figures import cv_inducing, cv_methods
    from gpmpc.stages.train import dataset_from_log

    c = cfg.cv
    exp = str(cfg.experiment.name)
    studies = _as_list(c.get("studies"), "cv.studies", "[methods,inducing]")
    unknown = [s for s in studies if s not in STUDIES]
    if unknown:
        raise ConfigError("cv.studies", f"unknown studies {unknown}", f"choose from {list(STUDIES)}")
    src = common.collect_log_path(cfg)
    log = read_log(
        src,
        producer=common.producer(cfg, "collect", f"gpmpc collect experiment={exp}"),
        require_topics=("/state/measured", "/control/u"),
    )
    check_collect_log(cfg, log, exp)
    data = dataset_from_log(log, float(cfg.sim.control_period))
    k, seed = int(c.folds), int(cfg.seed)
    time_block_folds(data.num_samples, k)  # validate K before any training
    compare, sweep = _check_studies(cfg, studies, data.num_samples - -(-data.num_samples // k))  # smallest train set
    exp_dir = Path(cfg.paths.results_dir) / exp
    fig_dir = Path(cfg.paths.results_dir) / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    out: dict[str, Any] = {}
    label = f"[cv {exp}]"
    common.progress(f"{label} N={data.num_samples}, {k} contiguous time-block folds")
    studies_total = len(compare) + len(sweep)
    clock, done = common.ProgressClock(), 0
    if compare:
        summary, per_fold = [], []
        for name in compare:
            g = _method_cfg(cfg, name, "cv.compare")
            with _gp_fields_as(f"cv.methods.{name}"):
                folds = cross_validate(data, g, k, seed)
            s, f = summarise({"method": name, "num_inducing": int(g.num_inducing)}, folds, data.output_names)
            summary += s
            per_fold += f
            done += 1
            rmses = ", ".join(f"{r['rmse_mean']:.4g}±{r['rmse_std']:.2g}" for r in s)
            common.progress(
                f"{label} {clock.line(done, studies_total, 'CV runs')}; {name}: RMSE {rmses}"
                + f"; {s[0]['train_s_mean']:.2f} s per fit ({s[0]['train_s_per_output']:.2f} s/output)"
            )
        out["methods"] = _write(exp_dir, "methods", summary, per_fold, lambda df: cv_methods(exp, df, fig_dir))
    if sweep:
        name = str(c.sweep_method)
        base = _method_cfg(cfg, name, "cv.sweep_method")
        summary, per_fold = [], []
        for m in sweep:
            g = base.copy()
            g.num_inducing = int(m)
            with _gp_fields_as(f"cv.methods.{name}", "cv.sweep_num_inducing"):
                folds = cross_validate(data, g, k, seed)
            s, f = summarise({"method": name, "num_inducing": int(m)}, folds, data.output_names)
            summary += s
            per_fold += f
            done += 1
            rmses = ", ".join(f"{r['rmse_mean']:.4g}" for r in s)
            common.progress(f"{label} {clock.line(done, studies_total, 'CV runs')}; {name} M={m}: RMSE {rmses}")
        out["inducing"] = _write(exp_dir, "inducing", summary, per_fold, lambda df: cv_inducing(exp, df, fig_dir))
    return out
