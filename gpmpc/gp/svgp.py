"""Sparse variational GP (SVGP, Hensman et al. 2013; thesis eqs. 4.28-4.30, 4.52).

Whitened parameterisation per output p: u_p = L_p v_p with L_p = chol(K_uu,p + jitter * sf2_p I) and
q(v_p) = N(m_p, S_p), S_p = L_S,p L_S,p^T (L_S lower triangular, unconstrained; log det uses |diag|).
Prior p(v_p) = N(0, I). The ELBO (4.30) is estimated on minibatches of a seeded permutation.

Training (defaults, chosen for accuracy within a ~2000-step budget; see :func:`train_svgp`):
* kernel/noise hyperparameters (log-space) and inducing inputs: Adam, learning rate decayed
  geometrically by ``final_lr_fraction`` over the run;
* q(v): natural-gradient steps on each minibatch (Hensman et al. 2013 use natural gradients for
  q(u)); ``q_update="adam"`` puts m and L_S into Adam instead (GPflow-style, much slower);
* initialisation of q(v) (``init_q="collapsed"``): the optimal Gaussian for the initial
  hyperparameters and inducing inputs (Titsias 2009 collapsed solution on the full data set),
  S = (I + A A^T / sigma^2)^{-1}, m = S A y / sigma^2 with A = L^{-1} K_uf; ``init_q="prior"``
  starts from q = p (m = 0, S = I);
* after the last step (``final_q="collapsed"``) q(v) is set to the same closed-form optimum for the
  final hyperparameters: the exact maximiser of the ELBO over q, removing minibatch noise from m, S.
"""

from __future__ import annotations

import logging

import numpy as np
import torch

from gpmpc.errors import ConfigError
from gpmpc.gp.base import InducingPointGP, PredictiveTerms, checked_jitter, raw_from_original, register_method
from gpmpc.gp.dataset import GPDataset, Standardisation
from gpmpc.gp.inducing import initial_inducing_inputs, kmeans
from gpmpc.gp.kernels import DTYPE, inv_positive_np, se_ard
from gpmpc.gp.linalg import robust_cholesky
from gpmpc.gp.svgp_objective import KUU_NAME, _whitened_projection, collapsed_q, natgrad_q, svgp_elbo_std
from gpmpc.gp.svgp_train import LogFn, train_svgp

__all__ = [
    "KUU_NAME",
    "SVGP",
    "LogFn",
    "_whitened_projection",
    "collapsed_q",
    "initial_inducing_inputs",
    "kmeans",
    "natgrad_q",
    "svgp_elbo_std",
    "train_svgp",
]

log = logging.getLogger(__name__)


