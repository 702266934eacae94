"""GPDataset validation, residual dataset (4.33) and standardisation."""

from __future__ import annotations

import numpy as np
import pytest

from gpmpc.errors import ConfigError, NonFiniteDataError
from gpmpc.gp.dataset import GPDataset, Standardisation, residual_dataset


def test_dataset_defaults_and_dims():
    ds = GPDataset(np.zeros((5, 3)), np.ones((5, 2)))
    assert ds.input_names == ["z0", "z1", "z2"] and ds.output_names == ["y0", "y1"]
    assert (ds.num_samples, ds.input_dim, ds.output_dim, len(ds)) == (5, 3, 2, 5)
    assert ds.Z.dtype == np.float64


@pytest.mark.parametrize(
    "Z, Y, names, field",
    [
        (np.zeros(5), np.zeros((5, 1)), None, "dataset.Z"),
        (np.zeros((5, 2)), np.zeros(5), None, "dataset.Y"),
        (np.zeros((5, 2)), np.zeros((4, 1)), None, "dataset"),
        (np.zeros((5, 2)), np.zeros((5, 1)), (["a"], None), "dataset.input_names"),
        (np.zeros((5, 2)), np.zeros((5, 1)), (None, ["a", "b"]), "dataset.output_names"),
        (np.zeros((0, 2)), np.zeros((0, 1)), None, "dataset"),
    ],
)
def test_dataset_shape_errors(Z, Y, names, field):
    with pytest.raises(ConfigError) as exc:
        GPDataset(Z, Y, *(names or (None, None)))
    assert exc.value.field == field
    assert exc.value.fix


@pytest.mark.parametrize("row, col, which", [(0, 0, "Z"), (3, 1, "Z"), (7, 0, "Y"), (2, 1, "Y")])
def test_dataset_nonfinite_reports_first_bad_row(row, col, which):
    Z, Y = np.zeros((10, 2)), np.zeros((10, 2))
    arr = Z if which == "Z" else Y
    arr[row, col] = np.nan
    arr[9, 0] = np.inf  # a later bad row must not be reported
    with pytest.raises(NonFiniteDataError) as exc:
        GPDataset(Z, Y)
    assert exc.value.index == row
    assert exc.value.what == ("GP inputs Z" if which == "Z" else "GP targets Y")


def test_residual_dataset_matches_eq_4_33():
    rng = np.random.default_rng(0)
    T, nx, nu = 20, 4, 2
    dt = 0.01
    A = np.eye(nx) + dt * rng.normal(size=(nx, nx))
    B = dt * rng.normal(size=(nx, nu))
    Bd = np.vstack([np.zeros((2, 2)), dt * np.eye(2)])  # disturbance acts on the velocities
    x = np.zeros((T + 1, nx))
    x[0] = rng.normal(size=nx)
    u = rng.normal(size=(T, nu))
    d = np.stack([np.sin(np.arange(T)), np.cos(np.arange(T))], axis=1)
    for k in range(T):
        x[k + 1] = A @ x[k] + B @ u[k] + Bd @ d[k]

    def f_prior(xk, uk):
        return xk @ A.T + uk @ B.T

    ds = residual_dataset(x, u, f_prior, Bd)
    np.testing.assert_allclose(ds.Y, d, atol=1e-10)  # pinv(Bd) recovers the disturbance
    np.testing.assert_array_equal(ds.Z, np.concatenate([x[:-1], u], axis=1))
    assert ds.input_names == ["x0", "x1", "x2", "x3", "u0", "u1"] and ds.output_names == ["d0", "d1"]


def test_residual_dataset_errors():
    x, u, Bd = np.zeros((6, 2)), np.zeros((5, 1)), np.eye(2)
    ok = lambda xk, uk: xk  # noqa: E731
    with pytest.raises(ConfigError, match="residual_dataset.u"):
        residual_dataset(x, u[:4], ok, Bd)
    with pytest.raises(ConfigError, match="residual_dataset.Bd"):
        residual_dataset(x, u, ok, np.eye(3))
    with pytest.raises(ConfigError, match="f_prior"):
        residual_dataset(x, u, lambda xk, uk: xk[:, :1], Bd)
    x_bad = x.copy()
    x_bad[2, 1] = np.nan
    with pytest.raises(NonFiniteDataError) as exc:
        residual_dataset(x_bad, u, ok, Bd)
    assert exc.value.index == 2 and "states" in exc.value.what

    def f_nan(xk, uk):
        out = xk.copy()
        out[4, 0] = np.nan
        return out

    with pytest.raises(NonFiniteDataError) as exc:
        residual_dataset(x, u, f_nan, Bd)
    assert exc.value.index == 4


def test_standardisation_floor_and_identity():
    Z = np.stack([np.arange(5.0), np.full(5, 3.0)], axis=1)  # second column constant
    Y = np.arange(5.0)[:, None] * 2.0
    s = Standardisation.fit(Z, Y, std_floor=1e-6)
    np.testing.assert_allclose(s.z_mean, [2.0, 3.0])
    np.testing.assert_allclose(s.z_std, [np.std(np.arange(5.0)), 1e-6])
    np.testing.assert_allclose(s.y_std, [2.0 * np.std(np.arange(5.0))])
    i = Standardisation.identity(2, 1)
    assert np.all(i.z_std == 1) and np.all(i.y_mean == 0)
    assert set(s.to_meta()) == {"z_mean", "z_std", "y_mean", "y_std"}
