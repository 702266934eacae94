"""GP training data (inputs Z, targets Y), the residual construction of eq. 4.33 and standardisation."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gpmpc.errors import ConfigError, NonFiniteDataError

log = logging.getLogger(__name__)


def first_nonfinite_row(a: np.ndarray) -> int | None:
    """Index of the first row of a 2-D array containing NaN/inf, or None."""
    bad = ~np.isfinite(a).reshape(a.shape[0], -1).all(axis=1)
    return int(np.argmax(bad)) if bad.any() else None


def _as_2d(a, field: str) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(field, f"cannot convert to a float64 array ({exc})", "pass a numeric array") from exc
    if arr.ndim != 2:
        raise ConfigError(
            field,
            f"expected a 2-D array (samples, dims), got shape {arr.shape}",
            "reshape to (N, dims); use x.reshape(-1, 1) for a single dimension",
        )
    return arr


@dataclass
class GPDataset:
    """GP training set D = {Z, Y} (eq. 4.33).

    Z: (N, D) inputs z_i = [x_i, u_i], float64. Y: (N, P) targets y_i. input_names (D), output_names (P)
    default to ``z0..`` / ``y0..`` when None. Validated on construction.
    """

    Z: np.ndarray
    Y: np.ndarray
    input_names: list[str] | None = None
    output_names: list[str] | None = None

    def __post_init__(self) -> None:
        self.Z = _as_2d(self.Z, "dataset.Z")
        self.Y = _as_2d(self.Y, "dataset.Y")
        if self.Z.shape[0] != self.Y.shape[0]:
            raise ConfigError(
                "dataset",
                f"Z has {self.Z.shape[0]} samples but Y has {self.Y.shape[0]}",
                "Z and Y must have one row per sample",
            )
        if self.Z.shape[0] == 0:
            raise ConfigError("dataset", "the dataset is empty", "collect training data first")
        if self.input_names is None:
            self.input_names = [f"z{i}" for i in range(self.Z.shape[1])]
        if self.output_names is None:
            self.output_names = [f"y{i}" for i in range(self.Y.shape[1])]
        self.input_names = [str(n) for n in self.input_names]
        self.output_names = [str(n) for n in self.output_names]
        if len(self.input_names) != self.Z.shape[1]:
            raise ConfigError(
                "dataset.input_names",
                f"{len(self.input_names)} names for {self.Z.shape[1]} input columns",
                "give one name per column of Z",
            )
        if len(self.output_names) != self.Y.shape[1]:
            raise ConfigError(
                "dataset.output_names",
                f"{len(self.output_names)} names for {self.Y.shape[1]} output columns",
                "give one name per column of Y",
            )
        for arr, what in ((self.Z, "GP inputs Z"), (self.Y, "GP targets Y")):
            row = first_nonfinite_row(arr)
            if row is not None:
                raise NonFiniteDataError(what, row, "drop or repair the non-finite samples before training")

    @property
    def num_samples(self) -> int:
        return int(self.Z.shape[0])

    @property
    def input_dim(self) -> int:
        return int(self.Z.shape[1])

    @property
    def output_dim(self) -> int:
        return int(self.Y.shape[1])

    def __len__(self) -> int:
        return self.num_samples


def residual_dataset(
    x: np.ndarray,
    u: np.ndarray,
    f_prior: Callable[[np.ndarray, np.ndarray], np.ndarray],
    Bd: np.ndarray,
    input_names: list[str] | None = None,
    output_names: list[str] | None = None,
) -> GPDataset:
    """Residual-dynamics dataset (eq. 4.33): z_k = [x_k, u_k], y_k = pinv(Bd) (x_{k+1} - f(x_k, u_k)).

    x: (T+1, nx) measured states; u: (T, nu) applied inputs; f_prior(x_k (T, nx), u_k (T, nu)) -> (T, nx)
    vectorised one-step prediction of the nominal model; Bd: (nx, P) disturbance input matrix.
    Returns a GPDataset with Z (T, nx+nu), Y (T, P). Names default to x0.., u0.. and d0...
    """
    x = _as_2d(x, "residual_dataset.x")
    u = _as_2d(u, "residual_dataset.u")
    Bd = _as_2d(Bd, "residual_dataset.Bd")
    T, nx = x.shape[0] - 1, x.shape[1]
    if u.shape[0] != T:
        raise ConfigError(
            "residual_dataset.u",
            f"x has {x.shape[0]} rows so u needs {T}, got {u.shape[0]}",
            "pass T+1 states and the T inputs applied between them",
        )
    if Bd.shape[0] != nx:
        raise ConfigError(
            "residual_dataset.Bd", f"Bd has {Bd.shape[0]} rows but the state has {nx} entries", "Bd must be (nx, P)"
        )
    for arr, what in ((x, "measured states x"), (u, "applied inputs u")):
        row = first_nonfinite_row(arr)
        if row is not None:
            raise NonFiniteDataError(what, row, "repair or cut the logged trajectory")
    xk, xk1 = x[:-1], x[1:]
    pred = np.asarray(f_prior(xk, u), dtype=np.float64)
    if pred.shape != (T, nx):
        raise ConfigError(
            "residual_dataset.f_prior",
            f"returned shape {pred.shape}, expected {(T, nx)}",
            "f_prior must map (T, nx), (T, nu) to (T, nx) (vectorised over samples)",
        )
    row = first_nonfinite_row(pred)
    if row is not None:
        raise NonFiniteDataError("nominal-model prediction f(x_k, u_k)", row, "check the nominal model")
    Y = (xk1 - pred) @ np.linalg.pinv(Bd).T  # (4.33)
    Z = np.concatenate([xk, u], axis=1)
    if input_names is None:
        input_names = [f"x{i}" for i in range(nx)] + [f"u{i}" for i in range(u.shape[1])]
    if output_names is None:
        output_names = [f"d{i}" for i in range(Bd.shape[1])]
    return GPDataset(Z, Y, list(input_names), list(output_names))


@dataclass(frozen=True)
class Standardisation:
    """Per-dimension affine standardisation z_s = (z - z_mean) / z_std, y_s = (y - y_mean) / y_std.

    Vectors z_mean, z_std (D,), y_mean, y_std (P,) in original units. The GP has zero prior mean in
    standardised units, i.e. constant prior mean y_mean in original units.
    """

    z_mean: np.ndarray
    z_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray

    @classmethod
    def fit(cls, Z: np.ndarray, Y: np.ndarray, std_floor: float = 1e-8) -> Standardisation:
        """Mean/std of the training data; stds below ``std_floor`` (e.g. constant columns) are floored."""
        z_std, y_std = Z.std(axis=0), Y.std(axis=0)
        for s, what in ((z_std, "input"), (y_std, "output")):
            small = np.nonzero(s < std_floor)[0]
            if small.size:
                log.warning("%s columns %s have std < %g; flooring the std", what, small.tolist(), std_floor)
        return cls(Z.mean(axis=0), np.maximum(z_std, std_floor), Y.mean(axis=0), np.maximum(y_std, std_floor))

    @classmethod
    def of_dataset(cls, dataset: GPDataset, normalise: bool = True, std_floor: float = 1e-8) -> Standardisation:
        """Fitted to ``dataset`` when ``normalise``, else the identity."""
        if normalise:
            return cls.fit(dataset.Z, dataset.Y, std_floor)
        return cls.identity(dataset.input_dim, dataset.output_dim)

    @classmethod
    def identity(cls, D: int, P: int) -> Standardisation:
        """No standardisation (zero mean, unit std)."""
        return cls(np.zeros(D), np.ones(D), np.zeros(P), np.ones(P))

    def to_meta(self) -> dict:
        return {k: getattr(self, k).tolist() for k in ("z_mean", "z_std", "y_mean", "y_std")}
