"""Error and timing metrics of closed-loop runs (thesis eq. 6.3 and Table 6.5 columns).

Two normalisations: the tracking RMSEs (6.3, 6.7, 6.8) sum over the N_T + 1 logged samples k = 0..N_T of a run of
N_T steps and divide by N_T, as printed in the thesis (:func:`rmse_tracking`); every other RMSE (the one-step
prediction, GP training and cross-validation errors) is the plain root mean square over its rows
(:func:`rmse_rows`)."""

from __future__ import annotations

import numpy as np


def _same_shape(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        raise ValueError(f"shape mismatch {a.shape} vs {b.shape}")
    return a, b


def rmse_rows(a: np.ndarray, b: np.ndarray) -> float:
    """sqrt( 1/n sum_k ||a_k - b_k||^2 ) over the n rows k (prediction, training and CV errors)."""
    a, b = _same_shape(a, b)
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=-1))))


def _over_steps(err: np.ndarray) -> float:
    """sqrt( 1/N_T sum_{k=0}^{N_T} ||e_k||^2 ) of the N_T + 1 rows e_0..e_{N_T} of a run of N_T steps (6.3)."""
    n_steps = err.shape[0] - 1
    if n_steps < 1:
        raise ValueError(f"a tracking RMSE needs a run of at least one step (N_T + 1 >= 2 samples), got {err.shape[0]}")
    return float(np.sqrt(np.sum(err**2) / n_steps))


def rmse_tracking(a: np.ndarray, b: np.ndarray) -> float:
    """Eq. 6.3 / 6.7: sqrt( 1/N_T sum_{k=0}^{N_T} ||a_k - r_k||^2 ) over the N_T + 1 samples of a run of N_T steps
    (a = q, b = r^q; or the tool position and r^p)."""
    a, b = _same_shape(a, b)
    return _over_steps(a - b)


def rmse_prediction(x_pred: np.ndarray, x_meas: np.ndarray) -> float:
    """RMSE of the one-step prediction x_{k+1|k} (horizon index i = 1) against the next measured state x_{k+1}.

    x_pred: (T, nx) predictions made at k = 0..T-1; x_meas: (T+1, nx) measured states k = 0..T.
    """
    T = x_pred.shape[0]
    return rmse_rows(x_pred, x_meas[1 : T + 1])


def timing_stats(t_ms: np.ndarray) -> dict[str, float]:
    t = np.asarray(t_ms, float)
    return {
        "mean": float(np.mean(t)),
        "median": float(np.median(t)),
        "p99": float(np.percentile(t, 99)),
        "max": float(np.max(t)),
    }


def wrap_deg(a: np.ndarray) -> np.ndarray:
    """Angles [deg] wrapped to [-180, 180)."""
    return (np.asarray(a, float) + 180.0) % 360.0 - 180.0


def rmse_orientation_deg(euler_deg: np.ndarray, euler_ref_deg: np.ndarray) -> float:
    """Eq. 6.8: sqrt( 1/N_T sum_{k=0}^{N_T} ||Theta_k - r^Theta_k||^2 ) [deg] over the Euler-angle samples of a run,
    each difference wrapped to [-180, 180) (the reference roll of 180 deg sits on the wrap point)."""
    a, b = _same_shape(euler_deg, euler_ref_deg)
    return _over_steps(wrap_deg(a - b))
