"""Error and timing metrics of closed-loop runs (thesis eq. 6.3 and Table 6.5 columns)."""

from __future__ import annotations

import numpy as np


def rmse_rows(a: np.ndarray, b: np.ndarray) -> float:
    """sqrt( 1/N_T sum_k ||a_k - b_k||^2 ) over rows k (eq. 6.3 when a = q, b = r^q)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        raise ValueError(f"shape mismatch {a.shape} vs {b.shape}")
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=-1))))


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
    """Eq. 6.8: sqrt( 1/N_T sum_k ||Theta_k - r^Theta_k||^2 ) [deg] over Euler-angle rows, each difference wrapped
    to [-180, 180) (the reference roll of 180 deg sits on the wrap point)."""
    a, b = np.asarray(euler_deg, float), np.asarray(euler_ref_deg, float)
    if a.shape != b.shape:
        raise ValueError(f"shape mismatch {a.shape} vs {b.shape}")
    return float(np.sqrt(np.mean(np.sum(wrap_deg(a - b) ** 2, axis=-1))))
