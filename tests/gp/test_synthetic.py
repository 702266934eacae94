"""The seeded synthetic arm data set used as the UR10e benchmark stand-in."""

import numpy as np
import pytest

from gpmpc.errors import ConfigError
from gpmpc.gp.synthetic import synthetic_arm_dataset


def test_shape_seed_and_structure():
    a, b = synthetic_arm_dataset(), synthetic_arm_dataset()
    assert a.Z.shape == (2700, 18) and a.Y.shape == (2700, 6) and a.input_names[6] == "qd1"
    np.testing.assert_array_equal(a.Y, b.Y)
    assert not np.array_equal(synthetic_arm_dataset(50, seed=1).Y, synthetic_arm_dataset(50, seed=2).Y)
    np.testing.assert_allclose(a.Z.std(0), np.repeat([1.0, 2.0, 5.0], 6), rtol=0.1)
    # noise-free targets are a deterministic function of z: noise_std sets the residual spread
    clean, noisy = synthetic_arm_dataset(500, noise_std=0.0), synthetic_arm_dataset(500, noise_std=0.1)
    assert 0.08 < np.std(noisy.Y - clean.Y) < 0.12 and np.all(clean.Y.std(0) > 0.1)


def test_bad_settings():
    with pytest.raises(ConfigError):
        synthetic_arm_dataset(n=1)
    with pytest.raises(ConfigError):
        synthetic_arm_dataset(scales=(1.0, 0.0, 1.0))
