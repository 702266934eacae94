"""Collapsed sparse GPs: FITC (Snelson & Ghahramani 2005; eqs. 4.23-4.24) and VFE (Titsias 2009; 4.26-4.29).

Both approximate the N x N kernel matrix through M inducing inputs Z_u per output p. With
L = chol(K_uu + jitter sf2 I) and the whitened projection A = L^{-1} K_uf (M, N), Q_ff = A^T A and the
objectives are, per output (standardised units),

    FITC: log N(y | 0, Q_ff + Lambda),  Lambda = diag(K_ff - Q_ff) + sigma_n^2 I        (4.23)
    VFE:  log N(y | 0, Q_ff + sigma_n^2 I) - tr(K_ff - Q_ff) / (2 sigma_n^2)            (Titsias bound, 4.26-4.27)

evaluated in O(N M^2) by Woodbury with B = I + A Lambda^{-1} A^T (VFE: Lambda = sigma_n^2 I). The
posterior of the whitened inducing values v = L^{-1} u is q(v) = N(B^{-1} A Lambda^{-1} y, B^{-1}), which
gives the prediction (4.24) / (4.28-4.29) in the shared inducing-point form of :mod:`gpmpc.gp.base`:
alpha = L^{-T} B^{-1} A Lambda^{-1} y, R = L_B^{-1} (so ||R a||^2 = a^T B^{-1} a = k^T Gamma^{-1} k).

Hyperparameters AND inducing inputs are trained jointly (all P outputs in one batched torch objective) by
L-BFGS, one per output (:mod:`gpmpc.gp.lbfgs_batched`) or one on the summed objective (strong-Wolfe line search,
:mod:`gpmpc.gp.optimise`), with a relative-change stopping rule, or by Adam.
"""

from __future__ import annotations

import logging
from typing import ClassVar

import numpy as np
import torch

from gpmpc.errors import ConfigError
from gpmpc.gp.base import InducingPointGP, PredictiveTerms, checked_jitter, raw_from_original, register_method
from gpmpc.gp.collapsed_objective import (
    B_NAME,
    COLLAPSED_METHODS,
    MeanFn,
    _check_method,
    _woodbury_parts,
    collapsed_objective,
    collapsed_objective_std,
)
from gpmpc.gp.collapsed_train import LBFGS_OUTPUTS, LogFn, train_collapsed
from gpmpc.gp.conditioning import jitter_used
from gpmpc.gp.dataset import GPDataset, Standardisation
from gpmpc.gp.inducing import initial_inducing_inputs
from gpmpc.gp.kernels import DTYPE, inv_positive_np
from gpmpc.gp.linalg import robust_cholesky

__all__ = [
    "B_NAME",
    "COLLAPSED_METHODS",
    "FITC",
    "LBFGS_OUTPUTS",
    "VFE",
    "CollapsedSparseGP",
    "LogFn",
    "MeanFn",
    "_check_method",
    "_woodbury_parts",
    "collapsed_class",
    "collapsed_objective",
    "collapsed_objective_std",
    "train_collapsed",
]

log = logging.getLogger(__name__)


