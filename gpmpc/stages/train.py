"""`gpmpc train`: fit the residual GP (eq. 4.33) on a collected closed-loop log."""

from __future__ import annotations

from typing import Any

import numpy as np
from omegaconf import DictConfig

from gpmpc.control.double_integrator import disturbance_matrix, exact_discretisation
from gpmpc.errors import ConfigError, LogError
from gpmpc.gp import GPDataset, residual_dataset
from gpmpc.logs.reader import LogData, read_log
from gpmpc.logs.writer import LogWriter
from gpmpc.stages import common
from gpmpc.stages.cv import fit_with_history
from gpmpc.stages.provenance import check_collect_log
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


T_STATE, T_INPUT = "/state/measured", "/control/u"

#: Allowed deviation of a log time from the sampling grid t_0 + k t_s, as a share of t_s. MCAP stores integer
#: nanoseconds (round(t 1e9)), so a genuine log is on the grid to within ~1 ns; 1e-3 t_s is a generous margin that
#: still refuses any dropped, duplicated or shifted sample.
TIME_TOLERANCE = 1e-3


def _remake_fix(log: LogData) -> str:
    """How to re-create ``log``: the stage and experiment its run metadata names (a collect log by default)."""
    run = log.metadata.get("run", {})
    stage = run.get("stage") if run.get("stage") in ("collect", "evaluate") else "collect"
    return f"re-create it with `gpmpc {stage} experiment={run.get('experiment', '<experiment>')}`"


def trajectory_from_log(log: LogData, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The measured states x (T+1, 2 nq) = [q, qd] and applied inputs u (T, nq) of a closed-loop log, checked
    against the layout :func:`gpmpc.closed_loop.run_closed_loop` writes: state k and input k at t_0 + k t_s
    (k < T), one more state at t_0 + T t_s; q, qd and u of one length nq (the log's own joint count).

    Raises LogError (log path, topic, fix) for an empty topic, mismatched vector lengths, message counts off that
    layout, and times that are not strictly increasing, not on the t_s grid or where states and inputs differ.
    """
    if not (np.isfinite(ts) and ts > 0):
        raise ConfigError("sim.control_period", f"must be a positive number of seconds, got {ts}", "e.g. 0.01")
    fix = _remake_fix(log)
    for topic in (T_STATE, T_INPUT):
        if len(log.topic(topic)) == 0:
            raise LogError(log.path, f"topic '{topic}' has no messages", fix)
    q, qd, u = log.vector(T_STATE, "q"), log.vector(T_STATE, "qd"), log.vector(T_INPUT, "u")
    nq = q.shape[1]
    for name, arr in ((f"{T_STATE}.qd", qd), (f"{T_INPUT}.u", u)):
        if arr.shape[1] != nq:
            raise LogError(
                log.path,
                f"'{name}' has length {arr.shape[1]} but '{T_STATE}.q' has {nq} (the robot's joint count)",
                fix,
            )
    if q.shape[0] != u.shape[0] + 1:
        raise LogError(
            log.path,
            f"'{T_STATE}' has {q.shape[0]} messages and '{T_INPUT}' {u.shape[0]}: a collect log has one state per "
            f"input plus the final state ({u.shape[0] + 1} states for {u.shape[0]} inputs)",
            fix,
        )
    tol = TIME_TOLERANCE * ts
    t_x, t_u = (log.topic(name)["t"].to_numpy(dtype=float) for name in (T_STATE, T_INPUT))
    for topic, t in ((T_STATE, t_x), (T_INPUT, t_u)):
        step = np.diff(t)
        if (step <= 0).any():
            i = int(np.argmax(step <= 0)) + 1
            raise LogError(
                log.path,
                f"'{topic}' times are not strictly increasing: row {i} at t = {float(t[i])!r} s, row {i - 1} at "
                f"t = {float(t[i - 1])!r} s",
                fix,
            )
    off = np.abs(t_x - (t_x[0] + ts * np.arange(t_x.shape[0])))
    if (off > tol).any():
        i = int(np.argmax(off > tol))
        raise LogError(
            log.path,
            f"'{T_STATE}' times are not evenly spaced at t_s = {ts} s: row {i} at t = {float(t_x[i])!r} s, expected "
            f"{float(t_x[0] + i * ts)!r} s (tolerance {tol:.3g} s)",
            f"{fix}, or set sim.control_period to the log's sampling time",
        )
    off = np.abs(t_u - t_x[:-1])
    if (off > tol).any():
        i = int(np.argmax(off > tol))
        raise LogError(
            log.path,
            f"'{T_INPUT}' row {i} at t = {float(t_u[i])!r} s does not line up with '{T_STATE}' row {i} at "
            f"t = {float(t_x[i])!r} s (tolerance {tol:.3g} s)",
            fix,
        )
    return np.hstack([q, qd]), u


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
        twice = sorted({v for v in variants if variants.count(v) > 1})
        if twice:  # the same log twice would weigh its samples double and pass them off as independent data
            raise ConfigError(
                "train_collect_variants", f"names {twice} more than once", "list each collect variant once"
            )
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
