"""GP figures of `gpmpc tabulate`: training curve (Fig. 6.11), hyperparameter evolution (Fig. 6.12), the GP's
predicted and the true disturbance on a test trajectory (Fig. 6.13) and in closed loop (Figs. 6.17, 6.28, ...).
Disturbances d = B_d^+ (x_{k+1} - A x_k - B u_k) are joint accelerations [rad/s^2] (eqs. 4.33, 5.8)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gpmpc import closed_loop as ch
from gpmpc.errors import LogError
from gpmpc.logs.reader import LogData, lookup, lookup_number
from gpmpc.stages.figures_common import plt, run_config, save, title
from gpmpc.stages.train import T_TRAINING, dataset_from_log

D_UNIT = "rad/s²"
#: the objective each method maximises (TrainingHistory.objective)
OBJECTIVES = {
    "svgp": "ELBO",
    "vfe": "collapsed bound (VFE)",
    "fitc": "log marginal likelihood (FITC)",
    "exact": "log marginal likelihood",
}


def _disturbances(log: LogData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, true d, GP mean, GP std) of a GP-MPC run, true d from the log's own states and inputs."""
    ts = lookup_number(run_config(log), "sim", "control_period")  # the run's own t_s
    if ts is None:
        raise LogError(log.path, "its run config (metadata 'run.config') has no number sim.control_period")
    data = dataset_from_log(log, ts)
    mean, var = log.vector(ch.T_GP, "mean"), log.vector(ch.T_GP, "var")
    for name, arr in (("mean", mean), ("var", var)):
        if arr.shape[1] != data.Y.shape[1]:
            raise LogError(
                log.path,
                f"'{ch.T_GP}.{name}' has length {arr.shape[1]}, expected {data.Y.shape[1]} (one per joint)",
                "re-create it with `gpmpc evaluate` (controller=gp_mpc)",
            )
    t = log.topic(ch.T_GP)["t"].to_numpy()
    n = min(len(t), data.Y.shape[0])
    return t[:n], data.Y[:n], mean[:n], np.sqrt(np.maximum(var[:n], 0.0))


def gp_disturbance(exp: str, log: LogData, out: Path) -> Path:
    """Figs. 6.17, 6.28, 6.40, 6.48, 6.57, D.14: GP mean ±2σ and the true disturbance along the GP-MPC run."""
    t, y, mean, sd = _disturbances(log)
    fig, axes = plt.subplots(mean.shape[1], 1, sharex=True, figsize=(7, 2.0 * mean.shape[1] + 0.8))
    for j, ax in enumerate(np.atleast_1d(axes)):
        rmse = float(np.sqrt(np.mean((mean[:, j] - y[:, j]) ** 2)))
        ax.plot(t, y[:, j], color="0.5", lw=0.8, label="true $d$ (from log)")
        ax.plot(t, mean[:, j], color="C1", label=r"GP mean $\mu^d$")
        ax.fill_between(t, mean[:, j] - 2 * sd[:, j], mean[:, j] + 2 * sd[:, j], color="C1", alpha=0.3, label="±2σ")
        ax.set_ylabel(f"$d_{j + 1}$ [{D_UNIT}]", fontsize=8)
        ax.set_title(f"RMSE {rmse:.3g} {D_UNIT}", fontsize=7, loc="right")
    np.atleast_1d(axes)[-1].set_xlabel("t [s]")
    np.atleast_1d(axes)[0].legend(loc="upper left", fontsize=7)
    title(fig, f"GP predicted vs true disturbance, {exp} (GP-MPC)", "gp_disturbance", exp)
    return save(fig, out / f"gp_disturbance_{exp}.png")


