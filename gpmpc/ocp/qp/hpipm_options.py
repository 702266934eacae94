"""Options and return codes of the two HPIPM adapters: :data:`DEFAULT_NATIVE_SETTINGS` of the C-API back end
(:mod:`gpmpc.ocp.qp.hpipm_native`), :data:`DEFAULT_HPIPM_SETTINGS` and :func:`hpipm_settings` of CasADi's conic
interface (:mod:`gpmpc.ocp.qp.hpipm_`), the warm-start check both apply and HPIPM's return codes."""

from __future__ import annotations

import logging
from collections.abc import Mapping

import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.ocp import qp

log = logging.getLogger("gpmpc.ocp.qp.hpipm_")

#: HPIPM options (same keys as the ``hpipm`` mapping of :data:`gpmpc.ocp.qp.hpipm_.DEFAULT_HPIPM_SETTINGS`):
#: mode speed_abs | speed | balance | robust; res_*_max: stationarity, equality, inequality, complementarity
#: tolerances; warm_start 1: primal guess = the warm_start() point (the shifted plan); warm_start 2: that primal
#: guess with the previous solve's multipliers and slacks (primal-dual; not with speed_abs, see check_warm_start).
DEFAULT_NATIVE_SETTINGS: dict = {
    "mode": "speed",
    "iter_max": 100,
    "res_g_max": 1e-8,
    "res_b_max": 1e-8,
    "res_d_max": 1e-8,
    "res_m_max": 1e-8,
    "warm_start": 0,
    "pred_corr": 1,
    "ric_alg": -1,  # Riccati recursion: 0 classical, 1 square-root, -1 the mode's default
    "warm_iter_max": 20,  # warm_start 2: iterations before a failing solve restarts from the primal guess alone
}
MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
#: options of the riccati back end only (gpmpc.ocp.qp.riccati.DEFAULT_RICCATI_SETTINGS): the controller configs share
#: one interior-point options mapping between riccati and the HPIPM adapters, which leave these out
RICCATI_ONLY = ("mu0", "t_min", "tau", "sigma", "flags", "split")


def without_riccati_only(options: Mapping) -> dict:
    """``options`` without the keys only the riccati back end reads (:data:`RICCATI_ONLY`)."""
    return {str(k): v for k, v in dict(options or {}).items() if str(k) not in RICCATI_ONLY}


def ipm_options(defaults: Mapping, given: Mapping | None, backend: str) -> dict:
    """``defaults`` updated by the ``hpipm`` settings mapping ``given`` of a C-API back end, checked: unknown keys
    (but the riccati-only ones, which the HPIPM adapter leaves out), the mode, warm_start 2 with speed_abs."""
    options = dict(defaults)
    for k, v in dict(given or {}).items():
        if str(k) in RICCATI_ONLY and str(k) not in options:  # a shared options mapping: riccati's keys
            continue
        if str(k) not in options:
            raise ConfigError(f"hpipm.{k}", f"not an option of the {backend} back end", f"use one of {sorted(options)}")
        options[str(k)] = v
    if str(options["mode"]) not in MODES:
        raise ConfigError("hpipm.mode", f"unknown mode {options['mode']!r}", f"use one of {sorted(MODES)}")
    check_warm_start(options)
    return options


def check_warm_start(options: Mapping) -> None:
    """Refuse warm_start 2 with mode speed_abs: speed_abs stops on the complementarity measure alone, which the
    previous solve's multipliers already satisfy, so HPIPM returns the guess unchanged (0 iterations)."""
    if int(options.get("warm_start", 0)) == 2 and str(options.get("mode")) == "speed_abs":
        raise ConfigError(
            "hpipm.warm_start",
            "warm_start 2 (primal-dual) with mode speed_abs returns the initial "
            "guess unchanged (speed_abs checks no residuals)",
            "use mode speed with warm_start 2, or warm_start 1 with speed_abs",
        )


