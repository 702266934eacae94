"""GPModel: interface shared by every GP approximation (exact, FITC, VFE, SVGP).

Every method reduces, for prediction, to the same *inducing-point form* per output p
(standardised units, a = L_p^{-1} k_p(z)):

    mean_p(z) = k_p(z)^T alpha_p
    var_p(z)  = sf2_p - ||a||^2 + ||R_p a||^2        (R_p optional)

with k_p(z) = SE-ARD kernel between z and the M "centres" of output p. Exact GPR (4.35): centres =
training inputs, L = chol(K + sigma_n^2 I), no R. SVGP (4.28/4.52, whitened): centres = inducing inputs,
L = chol(K_uu), alpha = L^{-T} m, R = L_S^T. FITC/VFE (4.24, 4.28-4.29): as SVGP with the closed-form
q(v) (see :mod:`gpmpc.gp.collapsed`). A subclass only provides these :class:`PredictiveTerms`;
``predict`` and ``to_casadi`` are shared, so they agree by construction.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import torch

from gpmpc.errors import ConfigError, NonFiniteDataError
from gpmpc.gp.dataset import Standardisation, first_nonfinite_row
from gpmpc.gp.kernels import DTYPE, constrained_hyperparameters, inv_positive_np, positive_np, se_ard

if TYPE_CHECKING:
    import casadi

log = logging.getLogger(__name__)

_METHODS: dict[str, type[GPModel]] = {}


def register_method(cls: type[GPModel]) -> type[GPModel]:
    """Class decorator: make ``cls`` loadable by :func:`gpmpc.gp.artifact.load_gp` under ``cls.method``."""
    _METHODS[cls.method] = cls
    return cls


def method_class(method: str) -> type[GPModel] | None:
    """Registered GPModel subclass for ``method`` or None."""
    return _METHODS.get(method)


def checked_jitter(jitter: float) -> float:
    """Relative jitter added to K_uu; must be >= 0."""
    if not jitter >= 0:
        raise ConfigError("gp.jitter", f"must be >= 0, got {jitter}", "use e.g. 1e-6")
    return float(jitter)


def registered_methods() -> list[str]:
    return sorted(_METHODS)


@dataclass(frozen=True)
class PredictiveTerms:
    """Precomputed float64 constants of the inducing-point prediction form (standardised units).

    centres (P, M, D), lengthscale (P, D), signal_var (P,), alpha (P, M), chol (P, M, M) lower
    triangular, r (P, M, M) or None.
    """

    centres: np.ndarray
    lengthscale: np.ndarray
    signal_var: np.ndarray
    alpha: np.ndarray
    chol: np.ndarray
    r: np.ndarray | None


def raw_from_original(
    std: Standardisation, lengthscales, signal_var, noise_var, noise_std_floor: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw parameters from hyperparameters in ORIGINAL units.

    lengthscales: scalar, (D,) or (P, D); signal_var, noise_var: scalar or (P,). noise_var must exceed
    noise_std_floor^2. Returns raw_lengthscale (P, D), raw_signal_var (P,), raw_noise_std (P,).
    """
    D, P = std.z_std.shape[0], std.y_std.shape[0]
    try:
        ls = np.broadcast_to(np.asarray(lengthscales, dtype=np.float64), (P, D)).copy()
        sf2 = np.broadcast_to(np.asarray(signal_var, dtype=np.float64), (P,)).copy()
        nv = np.broadcast_to(np.asarray(noise_var, dtype=np.float64), (P,)).copy()
    except ValueError as exc:
        raise ConfigError(
            "gp.hyperparameters",
            f"cannot broadcast to lengthscales (P={P}, D={D}), signal_var/noise_var (P,): {exc}",
            "give one value per output (and input)",
        ) from exc
    for name, v in (("lengthscales", ls), ("signal_var", sf2), ("noise_var", nv)):
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ConfigError(
                f"gp.hyperparameters.{name}", f"must be finite and > 0, got {v.tolist()}", "give positive values"
            )
    if np.any(np.sqrt(nv) <= noise_std_floor):
        raise ConfigError(
            "gp.hyperparameters.noise_var",
            f"noise std {np.sqrt(nv).tolist()} not above the floor {noise_std_floor}",
            "lower gp.noise_std_floor or raise noise_var",
        )
    return (
        inv_positive_np(ls / std.z_std),
        inv_positive_np(sf2 / std.y_std**2),
        inv_positive_np(np.sqrt(nv) - noise_std_floor),
    )


