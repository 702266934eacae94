"""`gpmpc train`: fit the residual GP (eq. 4.33) on a collected closed-loop log."""

from __future__ import annotations

from typing import Any

import numpy as np
from omegaconf import DictConfig

from gpmpc.control.double_integrator import disturbance_matrix, exact_discretisation
from gpmpc.errors import ConfigError
from gpmpc.gp import GPDataset, residual_dataset
from gpmpc.logs.reader import LogData, read_log
from gpmpc.logs.writer import LogWriter
from gpmpc.stages import common
from gpmpc.stages.config_check import refuse_repeats
from gpmpc.stages.cv import fit_with_history
from gpmpc.stages.provenance import check_collect_log
from gpmpc.stages.run_log_checks import trajectory_from_log
from gpmpc.stages.variants import checked_suffix

T_TRAINING = "/gp/training"


#: What each optimiser stop reason means (gpmpc/gp/optimise.py, lbfgs_batched.py).
STOP_MEANINGS = {
    "tolerance": "the objective's relative change fell below gp.tolerance",
    "grad_tolerance": "the largest gradient entry fell below gp.grad_tolerance",
    "iterations": "the iteration cap gp.iterations was reached",
}


def stop_text(metadata: dict[str, Any], iterations: int) -> str:
    """Why training stopped, from the artifact's metadata (one reason, or one per output); a method without early
    stopping (SVGP, Adam) runs all ``iterations``."""
    reason = metadata.get("stop_reason")
    if reason is None:
        return f"ran all {iterations} iterations"
    reasons = [reason] if isinstance(reason, str) else list(reason)
    if len(set(reasons)) == 1:
        return f"stopped: {STOP_MEANINGS.get(reasons[0], reasons[0])}"
    return "stopped per output: " + ", ".join(f"{i}: {r}" for i, r in enumerate(reasons))


def dataset_from_log(log: LogData, ts: float) -> GPDataset:
    """Inputs z_k = [q_k, qd_k, u_k], targets y_k = B_d^+ (x_{k+1} - A x_k - B u_k) (eqs. 4.33, 5.3, 5.8), from
    the checked trajectory of :func:`trajectory_from_log`."""
    x, u = trajectory_from_log(log, ts)
    nq = u.shape[1]
    A, B = exact_discretisation(nq, ts)
    Bd = disturbance_matrix(nq, ts)
    names = [f"q{i + 1}" for i in range(nq)] + [f"qd{i + 1}" for i in range(nq)] + [f"u{i + 1}" for i in range(nq)]
    return residual_dataset(
        x, u, lambda xk, uk: xk @ A.T + uk @ B.T, Bd, input_names=names, output_names=[f"d{i + 1}" for i in range(nq)]
    )


def flat_record(rec: dict[str, Any]) -> dict[str, Any]:
    """Split per-output matrices (e.g. lengthscales (P, D)) into one vector field per output: name_out<j>."""
    out: dict[str, Any] = {}
    for key, value in rec.items():
        arr = np.asarray(value)
        if arr.ndim == 2:
            out.update({f"{key}_out{j + 1}": row for j, row in enumerate(arr)})
        else:
            out[key] = value
    return out


def _collect_log(cfg: DictConfig, exp: str, variant: str | None) -> LogData:
    """The experiment's collect log of this run (variant None) or of the given collect path variant, checked."""
    if variant is None:
        src, command = common.collect_log_path(cfg), common.producer(cfg, "collect", f"gpmpc collect experiment={exp}")
    else:
        src = common.collect_log_path(cfg).parent / f"collect{variant}.mcap"
        command = f"gpmpc collect experiment={exp} with the settings of collect variant '{variant}'" + (
            f" (paths.variant={variant})" if variant else ""
        )
    log = read_log(src, producer=command, require_topics=("/state/measured", "/control/u"))
    check_collect_log(cfg, log, exp, variant=variant)
    return log


