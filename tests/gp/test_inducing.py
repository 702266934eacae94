"""The k-means start of the inducing inputs (gpmpc/gp/inducing.py): the nearest centre found through the expanded
distances is exactly the argmin of the directly summed ones, also where the expansion cancels or two centres tie."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.gp.inducing import kmeans, nearest_centre, squared_distances


def _labels(X: np.ndarray, centres: np.ndarray) -> np.ndarray:
    return nearest_centre(X, (X * X).sum(1), centres)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 300),
    d=st.integers(1, 20),
    k=st.integers(1, 12),
    offset=st.sampled_from([0.0, 1e3, 1e6]),
    grid=st.booleans(),
)
def test_nearest_centre_is_the_direct_argmin(seed, n, d, k, offset, grid):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, d)) + offset
    if grid:  # points on a coarse grid: exact ties between centres are common
        X = np.round(X * 2.0) / 2.0
    centres = X[rng.integers(0, n, size=k)].copy()
    if k > 2:
        centres[1] = centres[0]  # a duplicated centre: ties, resolved to the first index
    np.testing.assert_array_equal(_labels(X, centres), squared_distances(X, centres).argmin(1))


def test_points_midway_between_two_centres_go_to_the_first():
    centres = np.array([[0.0, 0.0], [2.0, 0.0], [9.0, 9.0]])
    X = np.array([[1.0, y] for y in np.linspace(-3, 3, 13)])  # equidistant from centres 0 and 1
    np.testing.assert_array_equal(_labels(X, centres), np.zeros(13, dtype=np.int64))


def test_near_ties_far_from_the_origin_follow_the_direct_sum():
    # centres 1 apart at 1e6: the expansion's rounding (~1e-4 there) hides distance differences of ~1e-9
    centres = np.array([[1e6, 3.0], [1e6 + 1.0, 3.0]])
    eps = 1e-9 * np.array([1.0, -1.0, 2.0, -3.0, 0.5, -0.5, 4.0, -4.0])
    X = np.stack([1e6 + 0.5 + eps, np.full(eps.size, 3.0)], axis=1)
    direct = squared_distances(X, centres).argmin(1)
    np.testing.assert_array_equal(direct, (eps > 0).astype(np.int64))  # the nearer centre
    np.testing.assert_array_equal(_labels(X, centres), direct)


def test_kmeans_is_unchanged_by_the_expansion():
    rng = np.random.default_rng(4)
    X = np.concatenate([rng.normal(size=(400, 6)) + 1e4, rng.normal(size=(10, 6)) + 1e4 + 5.0])

    def kmeans_direct(X, k, rng, iterations=25):  # the loop with the direct distances
        centres = kmeans(X, k, rng, 0)  # the same k-means++ seeding
        for _ in range(iterations):
            lab = squared_distances(X, centres).argmin(1)
            new = centres.copy()
            for c in range(k):
                if (lab == c).any():
                    new[c] = X[lab == c].mean(0)
            if np.array_equal(new, centres):
                break
            centres = new
        return centres

    np.testing.assert_array_equal(kmeans(X, 7, np.random.default_rng(1)), kmeans_direct(X, 7, np.random.default_rng(1)))