def check_inf(value: object) -> None:
    """The ``inf`` setting (bounds at or beyond it count as infinite) is a positive finite number."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not (np.isfinite(value) and value > 0):
        raise ConfigError(
            "hpipm.inf", f"must be a positive number above every finite bound, got {value!r}", "e.g. inf: 1.0e4"
        )


def shim_options(options: Mapping) -> tuple[np.ndarray, np.ndarray]:
    """The option arrays of ``gp_hpipm_create`` (hpipm_shim.c): ints mode, iter_max, warm_start, pred_corr, ric_alg,
    warm_iter_max; doubles res_g_max, res_b_max, res_d_max, res_m_max."""
    keys_i = ("iter_max", "warm_start", "pred_corr", "ric_alg", "warm_iter_max")
    opts_i = np.array([MODES[str(options["mode"])], *(int(options[k]) for k in keys_i)], dtype=np.int32)
    opts_d = np.array([float(options[k]) for k in ("res_g_max", "res_b_max", "res_d_max", "res_m_max")])
    return opts_i, opts_d


#: Adapter defaults (keys of CasADi's hpipm plugin: ``inf`` plus the ``hpipm`` dict of HPIPM
#: options); ``N``, ``nx``, ``nu`` are the OCP structure and must be given (RTISolver does).
DEFAULT_HPIPM_SETTINGS: dict = {
    "inf": 1e8,  # the CasADi interface replaces infinite bounds by +-inf (keep it above finite ones)
    "hpipm": {
        "mode": "speed",  # HPIPM preset: speed_abs | speed | balance | robust (speed_abs: faster, less accurate)
        "iter_max": 100,
        "res_g_max": 1e-8,  # stationarity tolerance
        "res_b_max": 1e-8,  # equality (dynamics) tolerance
        "res_d_max": 1e-8,  # inequality tolerance
        "res_m_max": 1e-8,  # complementarity tolerance
        "warm_start": 0,  # interior point: a warm start can stop it early at the old point
        "pred_corr": 1,
    },
}

STRUCTURE_KEYS = ("N", "nx", "nu")
_OPTIONAL_KEYS = ("slack_stage",)  # stage (0..N) of every slack variable after the inputs (default none)


def hpipm_settings(settings: Mapping | None, field: str = "qp") -> dict:
    """Merge ``settings`` (keys N, nx, nu, inf, hpipm) into :data:`DEFAULT_HPIPM_SETTINGS`."""
    out = {"inf": DEFAULT_HPIPM_SETTINGS["inf"], "hpipm": dict(DEFAULT_HPIPM_SETTINGS["hpipm"])}
    for key, value in dict(settings or {}).items():
        key = str(key)
        if key == "hpipm":
            out["hpipm"].update(without_riccati_only(value))
        elif key in ("inf", *STRUCTURE_KEYS, *_OPTIONAL_KEYS):
            out[key] = value
        else:
            raise ConfigError(
                f"{field}.{key}",
                "not an HPIPM adapter setting",
                "use N, nx, nu, slack_stage, inf or hpipm: {mode: speed, iter_max: 100, res_g_max: 1e-8, ...}",
            )
    check_warm_start(out["hpipm"])
    check_inf(out["inf"])
    if int(out["hpipm"].get("warm_start", 0)) == 2:  # CasADi's interface passes no multiplier guess
        log.warning(
            "hpipm_casadi: warm_start 2 needs the previous multipliers, which CasADi's interface does not "
            "pass; using warm_start 1 (primal guess) -- the hpipm back end (C API) supports 2"
        )
        out["hpipm"]["warm_start"] = 1
    out["hpipm"].pop("warm_iter_max", None)  # of the C-API back end's warm_start 2 only
    return out


#: HPIPM's integer return codes (hpipm_common.h) -> canonical status
_HPIPM_STATUS = {1: qp.MAX_ITER_REACHED, 2: qp.UNSOLVED, 3: qp.UNSOLVED, 4: qp.PRIMAL_INFEASIBLE}


def status_of(stats: dict) -> str:
    """Canonical status of a failed solve from the stats of CasADi's hpipm plugin."""
    raw = stats.get("return_status")
    if isinstance(raw, int | np.integer):
        return _HPIPM_STATUS.get(int(raw), qp.UNSOLVED)
    text = str(raw or stats.get("unified_return_status", "")).lower()
    if "max" in text and "iter" in text:
        return qp.MAX_ITER_REACHED
    if "infeas" in text:
        return qp.PRIMAL_INFEASIBLE
    return qp.UNSOLVED