class GPModel(ABC):
    """Trained GP with P independent outputs over D inputs (all public values in ORIGINAL units).

    Attributes: method, input_names (D), output_names (P), metadata (JSON-serialisable dict),
    standardisation, noise_std_floor, raw hyperparameter arrays raw_lengthscale (P, D),
    raw_signal_var (P,), raw_noise_std (P,) (see :func:`gpmpc.gp.kernels.constrained_hyperparameters`).
    """

    method: ClassVar[str] = ""

    def __init__(
        self,
        *,
        standardisation: Standardisation,
        raw_lengthscale: np.ndarray,
        raw_signal_var: np.ndarray,
        raw_noise_std: np.ndarray,
        noise_std_floor: float = 1e-4,
        input_names: list[str] | None = None,
        output_names: list[str] | None = None,
        metadata: dict | None = None,
    ) -> None:
        self.standardisation = standardisation
        D, P = standardisation.z_std.shape[0], standardisation.y_std.shape[0]
        self.raw_lengthscale = np.asarray(raw_lengthscale, dtype=np.float64).reshape(P, D)
        self.raw_signal_var = np.asarray(raw_signal_var, dtype=np.float64).reshape(P)
        self.raw_noise_std = np.asarray(raw_noise_std, dtype=np.float64).reshape(P)
        if not noise_std_floor > 0:
            raise ConfigError(
                "gp.noise_std_floor", f"must be > 0, got {noise_std_floor}", "use e.g. 1e-4 (original output units)"
            )
        self.noise_std_floor = float(noise_std_floor)
        self.input_names = list(input_names) if input_names is not None else [f"z{i}" for i in range(D)]
        self.output_names = list(output_names) if output_names is not None else [f"y{i}" for i in range(P)]
        if len(self.input_names) != D or len(self.output_names) != P:
            raise ConfigError(
                "gp.names",
                f"{len(self.input_names)} input / {len(self.output_names)} output names for D={D}, P={P}",
                "give one name per dimension",
            )
        self.metadata: dict = dict(metadata or {})
        self._terms: PredictiveTerms | None = None

    # ---- dimensions and hyperparameters (original units) ---------------------------------------
    @property
    def input_dim(self) -> int:
        return int(self.standardisation.z_std.shape[0])

    @property
    def output_dim(self) -> int:
        return int(self.standardisation.y_std.shape[0])

    D = input_dim
    P = output_dim

    @property
    def lengthscales(self) -> np.ndarray:
        """(P, D) SE-ARD lengthscales in original input units."""
        return positive_np(self.raw_lengthscale) * self.standardisation.z_std

    @property
    def signal_variance(self) -> np.ndarray:
        """(P,) kernel signal variance sigma_f^2 in original output units^2."""
        return positive_np(self.raw_signal_var) * self.standardisation.y_std**2

    @property
    def noise_variance(self) -> np.ndarray:
        """(P,) observation noise variance sigma_n^2 in original output units^2 (>= floor^2)."""
        return (self.noise_std_floor + positive_np(self.raw_noise_std)) ** 2

    def hyperparameter_summary(self) -> dict:
        """JSON-friendly hyperparameters in original units."""
        return {
            "lengthscales": self.lengthscales.tolist(),
            "signal_var": self.signal_variance.tolist(),
            "noise_var": self.noise_variance.tolist(),
            "noise_std_floor": self.noise_std_floor,
        }

    def torch_hyperparameters(
        self, device: str | torch.device = "cpu"
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Standardised-space (lengthscale (P, D), signal_var (P,), noise_var (P,)) as float64 tensors."""
        t = lambda a: torch.as_tensor(a, dtype=DTYPE, device=device)  # noqa: E731
        return constrained_hyperparameters(
            t(self.raw_lengthscale),
            t(self.raw_signal_var),
            t(self.raw_noise_std),
            self.noise_std_floor,
            t(self.standardisation.y_std),
        )

    # ---- prediction -------------------------------------------------------------------------------
    @abstractmethod
    def _compute_predictive_terms(self) -> PredictiveTerms:
        """Precompute the constants of the inducing-point prediction form (see module docstring)."""

    def predictive_terms(self) -> PredictiveTerms:
        """Cached :class:`PredictiveTerms` (computed once in float64)."""
        if self._terms is None:
            self._terms = self._compute_predictive_terms()
        return self._terms

    def _check_inputs(self, Z: np.ndarray) -> np.ndarray:
        Z = np.asarray(Z, dtype=np.float64)
        if Z.ndim == 1 and Z.shape[0] == self.input_dim:
            Z = Z[None, :]
        if Z.ndim != 2 or Z.shape[1] != self.input_dim:
            raise ConfigError(
                "gp.predict.Z",
                f"expected shape (n, {self.input_dim}), got {Z.shape}",
                f"stack the {self.input_dim} inputs {self.input_names} as columns",
            )
        row = first_nonfinite_row(Z) if Z.shape[0] else None
        if row is not None:
            raise NonFiniteDataError("GP prediction inputs Z", row, "check the states/inputs passed to the GP")
        return Z

    def predict(self, Z: np.ndarray, chunk_size: int = 4096) -> tuple[np.ndarray, np.ndarray]:
        """Posterior of the latent function (no observation noise) at Z.

        Z: (n, D) original units. Returns mean (n, P) and variance (n, P) in original units (float64).
        Evaluated in chunks of ``chunk_size`` points to bound memory.
        """
        Z = self._check_inputs(Z)
        t = self.predictive_terms()
        s = self.standardisation
        mean = np.empty((Z.shape[0], self.output_dim))
        var = np.empty_like(mean)
        centres, ls, sf2, alpha, L = (
            torch.as_tensor(a) for a in (t.centres, t.lengthscale, t.signal_var, t.alpha, t.chol)
        )
        r = None if t.r is None else torch.as_tensor(t.r)
        for i0 in range(0, Z.shape[0], chunk_size):
            zs = torch.as_tensor((Z[i0 : i0 + chunk_size] - s.z_mean) / s.z_std)
            k = se_ard(zs, centres, ls, sf2)  # (P, n, M)
            mu = (k @ alpha[:, :, None])[..., 0]  # (P, n)  (4.35)/(4.52) mean
            a = torch.linalg.solve_triangular(L, k.transpose(-1, -2), upper=False)  # (P, M, n)
            v = sf2[:, None] - (a * a).sum(-2)
            if r is not None:
                ra = r @ a
                v = v + (ra * ra).sum(-2)
            v = v.clamp_min(0.0)
            mean[i0 : i0 + chunk_size] = s.y_mean + s.y_std * mu.T.numpy()
            var[i0 : i0 + chunk_size] = s.y_std**2 * v.T.numpy()
        return mean, var

    def to_casadi(self, name: str = "gp") -> casadi.Function:
        """CasADi SX Function ``name(z (D,1)) -> (mean (P,1), var (P,1))`` in original units (see predict)."""
        from gpmpc.gp.casadi_export import inducing_form_function

        return inducing_form_function(self.predictive_terms(), self.standardisation, name)

    # ---- persistence --------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the model atomically to ``path`` (.npz, see :mod:`gpmpc.gp.artifact`)."""
        from gpmpc.gp.artifact import save_gp

        return save_gp(self, path)

    def common_arrays(self) -> dict[str, np.ndarray]:
        s = self.standardisation
        return {
            "z_mean": s.z_mean,
            "z_std": s.z_std,
            "y_mean": s.y_mean,
            "y_std": s.y_std,
            "raw_lengthscale": self.raw_lengthscale,
            "raw_signal_var": self.raw_signal_var,
            "raw_noise_std": self.raw_noise_std,
            "lengthscale": self.lengthscales,
            "signal_var": self.signal_variance,
            "noise_var": self.noise_variance,
        }

    @abstractmethod
    def method_arrays(self) -> dict[str, np.ndarray]:
        """Method-specific arrays to store (name -> array)."""

    @abstractmethod
    def method_settings(self) -> dict:
        """JSON-friendly method-specific settings needed to rebuild the model (e.g. M, N, jitter)."""

    @classmethod
    @abstractmethod
    def method_array_shapes(cls, D: int, P: int, settings: dict) -> dict[str, tuple[int, ...]]:
        """Expected shape of each method array for the given dims and settings."""

    @classmethod
    @abstractmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], settings: dict, common: dict) -> GPModel:
        """Rebuild from stored arrays; ``common`` holds the GPModel constructor keyword arguments."""

    def raw_parameters(self) -> dict[str, np.ndarray]:
        """All trainable raw parameters (for determinism checks and logging)."""
        return {
            "raw_lengthscale": self.raw_lengthscale,
            "raw_signal_var": self.raw_signal_var,
            "raw_noise_std": self.raw_noise_std,
            **self.method_arrays(),
        }

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(method={self.method!r}, D={self.input_dim}, P={self.output_dim}, "
            f"outputs={self.output_names})"
        )


class InducingPointGP(GPModel):
    """Shared by the sparse methods: ``inducing`` holds (P, M, D) inducing inputs in STANDARDISED units."""

    inducing: np.ndarray
    jitter: float  # relative jitter on K_uu's diagonal (gp.jitter)

    @property
    def num_inducing(self) -> int:
        return int(self.inducing.shape[1])

    def inducing_inputs(self) -> np.ndarray:
        """(P, M, D) inducing inputs in ORIGINAL units."""
        s = self.standardisation
        return self.inducing * s.z_std + s.z_mean

    def conditioning(self) -> dict:
        """Per-output conditioning of the inducing set: :func:`gpmpc.gp.conditioning.conditioning_report`."""
        from gpmpc.gp.conditioning import conditioning_report  # a leaf module; kept out of the base's imports

        ls, sf2, _ = (t.numpy() for t in self.torch_hyperparameters())
        return conditioning_report(self.inducing, ls, sf2, self.jitter)
