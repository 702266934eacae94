"""Data and baseline-fit inputs of `gpmpc bench gp` (gpmpc.stages.bench_gp): the data set of each bench entry
(sample selection), the Adam baseline's gp config, and the on-disk cache of the baseline fits."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf, open_dict

from gpmpc.atomic import atomic_write_text
from gpmpc.errors import ConfigError, LogError
from gpmpc.gp.training import OBJECTIVE_REVISIONS
from gpmpc.stages import common
from gpmpc.stages.provenance import check_collect_log


def _bench_dataset(cfg: DictConfig, name: str):
    from gpmpc.gp import GPDataset
    from gpmpc.gp.synthetic import synthetic_arm_dataset
    from gpmpc.logs.reader import lookup_number, read_log
    from gpmpc.stages.train import dataset_from_log

    if name == "ur10e_synthetic":
        s = cfg.bench.synthetic
        return synthetic_arm_dataset(
            int(s.n), 6, tuple(float(v) for v in s.scales), int(s.components), float(s.noise_std), int(s.seed)
        )
    log = read_log(
        common.collect_log_path(cfg, name),
        producer=common.producer(cfg, "collect", f"gpmpc collect experiment={name}"),
        require_topics=("/state/measured", "/control/u"),
    )
    check_collect_log(cfg, log, name, same_settings=False)  # a data set with its own settings
    if "config" in log.metadata.get("run", {}):  # the collect run's own sampling time
        ts = lookup_number(log.meta_json("run", "config"), "sim", "control_period")
        if ts is None or not ts > 0:
            raise LogError(log.path, f"its run config's sim.control_period is {ts!r}, not a positive number")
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
            if "reinit_rounds" in base:  # the thesis' plain Adam: no inducing re-initialisation (an L-BFGS step)
                base.reinit_rounds = 0
        for key, value in (b.get("baseline_overrides") or {}).get(method, {}).items():
            base[key] = value
    return base


LBFGS_ONLY_KEYS = (
    "tolerance",
    "tolerance_window",
    "grad_tolerance",
    "history_size",
    "warm_start_steps",
    "warm_start_learning_rate",
    "lbfgs_outputs",
    "reinit_rounds",
    "reinit_tolerance",
)
#: keys left out of a cached fit's identity when they hold the value that reproduces the fit made before they existed
NEUTRAL_VALUES = {"restarts": 1, "reinit_rounds": 0}
#: the lengthscale-prior keys, left out of a cached fit's identity when the prior is off
PRIOR_KEYS = ("lengthscale_prior_std", "lengthscale_prior_median")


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
        gp.pop("output_workers", None)  # the fit is the same for any number of worker processes
        if not gp.get("reinit_rounds"):  # no re-initialisation rounds: its tolerance does not matter
            gp.pop("reinit_tolerance", None)
        if gp.get("lengthscale_prior_std", None) is None:  # no prior (ML-II): as fitted before the prior existed
            gp = {k: v for k, v in gp.items() if k not in PRIOR_KEYS}
        revision = OBJECTIVE_REVISIONS.get(method, 1)
        if revision != 1:  # revision 1 predates the field: its fits keep their identity
            gp["objective_revision"] = revision
        ident = json.dumps(
            {
                "n": data.num_samples,
                "d": data.input_dim,
                "p": data.output_dim,
                "z": float(np.sum(data.Z)),
                "y": float(np.sum(data.Y)),
                "seed": seed,
                "part": part,
                "gp": gp,
            },
            sort_keys=True,
        )
        digest = hashlib.sha256(ident.encode()).hexdigest()[:12]
        return self.root / f"{ds_name}_{method}_{part}_{digest}.json"

    def get(self, path: Path | None, part: str, outputs: int) -> dict | None:
        """The cached fit at ``path``, or None when there is none or it is unusable: it is a cache, so an entry that
        does not parse or lacks the figures of a ``part`` fit of ``outputs`` outputs is treated as absent (with a
        warning naming the file) and recomputed, which replaces it (:meth:`put`)."""
        if path is None or not path.exists():
            return None
        try:
            hit = json.loads(path.read_bytes().decode("utf-8"))
        except (OSError, ValueError) as exc:  # unreadable, not UTF-8, not JSON (e.g. cut by a full disk)
            problem = f"does not parse ({exc})"
        else:
            problem = _entry_problem(hit, part, outputs)
        if problem is None:
            return hit
        common.progress(f"[bench gp] warning: ignoring baseline cache entry {path}: {problem}; it is re-fitted")
        return None

    def put(self, path: Path | None, value: dict) -> None:
        """Store one fit at once (outside any output group: a long run keeps each finished fit)."""
        if path is not None:
            atomic_write_text(path, json.dumps(value) + "\n")


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _entry_problem(hit, part: str, outputs: int) -> str | None:
    """What is wrong with a baseline cache entry of ``part`` for ``outputs`` outputs (None: nothing)."""
    if not isinstance(hit, dict):
        return f"a JSON {type(hit).__name__}, not an object"
    if not (_number(hit.get("train_s")) and np.isfinite(hit["train_s"]) and hit["train_s"] >= 0):
        return f"'train_s' must be a number of seconds >= 0, got {hit.get('train_s')!r}"
    key, optional = ("objective", True) if part == "full" else ("rmse", False)
    value = hit.get(key)
    if value is None and optional:
        return None
    if not (isinstance(value, list) and len(value) == outputs and all(_number(v) for v in value)):
        return f"'{key}' must be a list of {outputs} numbers, got {value!r}"
    return None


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
