"""Inducing-input initialisation for the sparse GPs (SVGP, FITC, VFE): seeded k-means, random subset or given; and
the greedy conditional-variance picks that replace redundant inducing inputs during training."""

from __future__ import annotations

import numpy as np
import torch

from gpmpc.errors import ConfigError
from gpmpc.gp.dataset import Standardisation
from gpmpc.gp.kernels import se_ard
from gpmpc.gp.linalg import robust_cholesky

#: relative jitter of the greedy initialisation's kernel matrix (keeps the picks defined on duplicated inputs)
GREEDY_JITTER = 1e-10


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
    x_sq = (X * X).sum(1)
    for _ in range(iterations):
        lab = nearest_centre(X, x_sq, centres)
        new = centres.copy()
        for c in range(k):
            members = X[lab == c]
            if members.shape[0]:
                new[c] = members.mean(0)
        if np.array_equal(new, centres):
            break
        centres = new
    return centres


#: bound on the rounding of the expanded squared distance |x|^2 + |c|^2 - 2 x.c and of the direct sum, relative to
#: |x|^2 + |c|^2 + 1: both err by at most ~2 (D + 3) eps of that, 2e-13 at D = 1000 inputs (eps = 1.1e-16)
NEAREST_MARGIN = 1e-12


def squared_distances(X: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """sum_d (x_nd - c_kd)^2 (N, k), summed directly (the exact reference of :func:`nearest_centre`)."""
    return ((X[:, None, :] - centres[None, :, :]) ** 2).sum(-1)


def nearest_centre(X: np.ndarray, x_sq: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Index of the nearest centre of every row of X (N,), exactly argmin over :func:`squared_distances`.

    The distances are expanded (|x|^2 + |c|^2 - 2 x.c, one GEMM) to rank the centres; a row whose best two expanded
    distances lie within NEAREST_MARGIN (|x|^2 + |c|^2 + 1) of each other, where the expansion's rounding could
    swap them, gets its distances summed directly, so every row's label is the direct sum's argmin (first on ties)."""
    if centres.shape[0] == 1:
        return np.zeros(X.shape[0], dtype=np.int64)
    c_sq = (centres * centres).sum(1)
    expanded = x_sq[:, None] + c_sq[None, :] - 2.0 * (X @ centres.T)
    two = np.partition(expanded, 1, axis=1)[:, :2]
    close = two[:, 1] - two[:, 0] <= NEAREST_MARGIN * (x_sq + c_sq.max() + 1.0)
    lab = expanded.argmin(1)
    if close.any():
        lab[close] = squared_distances(X[close], centres).argmin(1)
    return lab


def initial_inducing_inputs(
    xs: np.ndarray,
    num_inducing: int,
    init: str | np.ndarray,
    P: int,
    seed: int,
    std: Standardisation,
    kmeans_iterations: int = 25,
    lengthscale: float = 3.0,
) -> np.ndarray:
    """Inducing inputs (P, M, D) in STANDARDISED units.

    init: "kmeans" (seeded k-means on the standardised inputs), "random" (seeded random subset of the
    training inputs), "greedy" (:func:`conditional_variance_picks` from an empty set under the SE-ARD kernel with
    the initial ``lengthscale`` on every standardised input; deterministic, the seed is unused) or an array
    (M, D) / (P, M, D) in ORIGINAL input units.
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
        elif init == "greedy":
            x_t = torch.as_tensor(xs, dtype=torch.float64)
            ls, sf2 = torch.full((D,), float(lengthscale), dtype=torch.float64), torch.tensor(1.0, dtype=torch.float64)
            z = conditional_variance_picks(x_t, x_t[:0], ls, sf2, int(num_inducing), GREEDY_JITTER).numpy()
        else:
            raise ConfigError(
                "gp.init_inducing",
                f"unknown initialisation {init!r}",
                "use 'kmeans', 'random', 'greedy' or an (M, D) array",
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


def conditional_variance_picks(
    xs: torch.Tensor, kept: torch.Tensor, ls: torch.Tensor, sf2: torch.Tensor, count: int, jitter: float
) -> torch.Tensor:
    """``count`` training inputs (count, D), picked one after another where the conditional variance
    k(x, x) - k_K(x)^T (K_KK + jitter sf2 I)^{-1} k_K(x) given the inducing inputs ``kept`` (K, D) and the earlier
    picks is largest (greedy conditional-variance selection, Burt et al. 2020). One output: xs (N, D), ls (D,), sf2
    scalar tensor, all standardised; ``jitter`` relative to sf2, as the model's K_uu carries it. O(N (K + count)^2)."""

    def k(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return se_ard(a, b, ls[None], sf2.reshape(1))[0]

    eps = jitter * sf2
    if kept.shape[0]:
        L = robust_cholesky(k(kept, kept) + eps * torch.eye(kept.shape[0], dtype=xs.dtype), "K_uu of the kept inputs")
        A = torch.linalg.solve_triangular(L, k(kept, xs), upper=False)  # (K, N): whitened cross-covariance
    else:
        A = xs.new_zeros((0, xs.shape[0]))
    resid = sf2 - (A * A).sum(0)  # conditional variance of every training input
    picks = []
    for _ in range(int(count)):
        j = int(torch.argmax(resid))
        picks.append(j)
        row = (k(xs[j : j + 1], xs)[0] - A[:, j] @ A) / torch.sqrt(resid[j].clamp_min(0.0) + eps)  # new Cholesky row
        A = torch.cat([A, row[None]], dim=0)
        resid = resid - row * row
        resid[j] = -torch.inf  # never twice
    return xs[picks]