# ---- model ------------------------------------------------------------------------------------------
@register_method
class SVGP(InducingPointGP):
    """SVGP model. Arrays (standardised units): inducing (P, M, D), q_mu (P, M), q_sqrt (P, M, M)."""

    method = "svgp"

    def __init__(
        self, inducing: np.ndarray, q_mu: np.ndarray, q_sqrt: np.ndarray, jitter: float = 1e-6, **common
    ) -> None:
        super().__init__(**common)
        self.inducing = np.asarray(inducing, dtype=np.float64)
        self.q_mu = np.asarray(q_mu, dtype=np.float64)
        self.q_sqrt = np.tril(np.asarray(q_sqrt, dtype=np.float64))
        P, D = self.output_dim, self.input_dim
        M = self.inducing.shape[1] if self.inducing.ndim == 3 else -1
        if self.inducing.shape != (P, M, D) or self.q_mu.shape != (P, M) or self.q_sqrt.shape != (P, M, M):
            raise ConfigError(
                "gp.svgp",
                f"inconsistent shapes inducing {self.inducing.shape}, q_mu "
                f"{self.q_mu.shape}, q_sqrt {self.q_sqrt.shape} for P={P}, D={D}",
                "pass (P, M, D), (P, M), (P, M, M)",
            )
        self.jitter = checked_jitter(jitter)

    def _replace(self, **kw) -> SVGP:
        args = dict(
            inducing=self.inducing,
            q_mu=self.q_mu,
            q_sqrt=self.q_sqrt,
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
        return SVGP(**args)

    # ---- construction -------------------------------------------------------------------------------
    @classmethod
    def _build(
        cls,
        dataset: GPDataset,
        std: Standardisation,
        zu: np.ndarray,
        raws: tuple,
        init_q: str,
        jitter: float,
        noise_std_floor: float,
    ) -> SVGP:
        P, M = dataset.output_dim, zu.shape[1]
        model = cls(
            zu,
            np.zeros((P, M)),
            np.broadcast_to(np.eye(M), (P, M, M)).copy(),
            jitter,
            standardisation=std,
            raw_lengthscale=raws[0],
            raw_signal_var=raws[1],
            raw_noise_std=raws[2],
            noise_std_floor=noise_std_floor,
            input_names=dataset.input_names,
            output_names=dataset.output_names,
        )
        if init_q == "collapsed":
            return model.with_collapsed_q(dataset)
        if init_q != "prior":
            raise ConfigError("gp.init_q", f"unknown q(v) initialisation {init_q!r}", "use 'collapsed' or 'prior'")
        return model

    @classmethod
    def from_hyperparameters(
        cls,
        dataset: GPDataset,
        inducing_inputs: np.ndarray,
        lengthscales,
        signal_var,
        noise_var,
        *,
        init_q: str = "collapsed",
        jitter: float = 1e-6,
        noise_std_floor: float = 1e-4,
        normalise: bool = True,
        std_floor: float = 1e-8,
    ) -> SVGP:
        """SVGP with GIVEN hyperparameters (original units) and inducing inputs (M, D)/(P, M, D) in
        original units; q(v) is the collapsed optimum (``init_q="collapsed"``) or the prior."""
        std = Standardisation.of_dataset(dataset, normalise, std_floor)
        xs = (dataset.Z - std.z_mean) / std.z_std
        zu = initial_inducing_inputs(xs, 0, inducing_inputs, dataset.output_dim, 0, std)
        raws = raw_from_original(std, lengthscales, signal_var, noise_var, noise_std_floor)
        return cls._build(dataset, std, zu, raws, init_q, jitter, noise_std_floor)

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
        init_q: str = "collapsed",
        jitter: float = 1e-6,
        noise_std_floor: float = 1e-4,
        normalise: bool = True,
        std_floor: float = 1e-8,
    ) -> SVGP:
        """Untrained SVGP; init_lengthscale/init_signal_var/init_noise_var in STANDARDISED units."""
        std = Standardisation.of_dataset(dataset, normalise, std_floor)
        xs = (dataset.Z - std.z_mean) / std.z_std
        P, D = dataset.output_dim, dataset.input_dim
        zu = initial_inducing_inputs(
            xs, num_inducing, init_inducing, P, seed, std, kmeans_iterations, lengthscale=init_lengthscale
        )
        noise_std = np.maximum(np.sqrt(init_noise_var) * std.y_std, 2.0 * noise_std_floor)
        raws = (
            np.full((P, D), inv_positive_np(init_lengthscale)),
            np.full(P, inv_positive_np(init_signal_var)),
            inv_positive_np(noise_std - noise_std_floor),
        )
        return cls._build(dataset, std, zu, raws, init_q, jitter, noise_std_floor)

    def _standardised(
        self, dataset: GPDataset, device: str | torch.device = "cpu"
    ) -> tuple[torch.Tensor, torch.Tensor]:
        s = self.standardisation
        if dataset.input_dim != self.input_dim or dataset.output_dim != self.output_dim:
            raise ConfigError(
                "dataset",
                f"dataset dims D={dataset.input_dim}, P={dataset.output_dim} do not "
                f"match the model ({self.input_dim}, {self.output_dim})",
                "use matching data",
            )
        return (
            torch.as_tensor((dataset.Z - s.z_mean) / s.z_std, dtype=DTYPE, device=device),
            torch.as_tensor((dataset.Y - s.y_mean) / s.y_std, dtype=DTYPE, device=device),
        )

    def with_collapsed_q(self, dataset: GPDataset) -> SVGP:
        """Copy whose q(v) is the optimum for the current hyperparameters/inducing inputs on ``dataset``."""
        xs, ys = self._standardised(dataset)
        ls, sf2, nv = self.torch_hyperparameters()
        q_mu, q_sqrt = collapsed_q(xs, ys, torch.as_tensor(self.inducing), ls, sf2, nv, self.jitter)
        return self._replace(q_mu=q_mu.numpy(), q_sqrt=q_sqrt.numpy())

    def elbo(self, dataset: GPDataset) -> np.ndarray:
        """(P,) full-data ELBO (4.30) in ORIGINAL units (standardised ELBO - N log y_std)."""
        xs, ys = self._standardised(dataset)
        ls, sf2, nv = self.torch_hyperparameters()
        with torch.no_grad():
            e, _, _ = svgp_elbo_std(
                xs,
                ys,
                xs.shape[0],
                torch.as_tensor(self.inducing),
                torch.as_tensor(self.q_mu),
                torch.as_tensor(self.q_sqrt),
                ls,
                sf2,
                nv,
                self.jitter,
            )
        return e.numpy() - xs.shape[0] * np.log(self.standardisation.y_std)

    def _compute_predictive_terms(self) -> PredictiveTerms:
        ls, sf2, _ = self.torch_hyperparameters()
        zu = torch.as_tensor(self.inducing)
        M = self.num_inducing
        kuu = se_ard(zu, zu, ls, sf2) + (self.jitter * sf2)[:, None, None] * torch.eye(M, dtype=DTYPE)
        L = robust_cholesky(kuu, KUU_NAME)
        alpha = torch.linalg.solve_triangular(L.transpose(-1, -2), torch.as_tensor(self.q_mu)[:, :, None], upper=True)[
            ..., 0
        ]  # L^{-T} m  (4.52)
        return PredictiveTerms(
            centres=self.inducing.copy(),
            lengthscale=ls.numpy(),
            signal_var=sf2.numpy(),
            alpha=alpha.numpy(),
            chol=L.numpy(),
            r=np.ascontiguousarray(np.swapaxes(self.q_sqrt, -1, -2)),
        )

    # ---- persistence --------------------------------------------------------------------------------
    def method_arrays(self) -> dict[str, np.ndarray]:
        return {"inducing": self.inducing, "q_mu": self.q_mu, "q_sqrt": self.q_sqrt}

    def method_settings(self) -> dict:
        return {
            "num_inducing": self.num_inducing,
            "jitter": self.jitter,
            "inducing_units": "standardised",
            "whitened": True,
        }

    @classmethod
    def method_array_shapes(cls, D: int, P: int, settings: dict) -> dict[str, tuple[int, ...]]:
        M = int(settings["num_inducing"])
        return {"inducing": (P, M, D), "q_mu": (P, M), "q_sqrt": (P, M, M)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], settings: dict, common: dict) -> SVGP:
        return cls(arrays["inducing"], arrays["q_mu"], arrays["q_sqrt"], float(settings["jitter"]), **common)