def training_data(cfg: DictConfig, exp: str) -> tuple[GPDataset, list[str]]:
    """The residual data set (4.33) of this run's collect log, or of the collect logs of ``train_collect_variants``
    appended in order (each log's residuals from its own consecutive samples); and the source paths."""
    variants = cfg.get("train_collect_variants")
    if variants is not None and len(variants) == 0:
        raise ConfigError(
            "train_collect_variants", "is an empty list", 'use null (this run\'s collect log) or e.g. ["", _x100]'
        )
    if variants is not None:
        variants = [checked_suffix(v, "train_collect_variants") for v in variants]
        # the same log twice would weigh its samples double and pass them off as independent data
        refuse_repeats(variants, "train_collect_variants", "list each collect variant once")
    logs = [_collect_log(cfg, exp, None)] if variants is None else [_collect_log(cfg, exp, v) for v in variants]
    parts = [dataset_from_log(log, float(cfg.sim.control_period)) for log in logs]
    first = parts[0]
    data = GPDataset(
        np.concatenate([d.Z for d in parts]),
        np.concatenate([d.Y for d in parts]),
        input_names=first.input_names,
        output_names=first.output_names,
    )
    return data, [str(log.path) for log in logs]


def run(cfg: DictConfig) -> dict[str, Any]:
    from gpmpc.stages.gp_eval import evaluate_on, heldout_data

    exp = str(cfg.experiment.name)
    other = cfg.get("eval_on")
    if other is not None and str(other) == exp:  # its "held-out" RMSE would be the training RMSE
        raise ConfigError(
            "eval_on", f"is the training experiment '{exp}' itself", "name another experiment (e.g. planar2_test)"
        )
    data, sources = training_data(cfg, exp)
    held = None if other is None else heldout_data(cfg, str(other))  # before training: a bad eval_on fails at once
    src = sources[0] if len(sources) == 1 else sources
    g = cfg.gp
    label = f"[train {exp} {g.method}]"
    common.announce_variant(cfg, "train", label)
    if len(sources) > 1:
        common.progress(f"{label} training on {len(sources)} collect logs: {', '.join(sources)}")
    common.progress(f"{label} N={data.Z.shape[0]} samples, D={data.Z.shape[1]} inputs, P={data.Y.shape[1]} outputs")
    every = max(1, int(g.iterations) // 10)

    clock = common.ProgressClock()

    def report(it: int, total: int, objective: float) -> None:
        if it % every == 0 or it == total:
            common.progress(f"{label} {clock.line(it, total, 'iterations')}, objective {objective:.4g}")

    if str(g.get("hyperparameters", "elbo")) == "exact_ml" and g.method == "svgp":
        common.progress(f"{label} kernel hyperparameters by exact type-II ML (gp.hyperparameters=exact_ml)")
    model, history, train_s = fit_with_history(data, g, int(cfg.seed), progress=report)
    mean, _ = model.predict(data.Z)
    rmse = np.sqrt(np.mean((mean - data.Y) ** 2, axis=0))
    model.metadata.update(
        {
            "experiment": exp,
            "variant": common.path_variant(cfg, "train"),  # checked by controller=gp_mpc (provenance.check_gp_artifact)
            "source_log": src,
            "train_s": train_s,
            "seed": int(cfg.seed),
            "train_rmse": rmse.tolist(),
        }
    )
    heldout = None
    if other is not None:
        heldout = evaluate_on(cfg, model, str(other), held)
        model.metadata["heldout"] = {k: heldout[k] for k in ("experiment", "n", "rmse", "mae", "coverage_2sigma")}
        common.progress(
            f"{label} held-out RMSE per output on {other}: {np.round(heldout['rmse'], 5).tolist()} "
            f"(±2σ coverage {np.round(heldout['coverage_2sigma'], 3).tolist()}); wrote {heldout['csv']}, "
            f"{heldout['figure']}"
        )
    out = common.gp_artifact_path(cfg)
    model.save(out)
    with LogWriter(common.gp_training_log_path(cfg), metadata=common.run_metadata(cfg, "train")) as w:
        for rec in history.records():  # log time = iteration x 1 ms (a training "clock" for Foxglove)
            w.write(T_TRAINING, float(rec["iteration"]) * 1e-3, flat_record(rec))
    common.progress(
        f"{label} wrote {out} in {train_s:.1f} s ({stop_text(model.metadata, int(g.iterations))}); "
        f"training RMSE per output {np.round(rmse, 5).tolist()}"
    )
    result = {"path": str(out), "train_s": train_s, "train_rmse": rmse.tolist()}
    if heldout is not None:
        result["heldout"] = heldout
    return result