class CollapsedSparseGP(InducingPointGP):
    """Base of FITC and VFE. Arrays: inducing (P, M, D) standardised units, train_Z (N, D), train_Y (N, P)
    original units (kept so that the objective and the posterior can be recomputed after loading)."""

    method: ClassVar[str] = ""

    def __init__(
        self, inducing: np.ndarray, train_Z: np.ndarray, train_Y: np.ndarray, jitter: float = 1e-6, **common
    ) -> None:
        super().__init__(**common)
        P, D = self.output_dim, self.input_dim
        self.inducing = np.asarray(inducing, dtype=np.float64)
        self.train_Z = np.asarray(train_Z, dtype=np.float64)
        self.train_Y = np.asarray(train_Y, dtype=np.float64)
        M = self.inducing.shape[1] if self.inducing.ndim == 3 else -1
        N = self.train_Z.shape[0] if self.train_Z.ndim == 2 else -1
        if self.inducing.shape != (P, M, D) or self.train_Z.shape != (N, D) or self.train_Y.shape != (N, P):
            raise ConfigError(
                f"gp.{self.method}",
                f"inconsistent shapes inducing {self.inducing.shape}, train_Z {self.train_Z.shape}, "
                f"train_Y {self.train_Y.shape} for P={P}, D={D}",
                "pass (P, M, D) standardised inducing inputs, (N, D) inputs and (N, P) targets",
            )
        self.jitter = checked_jitter(jitter)

    def replace(self, **kw) -> CollapsedSparseGP:
        """Copy with some constructor arguments replaced (e.g. raw_lengthscale=..., inducing=...)."""
        args = dict(
            inducing=self.inducing,
            train_Z=self.train_Z,
            train_Y=self.train_Y,
            jitter=self.jitter,
            standardisation=self.standardisation,
            raw_lengthscale=self.raw_lengthscale,
            raw_signal_var=self.raw_signal_var,
            raw_noise_std=self.raw_noise_std,
            noise_std_floor=self.noise_std_floor,
            input_names=self.input_names,
            output_names=self.output_names,
            metadata=self.metadata,
        )
        args.update(kw)
        return type(self)(**args)

    # ---- construction -------------------------------------------------------------------------------
    @classmethod
    def from_hyperparameters(
        cls,
        dataset: GPDataset,
        inducing_inputs: np.ndarray,
        lengthscales,
        signal_var,
        noise_var,
        *,
        jitter: float = 1e-6,
        noise_std_floor: float = 1e-4,
        normalise: bool = True,
        std_floor: float = 1e-8,
    ) -> CollapsedSparseGP:
        """Model with GIVEN hyperparameters (original units) and inducing inputs (M, D) / (P, M, D) in
        original units."""
        std = Standardisation.of_dataset(dataset, normalise, std_floor)
        xs = (dataset.Z - std.z_mean) / std.z_std
        zu = initial_inducing_inputs(xs, 0, inducing_inputs, dataset.output_dim, 0, std)
        raws = raw_from_original(std, lengthscales, signal_var, noise_var, noise_std_floor)
        return cls(
            zu,
            dataset.Z,
            dataset.Y,
            jitter,
            standardisation=std,
            raw_lengthscale=raws[0],
            raw_signal_var=raws[1],
            raw_noise_std=raws[2],
            noise_std_floor=noise_std_floor,
            input_names=dataset.input_names,
            output_names=dataset.output_names,
        )

    @classmethod
    def initial(
        cls,
        dataset: GPDataset,
        num_inducing: int = 20,
        *,
        init_inducing: str | np.ndarray = "kmeans",
        seed: int = 0,
        kmeans_iterations: int = 25,
        init_lengthscale: float = 3.0,
        init_signal_var: float = 1.0,
        init_noise_var: float = 0.01,
        jitter: float = 1e-6,
        noise_std_floor: float = 1e-4,
        normalise: bool = True,
        std_floor: float = 1e-8,
    ) -> CollapsedSparseGP:
        """Untrained model; init_lengthscale/init_signal_var/init_noise_var in STANDARDISED units;
        inducing inputs by seeded k-means, a seeded random subset or a given array (original units)."""
        std = Standardisation.of_dataset(dataset, normalise, std_floor)
        xs = (dataset.Z - std.z_mean) / std.z_std
        P, D = dataset.output_dim, dataset.input_dim
        zu = initial_inducing_inputs(
            xs, num_inducing, init_inducing, P, seed, std, kmeans_iterations, lengthscale=init_lengthscale
        )
        noise_std = np.maximum(np.sqrt(init_noise_var) * std.y_std, 2.0 * noise_std_floor)
        return cls(
            zu,
            dataset.Z,
            dataset.Y,
            jitter,
            standardisation=std,
            raw_lengthscale=np.full((P, D), inv_positive_np(init_lengthscale)),
            raw_signal_var=np.full(P, inv_positive_np(init_signal_var)),
            raw_noise_std=inv_positive_np(noise_std - noise_std_floor),
            noise_std_floor=noise_std_floor,
            input_names=dataset.input_names,
            output_names=dataset.output_names,
        )

    # ---- inference ----------------------------------------------------------------------------------
    def standardised_data(self, device: str | torch.device = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
        """Training inputs (N, D) and targets (N, P) in standardised units (float64 tensors)."""
        s = self.standardisation
        return (
            torch.as_tensor((self.train_Z - s.z_mean) / s.z_std, dtype=DTYPE, device=device),
            torch.as_tensor((self.train_Y - s.y_mean) / s.y_std, dtype=DTYPE, device=device),
        )

    def objective(self, jitter: float | None = None) -> np.ndarray:
        """(P,) FITC log marginal likelihood / VFE bound in ORIGINAL units (standardised value - N log y_std), with
        the model's jitter or ``jitter`` (0.0: the jitter-free value, where K_uu factorises without)."""
        xs, ys = self.standardised_data()
        ls, sf2, nv = self.torch_hyperparameters()
        j = self.jitter if jitter is None else checked_jitter(jitter)
        with torch.no_grad():
            obj, _ = collapsed_objective_std(self.method, xs, ys, torch.as_tensor(self.inducing), ls, sf2, nv, j)
        return obj.numpy() - xs.shape[0] * np.log(self.standardisation.y_std)

    def posterior_q(self) -> tuple[np.ndarray, np.ndarray]:
        """Whitened posterior q(v) = N(m, S) of v = L^{-1} u: m (P, M), chol(S) (P, M, M) (standardised)."""
        xs, ys = self.standardised_data()
        ls, sf2, nv = self.torch_hyperparameters()
        with torch.no_grad():
            _, A, lam, LB = _woodbury_parts(self.method, xs, torch.as_tensor(self.inducing), ls, sf2, nv, self.jitter)
            m = torch.cholesky_solve(A @ (ys.T / lam)[:, :, None], LB)[..., 0]
            S = torch.cholesky_inverse(LB)
            Ls = robust_cholesky(0.5 * (S + S.transpose(-1, -2)), "S of output {index}")
        return m.numpy(), Ls.numpy()

    def _compute_predictive_terms(self) -> PredictiveTerms:
        xs, ys = self.standardised_data()
        ls, sf2, nv = self.torch_hyperparameters()
        zu = torch.as_tensor(self.inducing)
        with torch.no_grad():
            L, A, lam, LB = _woodbury_parts(self.method, xs, zu, ls, sf2, nv, self.jitter)
            w = torch.cholesky_solve(A @ (ys.T / lam)[:, :, None], LB)  # B^{-1} A Lambda^{-1} y
            alpha = torch.linalg.solve_triangular(L.transpose(-1, -2), w, upper=True)[..., 0]  # (4.24)/(4.29)
            eye = torch.eye(self.num_inducing, dtype=DTYPE).expand_as(LB)
            r = torch.linalg.solve_triangular(LB, eye, upper=False)  # L_B^{-1}: a^T B^{-1} a = ||R a||^2
        return PredictiveTerms(
            centres=self.inducing.copy(),
            lengthscale=ls.numpy(),
            signal_var=sf2.numpy(),
            alpha=alpha.numpy(),
            chol=L.numpy(),
            r=r.numpy(),
        )

    def conditioning(self) -> dict:
        """Per-output conditioning of the inducing set (:func:`gpmpc.gp.conditioning.conditioning_report`) and
        the objective both as optimised and jitter-free (``objective``, ``objective_jitter_free``; nats)."""
        ls, sf2, _ = (t.numpy() for t in self.torch_hyperparameters())
        return {
            **super().conditioning(),
            "objective": self.objective().tolist(),
            "objective_jitter_free": self.objective(0.0).tolist(),
            # the jitter the "jitter-free" value needed after all (0: none; K_uu did not factorise without)
            "jitter_free_needed": jitter_used(self.inducing, ls, sf2, 0.0).tolist(),
        }

    # ---- persistence --------------------------------------------------------------------------------
    def method_arrays(self) -> dict[str, np.ndarray]:
        return {"inducing": self.inducing, "train_Z": self.train_Z, "train_Y": self.train_Y}

    def method_settings(self) -> dict:
        return {
            "num_inducing": self.num_inducing,
            "N": int(self.train_Z.shape[0]),
            "jitter": self.jitter,
            "inducing_units": "standardised",
        }

    @classmethod
    def method_array_shapes(cls, D: int, P: int, settings: dict) -> dict[str, tuple[int, ...]]:
        M, N = int(settings["num_inducing"]), int(settings["N"])
        return {"inducing": (P, M, D), "train_Z": (N, D), "train_Y": (N, P)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], settings: dict, common: dict) -> CollapsedSparseGP:
        return cls(arrays["inducing"], arrays["train_Z"], arrays["train_Y"], float(settings["jitter"]), **common)


@register_method
class FITC(CollapsedSparseGP):
    """Fully independent training conditional (Snelson & Ghahramani 2005; eqs. 4.23-4.24)."""

    method = "fitc"


@register_method
class VFE(CollapsedSparseGP):
    """Variational free energy, Titsias' collapsed bound (eqs. 4.26-4.29)."""

    method = "vfe"


def collapsed_class(method: str) -> type[CollapsedSparseGP]:
    """FITC or VFE class for ``method``."""
    _check_method(method)
    return FITC if method == "fitc" else VFE
