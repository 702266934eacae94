"""Numerical figures of `gpmpc bench gp` (gpmpc.stages.bench_gp) for one fitted sparse GP: the jitter its K_uu
needed, the effective rank of its inducing set, its bound as optimised and jitter-free, how exactly the CasADi
export reproduces ``predict()`` at the training inputs, and the same bound for a reference fit of the same model
trained to full convergence with a small jitter (``bench.reference``)."""

from __future__ import annotations

import time

import numpy as np
from omegaconf import DictConfig, open_dict

#: record fields written by :func:`numerics_figures` and :func:`reference_figures`
NUMERICS_KEYS = (
    "objective_jitter_free",
    "jitter_used",
    "effective_rank",
    "kuu_min_eigenvalue",
    "closest_inducing_pair",
    "export_var_rel_err_max",
    "export_mean_abs_err_max",
    "export_instructions",
    "reference_objective_jitter_free",
    "reference_train_s",
    "reference_iterations",
    "bound_at_least_reference",
)


def export_accuracy(model, Z: np.ndarray) -> dict:
    """Largest relative error of the exported variance and absolute error of the exported mean against
    ``predict()`` at the inputs Z (N, D), and the SX function's instruction count."""
    f = model.to_casadi()
    mean, var = model.predict(Z)
    out = f.map(Z.shape[0])(Z.T)
    c_mean, c_var = np.asarray(out[0]).T, np.asarray(out[1]).T
    return {
        "export_var_rel_err_max": float(np.max(np.abs(c_var - var) / np.maximum(var, np.finfo(float).tiny))),
        "export_mean_abs_err_max": float(np.max(np.abs(c_mean - mean))),
        "export_instructions": int(f.n_instructions()),
    }


def numerics_figures(model, data) -> dict:
    """Conditioning report (:meth:`gpmpc.gp.base.InducingPointGP.conditioning`) and export accuracy of a sparse
    GP; an empty dict for the exact GP."""
    if not hasattr(model, "conditioning"):
        return {}
    rep = model.metadata.get("conditioning") or model.conditioning()
    keys = ("jitter_used", "effective_rank", "kuu_min_eigenvalue", "closest_inducing_pair", "objective_jitter_free")
    return {**{k: rep.get(k) for k in keys}, **export_accuracy(model, data.Z)}


def reference_figures(data, g: DictConfig, ref: DictConfig | None, seed: int, ours: dict) -> dict:
    """Fit the same model with the overrides in ``ref`` (e.g. jitter 1e-10, no tolerance, a high iteration cap:
    "trained to full convergence") and compare its jitter-free bound per output with ours
    (``bound_at_least_reference``). Nothing when ``ref`` is null or the method has no deterministic bound."""
    from gpmpc.stages.cv import fit_from_config

    if ref is None or ours.get("objective_jitter_free") is None:
        return {}
    rg = g.copy()
    with open_dict(rg):
        for key, value in ref.items():
            rg[key] = value
    t0 = time.perf_counter()
    model, _ = fit_from_config(data, rg, seed)
    ref_bound = np.asarray(model.objective(0.0))
    return {
        "reference_objective_jitter_free": ref_bound.tolist(),
        "reference_train_s": time.perf_counter() - t0,
        "reference_iterations": model.metadata.get("iterations_per_output", model.metadata.get("iterations_run")),
        "bound_at_least_reference": (np.asarray(ours["objective_jitter_free"]) >= ref_bound).tolist(),
    }
