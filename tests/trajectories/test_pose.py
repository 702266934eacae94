"""3-D trefoil pose reference (6.6) with fixed orientation r^Θ and position/SLERP blending (§6.2.2)."""

import numpy as np
import pytest
from omegaconf import OmegaConf

from gpmpc.errors import ConfigError
from gpmpc.geometry.rotations import quat_error_vector, rotvec_to_quat
from gpmpc.resources import conf_dir
from gpmpc.trajectories.pose import PoseReference, Trefoil3D

CFG = OmegaConf.load(conf_dir() / "trajectory" / "trefoil3d.yaml")


def test_config_holds_the_thesis_values():
    ref = PoseReference.from_config(CFG)
    assert ref.curve.a == 0.1 and ref.curve.omega == 0.25 and ref.curve.centre.tolist() == [0.2, 0.7, 1.3]
    np.testing.assert_allclose(np.abs(ref.orientation), [0, 1, 0, 0], atol=1e-15)  # roll 180 deg: x flip
    assert ref.blend.duration == 10.0


def test_trefoil_eq_6_6_and_velocity():
    c = Trefoil3D(0.1, 0.25, [0.2, 0.7, 1.3])
    np.testing.assert_allclose(c.position(np.zeros(1))[0], [0.2, 0.7 - 0.1, 1.3], atol=1e-15)
    w = 0.25 * 2.0
    np.testing.assert_allclose(
        c.position(np.array([2.0]))[0],
        0.1 * np.array([np.sin(w) + 2 * np.sin(2 * w), np.cos(w) - 2 * np.cos(2 * w), -3 * np.sin(3 * w)])
        + [0.2, 0.7, 1.3],
        atol=1e-15,
    )
    t, h = np.linspace(0, 30, 301), 1e-6
    np.testing.assert_allclose(c.velocity(t), (c.position(t + h) - c.position(t - h)) / (2 * h), atol=1e-8)


def test_sample_blends_from_the_initial_pose():
    ref = PoseReference.from_config(CFG)
    t = np.arange(0.0, 30.0, 0.015)
    p0, quat0 = np.array([0.6, 0.3, 1.0]), rotvec_to_quat(np.array([0.2, -0.4, 1.0]))
    s = ref.sample(t, p0, quat0)
    assert s.position.shape == (t.size, 3) and s.quaternion.shape == (t.size, 4) and s.velocity.shape == (t.size, 3)
    np.testing.assert_allclose(s.position[0], p0, atol=1e-15)
    np.testing.assert_allclose(s.velocity[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(s.quaternion[0], quat0, atol=1e-15)
    target = ref.target(t)
    after = t >= 10.0
    np.testing.assert_allclose(s.position[after], target.position[after], atol=1e-15)
    np.testing.assert_allclose(s.velocity[after], target.velocity[after], atol=1e-15)
    np.testing.assert_allclose(quat_error_vector(s.quaternion[after], target.quaternion[after]), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(s.quaternion, axis=-1), 1.0, atol=1e-12)
    smooth = np.abs(t - 10.0) > 0.02  # beta_dot has a small jump at T_b (3 c alpha^3 exp(-alpha^3) / T_b)
    smooth[[0, -1]] = False
    np.testing.assert_allclose(np.gradient(s.position, t, axis=0)[smooth], s.velocity[smooth], atol=1e-4)
    # the orientation error to the target shrinks monotonically during the blend
    err = np.linalg.norm(quat_error_vector(s.quaternion, target.quaternion), axis=-1)
    assert err[0] > 0.1 and np.all(np.diff(err[~after]) <= 1e-12)


def test_without_blend_sample_is_target_and_bad_inputs_raise():
    ref = PoseReference(Trefoil3D(0.1, 0.25, [0, 0, 0]), np.array([1.0, 0, 0, 0]), None)
    t = np.linspace(0, 5, 6)
    s = ref.sample(t, np.zeros(3), np.array([0.0, 1, 0, 0]))
    np.testing.assert_allclose(s.position, ref.curve.position(t))
    with pytest.raises(ConfigError):
        PoseReference.from_config(CFG).sample(t, np.zeros(2), np.array([1.0, 0, 0, 0]))
    with pytest.raises(ConfigError, match="kind"):
        PoseReference.from_config(OmegaConf.merge(CFG, {"kind": "fourier"}))
    with pytest.raises(ConfigError):
        Trefoil3D(0.1, 0.25, [0, 0])


def _lissajous_cfg(**over):
    cfg = OmegaConf.load(conf_dir() / "trajectory" / "lissajous3d.yaml")
    for k, v in over.items():
        cfg[k] = v
    return cfg


def test_lissajous3d_eq_d1_and_velocity_by_finite_differences():
    ref = PoseReference.from_config(_lissajous_cfg(centre=[0.5, -1.0, 1.2], blending=None))
    t = np.linspace(0.0, 40.0, 81)
    s = ref.sample(t, np.zeros(3), np.array([1.0, 0, 0, 0]))
    w = 0.1 * t
    expect = 0.1 * np.stack([np.sin(w), np.sin(w + np.pi / 2), np.sin(0.5 * w + np.pi)], -1) + [0.5, -1.0, 1.2]
    np.testing.assert_allclose(s.position, expect, atol=1e-12)
    h = 1e-6
    fd = (ref.curve.position(t + h) - ref.curve.position(t - h)) / (2 * h)
    np.testing.assert_allclose(s.velocity, fd, atol=1e-8)


def test_lissajous3d_null_centre_and_orientation_anchor_to_the_initial_pose():
    ref = PoseReference.from_config(_lissajous_cfg())  # centre: null, orientation: null, T_b = 15 s
    p0, quat0 = np.array([0.7, -1.1, 1.0]), rotvec_to_quat(np.array([0.3, -0.2, 0.1]))
    t = np.array([0.0, 20.0, 30.0])
    s = ref.sample(t, p0, quat0)
    np.testing.assert_allclose(s.position[0], p0, atol=1e-12)  # blended from the start
    w = 0.1 * t[1:]
    after = 0.1 * np.stack([np.sin(w), np.sin(w + np.pi / 2), np.sin(0.5 * w + np.pi)], -1) + p0
    np.testing.assert_allclose(s.position[1:], after, atol=1e-9)  # centred on p0 after T_b
    np.testing.assert_allclose(np.abs(quat_error_vector(s.quaternion[2], quat0)), 0.0, atol=1e-12)
    with pytest.raises(ConfigError, match="trajectory.centre"):
        ref.curve.position(t)  # an unanchored null centre is an error, not a silent origin
