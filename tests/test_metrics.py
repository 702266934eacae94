"""Table metrics: RMSE over rows (6.3, 6.7), one-step prediction RMSE, wrapped Euler-angle RMSE (6.8)."""

import numpy as np
import pytest

from gpmpc.metrics import rmse_orientation_deg, rmse_prediction, rmse_rows, wrap_deg


def test_rmse_rows_is_the_root_mean_squared_row_norm():
    a = np.array([[3.0, 4.0], [0.0, 0.0]])
    assert rmse_rows(a, np.zeros((2, 2))) == pytest.approx(np.sqrt(25.0 / 2))
    with pytest.raises(ValueError):
        rmse_rows(a, np.zeros((3, 2)))


def test_prediction_rmse_compares_with_the_next_measurement():
    x = np.arange(5.0)[:, None]
    assert rmse_prediction(x[1:], x) == 0.0  # perfect one-step predictions
    assert rmse_prediction(x[:-1], x) == pytest.approx(1.0)


def test_orientation_rmse_wraps_at_180_degrees():
    assert np.allclose(wrap_deg([179.0, -179.0, 360.0, 190.0]), [179.0, -179.0, 0.0, -170.0])
    # roll reference 180 deg: measured -179 and +179 are both 1 deg away
    meas = np.array([[-179.0, 0.0, 0.0], [179.0, 0.0, 0.0]])
    ref = np.array([[180.0, 0.0, 0.0], [180.0, 0.0, 0.0]])
    assert rmse_orientation_deg(meas, ref) == pytest.approx(1.0)
    assert rmse_orientation_deg(meas + [0.0, 3.0, 4.0], ref) == pytest.approx(np.sqrt(26.0))
