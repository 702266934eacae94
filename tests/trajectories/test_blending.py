"""Blending shapes (5.19)-(5.22), linear blend (5.18)/(5.23) and SLERP blend (5.24)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.errors import ConfigError
from gpmpc.geometry.rotations import quat_product, quat_to_rotvec, rotvec_to_quat
from gpmpc.trajectories.blending import (
    Blend,
    ExponentialShape,
    LogisticShape,
    blend_from_config,
    blend_linear,
    blend_orientation,
    exponential_beta,
    logistic_beta,
    make_blend,
)

SHAPES = [
    LogisticShape(1.0),
    LogisticShape(10.0),
    LogisticShape(40.0),
    ExponentialShape(1.0),
    ExponentialShape(2.0),
    ExponentialShape(4.0),
]


@pytest.mark.parametrize("shape", SHAPES)
def test_shape_endpoints_monotone_and_derivative(shape):
    s = np.linspace(0.0, 1.0, 2001)
    b = shape.beta(s)
    assert abs(b[0]) < 1e-14 and abs(b[-1] - 1.0) < 1e-12
    assert np.all(np.diff(b) >= -1e-15)
    h = 1e-6
    sm = s[1:-1]
    fd = (shape.beta(sm + h) - shape.beta(sm - h)) / (2 * h)
    np.testing.assert_allclose(shape.dbeta_ds(sm), fd, rtol=1e-6, atol=1e-7)


def test_exponential_starts_at_rest_logistic_does_not():
    assert ExponentialShape(2.0).dbeta_ds(np.array(0.0)) == 0.0
    assert LogisticShape(10.0).dbeta_ds(np.array(0.0)) > 1.0  # step in the initial velocity (§5.2.1)


def test_closed_forms_of_5_19_and_5_21():
    k, s = 5.0, 0.3
    a, b = 2 * (1 + np.exp(-k)) / (1 - np.exp(-k)), (1 + np.exp(-k)) / (1 - np.exp(-k))
    assert abs(logistic_beta(s, k) - (a / (1 + np.exp(-k * s)) - b)) < 1e-15
    al = 1.5
    assert abs(exponential_beta(s, al) - (1 - np.exp(-((al * s) ** 3))) / (1 - np.exp(-(al**3)))) < 1e-15


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(["logistic", "exponential"]), st.floats(0.5, 20.0), st.floats(0.1, 20.0))
def test_time_blend_rate_is_time_derivative(kind, steep, duration):
    blend = make_blend(kind, duration, steep)
    t = np.linspace(-1.0, duration + 1.0, 401)
    beta, beta_dot = blend(t)
    assert np.all(beta[t <= 0] == 0.0) and np.all(beta[t >= duration] == 1.0)
    assert np.all(beta_dot[t < 0] == 0.0) and np.all(beta_dot[t >= duration] == 0.0)
    h = 1e-6 * duration
    inner = t[(t > 2 * h) & (t < duration - 2 * h)]
    fd = (blend(inner + h)[0] - blend(inner - h)[0]) / (2 * h)
    np.testing.assert_allclose(blend(inner)[1], fd, rtol=1e-5, atol=1e-6 / duration)


def test_zero_duration_means_no_blending_and_bad_values_raise():
    beta, beta_dot = make_blend("exponential", 0.0)(np.array([0.0, 1.0]))
    assert np.all(beta == 1.0) and np.all(beta_dot == 0.0)
    with pytest.raises(ConfigError, match="blending.kind"):
        make_blend("quintic", 1.0)
    with pytest.raises(ConfigError):
        make_blend("logistic", -1.0)
    with pytest.raises(ConfigError):
        make_blend("exponential", 1.0, 0.0)(np.array([0.5]))


def test_blend_from_config():
    blend = blend_from_config({"kind": "logistic", "duration": 3.0, "steepness": 7.0})
    assert blend.duration == 3.0 and blend.shape == LogisticShape(7.0)
    assert blend_from_config({"kind": "exponential", "duration": 2.0}).shape == ExponentialShape()
    assert blend_from_config(None) is None
    with pytest.raises(ConfigError, match="trajectory.blending.duration"):
        blend_from_config({"kind": "logistic"})


def test_linear_blend_5_18_and_rate_5_23():
    blend = Blend(ExponentialShape(2.0), 4.0)
    t = np.linspace(0.0, 8.0, 801)
    target = np.stack([np.sin(t), t**2], -1)
    target_rate = np.stack([np.cos(t), 2 * t], -1)
    p0 = np.array([2.0, -1.0])
    p, pd = blend_linear(t, p0, target, target_rate, blend)
    np.testing.assert_allclose(p[0], p0, atol=1e-15)
    np.testing.assert_allclose(pd[0], 0.0, atol=1e-15)
    after = t >= 4.0
    np.testing.assert_allclose(p[after], target[after], atol=1e-15)
    np.testing.assert_allclose(pd[after], target_rate[after], atol=1e-15)
    np.testing.assert_allclose(np.gradient(p, t, axis=0)[5:395], pd[5:395], atol=2e-3)


def test_orientation_blend_follows_the_shape_about_a_fixed_axis():
    blend = Blend(LogisticShape(10.0), 2.0)
    t = np.linspace(0.0, 3.0, 31)
    q0 = rotvec_to_quat(np.array([0.1, 0.2, -0.3]))
    dv = np.array([0.0, 1.0, 1.0])  # relative rotation (body frame of q0)
    q1 = quat_product(q0, rotvec_to_quat(dv))
    q = blend_orientation(t, q0, -q1, blend)  # -q1: same rotation, SLERP must still take the short way
    beta, _ = blend(t)
    rel = quat_to_rotvec(quat_product(np.array([1, -1, -1, -1]) * q0, q))
    np.testing.assert_allclose(rel, beta[:, None] * dv, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
