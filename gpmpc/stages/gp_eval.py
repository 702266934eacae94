"""Held-out evaluation of a trained GP on another experiment's collect log (thesis Fig. 6.13).

Used by `gpmpc train ... eval_on=<other experiment>`: per-output RMSE of the predictive mean, the fraction of
samples inside the ±2σ band of the observation predictive (latent variance + noise) and a figure.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig

from gpmpc.atomic import atomic_write_text
from gpmpc.errors import ConfigError
from gpmpc.gp import GPDataset, GPModel
from gpmpc.logs.reader import read_log
from gpmpc.resources import known_experiment
from gpmpc.stages import common
from gpmpc.stages.provenance import check_collect_log


def eval_csv_path(cfg: DictConfig, other: str) -> Path:
    """results/<experiment>/gp_<method><variant>_eval_<other>.csv"""
    return (
        Path(cfg.paths.results_dir)
        / str(cfg.experiment.name)
        / f"gp_{cfg.gp.method}{common.path_variant(cfg, 'train')}_eval_{other}.csv"
    )


def heldout_metrics(model: GPModel, data: GPDataset) -> dict[str, Any]:
    """Per-output metrics of ``model`` on ``data``: rmse, mae, coverage_2sigma (lists of P floats), n.

    Raises ConfigError when the data's input/output dimensions differ from the model's.
    """
    if data.input_dim != model.input_dim or data.output_dim != model.output_dim:
        raise ConfigError(
            "eval_on",
            f"evaluation data have D={data.input_dim}, P={data.output_dim} but the GP "
            f"has D={model.input_dim}, P={model.output_dim}",
            "evaluate on an experiment with the same robot",
        )
    mean, var = model.predict(data.Z)
    std = np.sqrt(var + model.noise_variance)
    err = mean - data.Y
    return {
        "n": int(data.num_samples),
        "rmse": np.sqrt(np.mean(err**2, axis=0)).tolist(),
        "mae": np.mean(np.abs(err), axis=0).tolist(),
        "coverage_2sigma": np.mean(np.abs(err) <= 2.0 * std, axis=0).tolist(),
        "_mean": mean,
        "_std": std,
    }


def heldout_data(cfg: DictConfig, other: str):
    """The residual data set of data/<other>/collect.mcap, read and checked (``gpmpc train`` reads it before it
    trains, so a missing or foreign log fails at once)."""
    from gpmpc.stages.train import dataset_from_log

    log = read_log(
        common.collect_log_path(cfg, known_experiment(other, "eval_on")),
        producer=common.producer(cfg, "collect", f"gpmpc collect experiment={other}"),
        require_topics=("/state/measured", "/control/u"),
    )
    check_collect_log(cfg, log, other)
    return dataset_from_log(log, float(cfg.sim.control_period))


def evaluate_on(cfg: DictConfig, model: GPModel, other: str, data) -> dict[str, Any]:
    """Evaluate ``model`` on ``data``, the :func:`heldout_data` of experiment ``other``: writes the CSV
    (:func:`eval_csv_path`) and the Fig. 6.13 figure to results/figures/; returns {"experiment", "n", "rmse", "mae",
    "coverage_2sigma", "csv", "figure"}."""
    from gpmpc.stages.figures import gp_heldout

    res = heldout_metrics(model, data)
    mean, std = res.pop("_mean"), res.pop("_std")
    table = pd.DataFrame(
        {
            "output": model.output_names,
            "rmse": res["rmse"],
            "mae": res["mae"],
            "coverage_2sigma": res["coverage_2sigma"],
            "n": res["n"],
            "method": str(cfg.gp.method),
            "train_experiment": str(cfg.experiment.name),
            "eval_experiment": other,
        }
    )
    csv = eval_csv_path(cfg, other)
    csv.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(csv, table.to_csv(index=False))
    fig_dir = Path(cfg.paths.results_dir) / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    t = np.arange(data.num_samples) * float(cfg.sim.control_period)
    fig = gp_heldout(
        str(cfg.experiment.name),
        other,
        str(cfg.gp.method),
        t,
        data.Y,
        mean,
        std,
        fig_dir,
        variant=common.path_variant(cfg, "train"),
    )
    return {"experiment": other, **res, "csv": str(csv), "figure": str(fig)}
