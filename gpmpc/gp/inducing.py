"""Inducing-input initialisation for the sparse GPs (SVGP, FITC, VFE): seeded k-means, random subset or given."""

from __future__ import annotations

import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.gp.dataset import Standardisation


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
