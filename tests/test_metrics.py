"""Table metrics: tracking RMSE (6.3, 6.7) over the N_T + 1 samples divided by N_T, RMSE over rows, one-step
prediction RMSE, wrapped Euler-angle RMSE (6.8)."""

import numpy as np
import pytest

from gpmpc.metrics import rmse_orientation_deg, rmse_prediction, rmse_rows, rmse_tracking, wrap_deg


def test_rmse_rows_is_the_root_mean_squared_row_norm():
    a = np.array([[3.0, 4.0], [0.0, 0.0]])
    assert rmse_rows(a, np.zeros((2, 2))) == pytest.approx(np.sqrt(25.0 / 2))
    with pytest.raises(ValueError):
        rmse_rows(a, np.zeros((3, 2)))


def test_tracking_rmse_divides_the_sum_over_k_0_to_N_T_by_N_T():
    """Eq. 6.3 as printed: N_T = 10 steps, 11 samples with error [k, 0]: sqrt(sum_k k^2 / 10) = sqrt(38.5)."""
    k = np.arange(11.0)
    err = np.stack([k, np.zeros_like(k)], axis=1)
    assert rmse_tracking(err, np.zeros_like(err)) == pytest.approx(np.sqrt(385.0 / 10.0), rel=1e-15)
    assert rmse_tracking(err + 2.0, np.full_like(err, 2.0)) == pytest.approx(np.sqrt(38.5), rel=1e-12)
    with pytest.raises(ValueError, match="at least one step"):
        rmse_tracking(err[:1], err[:1])
    with pytest.raises(ValueError, match="shape"):
        rmse_tracking(err, err[:, :1])


def test_prediction_rmse_compares_with_the_next_measurement():
    x = np.arange(5.0)[:, None]
    assert rmse_prediction(x[1:], x) == 0.0  # perfect one-step predictions
    assert rmse_prediction(x[:-1], x) == pytest.approx(1.0)


def test_orientation_rmse_wraps_at_180_degrees():
    assert np.allclose(wrap_deg([179.0, -179.0, 360.0, 190.0]), [179.0, -179.0, 0.0, -170.0])
    # roll reference 180 deg: measured -179 and +179 are both 1 deg away
    # one step, two samples: the sum over k = 0, 1 divided by N_T = 1 (6.8)
    meas = np.array([[-179.0, 0.0, 0.0], [179.0, 0.0, 0.0]])
    ref = np.array([[180.0, 0.0, 0.0], [180.0, 0.0, 0.0]])
    assert rmse_orientation_deg(meas, ref) == pytest.approx(np.sqrt(2.0))
    assert rmse_orientation_deg(meas + [0.0, 3.0, 4.0], ref) == pytest.approx(np.sqrt(52.0))