def gp_test_posterior(exp: str, source: str, log: LogData, out: Path) -> Path:
    """Fig. 6.13: predicted (left, mean ±2σ) and true (right) disturbance on a test trajectory, for a GP trained on
    another experiment (``source``); drawn from the GP-MPC run on ``exp`` (the thesis uses the linear-MPC test set)."""
    t, y, mean, sd = _disturbances(log)
    P = mean.shape[1]
    fig, axes = plt.subplots(P, 2, sharex=True, sharey="row", figsize=(10, 2.0 * P + 0.8), squeeze=False)
    for j in range(P):
        rmse = float(np.sqrt(np.mean((mean[:, j] - y[:, j]) ** 2)))
        left, right = axes[j]
        left.plot(t, mean[:, j], color="C0", lw=1.0, label="GP mean")
        left.fill_between(t, mean[:, j] - 2 * sd[:, j], mean[:, j] + 2 * sd[:, j], color="C0", alpha=0.25, label="±2σ")
        left.set_title(f"predicted, RMSE {rmse:.3g} {D_UNIT}", fontsize=8)
        right.plot(t, y[:, j], color="0.3", lw=0.8, label="true")
        right.set_title("true", fontsize=8)
        left.set_ylabel(f"$d_{j + 1}$ [{D_UNIT}]", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(loc="upper left", fontsize=7)
    title(
        fig, f"GP trained on {source}, predicted and true disturbance on {exp} (GP-MPC run)", "gp_test_posterior", exp
    )
    return save(fig, out / f"gp_test_posterior_{exp}.png")


def _method(log: LogData) -> str:
    return str(lookup(run_config(log), "gp", "method", default="?"))


def check_training_log(log: LogData) -> str:
    """The experiment a GP training log (`gpmpc train`, /gp/training) was trained on, after checking the fields its
    figures read: iteration and objective (numbers), rmse, noise_var and signal_var (vectors of one length P, the
    outputs), lengthscales_out1..P; LogError naming the log and the field otherwise."""
    fix = "re-create it with `gpmpc train experiment=<e>`, or delete it (the training figures are then left out)"
    trained_on = lookup(run_config(log), "experiment", "name")
    if not isinstance(trained_on, str) or not trained_on:
        raise LogError(log.path, "its run config (metadata 'run.config') names no experiment.name", fix)
    try:
        if len(log.topic(T_TRAINING)) == 0:
            raise LogError(log.path, f"topic '{T_TRAINING}' has no messages (no training iteration)", fix)
        for field in ("iteration", "objective"):
            log.scalar(T_TRAINING, field)
        P = log.width(T_TRAINING, "rmse")
        for field in ("noise_var", "signal_var", *(f"lengthscales_out{j + 1}" for j in range(P))):
            n = log.width(T_TRAINING, field)
            if field in ("noise_var", "signal_var") and n != P:
                raise LogError(log.path, f"'{T_TRAINING}.{field}' has length {n}, but 'rmse' has {P} (outputs)", fix)
    except LogError as err:
        raise LogError(err.path, err.problem, fix) from None
    return trained_on


def training_curve(exp: str, log: LogData, out: Path) -> Path:
    """Fig. 6.11: the training objective and the training-set RMSE per output over the iterations, for the method
    the GP was trained with (read from the training log)."""
    it = log.scalar(T_TRAINING, "iteration")
    rmse = log.vector(T_TRAINING, "rmse")
    method = _method(log)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.4))
    a1.plot(it, log.scalar(T_TRAINING, "objective"))
    a1.set_xlabel("iteration [-]")
    a1.set_ylabel(f"{OBJECTIVES.get(method, 'objective')} [nats]\n(+ log prior when set)", fontsize=8)
    for j in range(rmse.shape[1]):
        a2.plot(it, rmse[:, j], label=f"$d_{j + 1}$")
    a2.set_xlabel("iteration [-]")
    a2.set_ylabel(f"training RMSE [{D_UNIT}]")
    a2.set_yscale("log")
    a2.legend(fontsize=7, ncol=2)
    title(fig, f"GP training ({method}), {exp}", "gp_training", exp)
    fig.tight_layout()
    return save(fig, out / f"gp_training_{exp}.png")


def hyperparameters(exp: str, log: LogData, out: Path) -> Path:
    """Fig. 6.12: noise variance (top row), signal variance (middle) and length scales (bottom) per output
    (columns) over the training iterations."""
    it = log.scalar(T_TRAINING, "iteration")
    noise, signal = log.vector(T_TRAINING, "noise_var"), log.vector(T_TRAINING, "signal_var")
    P = noise.shape[1]
    fig, axes = plt.subplots(3, P, sharex=True, figsize=(max(6.0, 2.4 * P), 6.5), squeeze=False)
    rows = [
        (r"$\sigma_n^2$", f"[({D_UNIT})²]"),
        (r"$\sigma_f^2$", f"[({D_UNIT})²]"),
        (r"$\ell$", "[input units:\nrad, rad/s, rad/s²]"),
    ]
    for j in range(P):
        axes[0, j].plot(it, noise[:, j])
        axes[1, j].plot(it, signal[:, j])
        axes[2, j].plot(it, log.vector(T_TRAINING, f"lengthscales_out{j + 1}"), lw=0.8)
        axes[0, j].set_title(f"output $d_{j + 1}$", fontsize=8)
        axes[2, j].set_xlabel("iteration [-]")
        for i, (name, unit) in enumerate(rows):
            axes[i, j].set_yscale("log")
            if j == 0:
                axes[i, j].set_ylabel(f"{name} {unit}", fontsize=8)
    title(fig, f"GP hyperparameters during training ({_method(log)}), {exp}", "gp_hyperparameters", exp)
    fig.tight_layout()
    return save(fig, out / f"gp_hyperparameters_{exp}.png")
