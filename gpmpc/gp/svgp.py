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
import math
from collections.abc import Callable

import numpy as np
import torch

from gpmpc.errors import ConfigError
from gpmpc.gp.base import InducingPointGP, PredictiveTerms, checked_jitter, raw_from_original, register_method
from gpmpc.gp.dataset import GPDataset, Standardisation
from gpmpc.gp.kernels import DTYPE, constrained_hyperparameters, inv_positive_np, se_ard, with_torch_threads
from gpmpc.gp.linalg import robust_cholesky

log = logging.getLogger(__name__)

KUU_NAME = "K_uu of output {index}"

LogFn = Callable[[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


# ---- inducing-input initialisation ------------------------------------------------------------------
def kmeans(X: np.ndarray, k: int, rng: np.random.Generator, iterations: int = 25) -> np.ndarray:
    """Seeded k-means (k-means++ seeding, then Lloyd iterations). X (N, D) -> centres (k, D).

    Empty clusters keep their previous centre.
    """
    N = X.shape[0]
    centres = np.empty((k, X.shape[1]))
    centres[0] = X[rng.integers(N)]
    d2 = ((X - centres[0]) ** 2).sum(1)
    for i in range(1, k):
        tot = d2.sum()
        j = rng.choice(N, p=d2 / tot) if tot > 0 else rng.integers(N)
        centres[i] = X[j]
        d2 = np.minimum(d2, ((X - centres[i]) ** 2).sum(1))
    for _ in range(iterations):
        dist = ((X[:, None, :] - centres[None, :, :]) ** 2).sum(-1)
        lab = dist.argmin(1)
        new = centres.copy()
        for c in range(k):
            members = X[lab == c]
            if members.shape[0]:
                new[c] = members.mean(0)
        if np.array_equal(new, centres):
            break
        centres = new
    return centres


def initial_inducing_inputs(
    xs: np.ndarray,
    num_inducing: int,
    init: str | np.ndarray,
    P: int,
    seed: int,
    std: Standardisation,
    kmeans_iterations: int = 25,
) -> np.ndarray:
    """Inducing inputs (P, M, D) in STANDARDISED units.

    init: "kmeans" (seeded k-means on the standardised inputs), "random" (seeded random subset of the
    training inputs) or an array (M, D) / (P, M, D) in ORIGINAL input units.
    """
    N, D = xs.shape
    if isinstance(init, str):
        if not isinstance(num_inducing, int | np.integer) or not 1 <= num_inducing <= N:
            raise ConfigError(
                "gp.num_inducing",
                f"must be an integer in [1, N={N}], got {num_inducing}",
                "use fewer inducing points than training samples",
            )
        rng = np.random.default_rng(seed)
        if init == "kmeans":
            z = kmeans(xs, int(num_inducing), rng, kmeans_iterations)
        elif init == "random":
            z = xs[np.sort(rng.choice(N, int(num_inducing), replace=False))]
        else:
            raise ConfigError(
                "gp.init_inducing", f"unknown initialisation {init!r}", "use 'kmeans', 'random' or an (M, D) array"
            )
        return np.broadcast_to(z, (P, *z.shape)).copy()
    z = np.asarray(init, dtype=np.float64)
    if z.ndim == 2:
        z = np.broadcast_to(z, (P, *z.shape))
    if z.ndim != 3 or z.shape[0] != P or z.shape[2] != D or not np.all(np.isfinite(z)):
        raise ConfigError(
            "gp.init_inducing",
            f"array must be finite, (M, {D}) or ({P}, M, {D}); got {z.shape}",
            "pass inducing inputs in original input units",
        )
    return (z - std.z_mean) / std.z_std


# ---- ELBO (4.30) and collapsed q ------------------------------------------------------------------
def _whitened_projection(
    zu: torch.Tensor, x: torch.Tensor, ls: torch.Tensor, sf2: torch.Tensor, jitter: float
) -> torch.Tensor:
    """A = L^{-1} K_uf (P, M, n) with L = chol(K_uu + jitter sf2 I)."""
    M = zu.shape[1]
    # one kernel evaluation for [K_uu, K_ux] (fewer small torch ops per minibatch step)
    both = torch.cat([zu, x.expand(zu.shape[0], *x.shape)], dim=1)
    k = se_ard(zu, both, ls, sf2)
    eye = torch.eye(M, dtype=zu.dtype, device=zu.device)
    L = robust_cholesky(k[:, :, :M] + (jitter * sf2)[:, None, None] * eye, KUU_NAME)
    return torch.linalg.solve_triangular(L, k[:, :, M:], upper=False)


def svgp_elbo_std(
    x: torch.Tensor,
    y: torch.Tensor,
    num_data: int,
    zu: torch.Tensor,
    q_mu: torch.Tensor,
    q_sqrt: torch.Tensor,
    ls: torch.Tensor,
    sf2: torch.Tensor,
    noise_var: torch.Tensor,
    jitter: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Minibatch estimate of the ELBO (4.30) per output, standardised units.

    x (B, D), y (B, P) standardised batch; num_data N scales the data term by N/B. zu (P, M, D),
    q_mu (P, M), q_sqrt (P, M, M) (lower triangle used). Returns elbo (P,) and the predictive mean
    at x (P, B).
    """
    A = _whitened_projection(zu, x, ls, sf2, jitter)
    Ls = torch.tril(q_sqrt)
    mean = (A * q_mu[:, :, None]).sum(1)  # (P, B)   (4.28) mean, whitened
    sa = Ls.transpose(-1, -2) @ A
    var = sf2[:, None] - (A * A).sum(1) + (sa * sa).sum(1)  # (4.28) variance
    yt = y.T
    ell = -0.5 * torch.log(2.0 * math.pi * noise_var)[:, None] - 0.5 * ((yt - mean) ** 2 + var) / noise_var[:, None]
    M = q_mu.shape[1]
    diag = torch.diagonal(Ls, dim1=-2, dim2=-1)
    kl = 0.5 * (
        (Ls * Ls).sum((-1, -2)) + (q_mu * q_mu).sum(-1) - M - torch.log(diag * diag).sum(-1)
    )  # KL(q(v) || N(0, I))
    return ell.sum(1) * (num_data / x.shape[0]) - kl, mean, A


def collapsed_q(
    xs: torch.Tensor,
    ys: torch.Tensor,
    zu: torch.Tensor,
    ls: torch.Tensor,
    sf2: torch.Tensor,
    noise_var: torch.Tensor,
    jitter: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Optimal whitened q(v) for fixed hyperparameters (Titsias 2009): S = (I + A A^T/s2)^{-1},
    m = S A y / s2, A = L^{-1} K_uf. Returns q_mu (P, M), q_sqrt = chol(S) (P, M, M)."""
    A = _whitened_projection(zu, xs, ls, sf2, jitter)
    M = zu.shape[1]
    B = torch.eye(M, dtype=xs.dtype, device=xs.device) + (A @ A.transpose(-1, -2)) / noise_var[:, None, None]
    LB = robust_cholesky(B, "I + A A^T / sigma_n^2 of output {index}")
    rhs = (A @ ys.T[:, :, None]) / noise_var[:, None, None]
    q_mu = torch.cholesky_solve(rhs, LB)[..., 0]
    S = torch.cholesky_inverse(LB)
    return q_mu, robust_cholesky(0.5 * (S + S.transpose(-1, -2)), "S of output {index}")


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
        zu = initial_inducing_inputs(xs, num_inducing, init_inducing, P, seed, std, kmeans_iterations)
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


def natgrad_q(
    q_mu: torch.Tensor,
    q_sqrt: torch.Tensor,
    A: torch.Tensor,
    y: torch.Tensor,
    noise_var: torch.Tensor,
    scale: float,
    step: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """One natural-gradient step of the whitened q(v) on a minibatch (Hensman et al. 2013).

    For a Gaussian likelihood the natural gradient step of size ``step`` (gamma) mixes the natural
    parameters: Lambda' = (1-gamma) S^{-1} + gamma (I + scale A A^T / s2),
    eta' = (1-gamma) S^{-1} m + gamma scale A y / s2, with A = L^{-1} K_ub (P, M, B), y (P, B),
    scale = N / B. gamma = 1 on the full batch gives :func:`collapsed_q`. Returns (q_mu, q_sqrt).
    """
    M = q_mu.shape[1]
    eye = torch.eye(M, dtype=q_mu.dtype, device=q_mu.device)
    prec = torch.cholesky_inverse(torch.tril(q_sqrt))
    eta = (prec @ q_mu[:, :, None])[..., 0]
    w = scale / noise_var[:, None, None]
    prec_hat = eye + w * (A @ A.transpose(-1, -2))
    eta_hat = (w * (A @ y[:, :, None]))[..., 0]
    prec_new = (1.0 - step) * prec + step * prec_hat
    eta_new = (1.0 - step) * eta + step * eta_hat
    Lp = robust_cholesky(0.5 * (prec_new + prec_new.transpose(-1, -2)), "q(v) precision of output {index}")
    S = torch.cholesky_inverse(Lp)
    q_mu_new = torch.cholesky_solve(eta_new[:, :, None], Lp)[..., 0]
    return q_mu_new, robust_cholesky(0.5 * (S + S.transpose(-1, -2)), "S of output {index}")


@with_torch_threads
def train_svgp(
    model: SVGP,
    dataset: GPDataset,
    *,
    iterations: int = 2000,
    learning_rate: float = 0.05,
    final_lr_fraction: float = 0.06,
    batch_size: int = 128,
    q_update: str = "natgrad",
    natgrad_step: float = 0.3,
    final_q: str = "collapsed",
    seed: int = 0,
    log_every: int = 50,
    device: str | torch.device = "cpu",
    train_inducing: bool = True,
    train_hyperparameters: bool = True,
    train_variational: bool = True,
    num_threads: int | None = 1,
    on_log: LogFn | None = None,
) -> SVGP:
    """Maximise the minibatch ELBO (4.30).

    Hyperparameters and inducing inputs: Adam with ``learning_rate``, decayed geometrically to
    ``learning_rate * final_lr_fraction`` at the last iteration (1.0 = constant; the decay removes
    most minibatch noise from the final parameters). q(v): ``q_update="natgrad"`` (natural-gradient
    steps of size ``natgrad_step`` on each minibatch, :func:`natgrad_q`, as in Hensman et al. 2013)
    or ``"adam"`` (q_mu, q_sqrt in the Adam parameter set). ``final_q="collapsed"`` finally sets q(v)
    to its exact maximiser of the same ELBO for the final hyperparameters and inducing inputs
    (:func:`collapsed_q`, full data, O(N M^2)); ``"none"`` keeps the last iterate.
    Minibatches of ``batch_size`` are drawn without replacement from a per-epoch permutation of a
    torch.Generator seeded with ``seed``. ``num_threads``: torch intra-op threads while training
    (1 is fastest for these small ops and reproducible; restored afterwards; None = leave).
    The ``train_*`` flags freeze parameter groups. ``on_log`` receives full-data diagnostics at
    iteration 0, every ``log_every`` iterations and at the end. Returns the trained model.
    """
    if q_update not in ("natgrad", "adam"):
        raise ConfigError("gp.q_update", f"unknown q(v) update {q_update!r}", "use 'natgrad' or 'adam'")
    if final_q not in ("collapsed", "none"):
        raise ConfigError("gp.final_q", f"unknown final q(v) step {final_q!r}", "use 'collapsed' or 'none'")
    if not 0.0 < final_lr_fraction <= 1.0:
        raise ConfigError(
            "gp.final_lr_fraction",
            f"must be in (0, 1], got {final_lr_fraction}",
            "use e.g. 0.06 (1.0 = constant learning rate)",
        )
    if not 0.0 < natgrad_step <= 1.0:
        raise ConfigError("gp.natgrad_step", f"must be in (0, 1], got {natgrad_step}", "use e.g. 0.1")
    xs, ys = model._standardised(dataset, device)
    N = xs.shape[0]
    s = model.standardisation
    y_std = torch.as_tensor(s.y_std, dtype=DTYPE, device=device)
    log_y_std = np.log(s.y_std)

    def t(a: np.ndarray, grad: bool) -> torch.Tensor:
        return torch.tensor(a, dtype=DTYPE, device=device, requires_grad=grad)

    raw = [t(a, train_hyperparameters) for a in (model.raw_lengthscale, model.raw_signal_var, model.raw_noise_std)]
    zu = t(model.inducing, train_inducing)
    adam_q = train_variational and q_update == "adam"
    q_mu, q_sqrt = t(model.q_mu, adam_q), t(model.q_sqrt, adam_q)
    params = [p for p in (*raw, zu, q_mu, q_sqrt) if p.requires_grad]
    natgrad = train_variational and q_update == "natgrad"

    def elbo(x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        ls, sf2, nv = constrained_hyperparameters(*raw, model.noise_std_floor, y_std)
        return (*svgp_elbo_std(x, y, N, zu, q_mu, q_sqrt, ls, sf2, nv, model.jitter), nv)

    def current() -> SVGP:
        r = [p.detach().cpu().numpy() for p in raw]
        return model._replace(
            raw_lengthscale=r[0],
            raw_signal_var=r[1],
            raw_noise_std=r[2],
            inducing=zu.detach().cpu().numpy(),
            q_mu=q_mu.detach().cpu().numpy(),
            q_sqrt=q_sqrt.detach().cpu().numpy(),
        )

    def emit(it: int) -> None:
        if on_log is None:
            return
        with torch.no_grad():
            e, mean, _, _ = elbo(xs, ys)
        err = (mean - ys.T).cpu().numpy() * s.y_std[:, None]
        cur = current()
        on_log(
            it,
            e.cpu().numpy() - N * log_y_std,
            np.sqrt(np.mean(err**2, axis=1)),
            cur.lengthscales,
            cur.signal_variance,
            cur.noise_variance,
        )

    apply_final = final_q == "collapsed" and train_variational and iterations > 0

    def final() -> SVGP:
        if apply_final:
            with torch.no_grad():
                ls, sf2, nv = constrained_hyperparameters(*raw, model.noise_std_floor, y_std)
                new_mu, new_sqrt = collapsed_q(xs, ys, zu, ls, sf2, nv, model.jitter)
                q_mu.copy_(new_mu)
                q_sqrt.copy_(new_sqrt)
            emit(iterations)
        return current()

    emit(0)
    if iterations == 0 or not (params or natgrad):
        return final()
    opt = torch.optim.Adam(params, lr=learning_rate, fused=True) if params else None
    decay = final_lr_fraction ** (1.0 / (iterations - 1)) if iterations > 1 else 1.0
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=decay) if opt is not None else None
    gen = torch.Generator(device=device)
    gen.manual_seed(seed)
    B = min(batch_size, N)
    perm = torch.randperm(N, generator=gen, device=device)
    pos = 0
    for it in range(1, iterations + 1):
        if pos + B > N:
            perm = torch.randperm(N, generator=gen, device=device)
            pos = 0
        idx = perm[pos : pos + B]
        pos += B
        xb, yb = xs[idx], ys[idx]
        e, _, A, nv = elbo(xb, yb)
        if opt is not None:
            opt.zero_grad()
            (-e.sum() / N).backward()
            opt.step()
            sched.step()
        if natgrad:
            with torch.no_grad():
                new_mu, new_sqrt = natgrad_q(q_mu, q_sqrt, A.detach(), yb.T, nv.detach(), N / B, natgrad_step)
                q_mu.copy_(new_mu)
                q_sqrt.copy_(new_sqrt)
        if (it % log_every == 0 or it == iterations) and not (it == iterations and apply_final):
            emit(it)
    return final()
