"""UR10e Fourier joint trajectory (6.4)-(6.5) with joint blending (5.18)/(5.23), Table 6.9 coefficients."""

import numpy as np
import pytest
from omegaconf import OmegaConf

from gpmpc.errors import ConfigError
from gpmpc.resources import conf_dir
from gpmpc.trajectories.blending import ExponentialShape
from gpmpc.trajectories.fourier import FourierTrajectory

CFG = OmegaConf.load(conf_dir() / "trajectory" / "ur10e_fourier.yaml")
RNG = np.random.default_rng(0)


def _random_traj(blend=None, nq=3, L=4):
    return FourierTrajectory(
        RNG.normal(size=nq), 0.3 * RNG.normal(size=(nq, L)), 0.3 * RNG.normal(size=(nq, L)), 0.4, blend
    )


def test_config_holds_the_thesis_values():
    traj = FourierTrajectory.from_config(CFG)
    assert traj.nq == 6 and traj.n_harmonics == 5 and abs(traj.omega_f - 0.05 * np.pi) < 1e-15
    assert traj.a[0].tolist() == [0.8, -0.25, 0.2, -0.06, 0.1] and traj.b[0].tolist() == [-0.6, 0.3, 0.1, 0.02, 0.04]
    assert traj.a[5, 2] == 0.023 and traj.b[3, 2] == 0.014 and traj.b[4, 3] == -0.14
    np.testing.assert_allclose(np.rad2deg(traj.q0), [100, -150, -50, -70, -70, 90])
    assert traj.blend.duration == 5.0 and isinstance(traj.blend.shape, ExponentialShape)


def test_matches_eq_6_4_term_by_term_and_starts_at_q0():
    traj = _random_traj()
    t = np.array([0.0, 0.7, 3.1])
    expected = np.tile(traj.q0, (3, 1))
    for l in range(1, traj.n_harmonics + 1):
        ph = l * traj.omega_f * t[:, None]
        expected += traj.a[:, l - 1] * np.sin(ph) + traj.b[:, l - 1] * np.cos(ph) - traj.b[:, l - 1]
    np.testing.assert_allclose(traj.position(t), expected, atol=1e-14)
    np.testing.assert_allclose(traj.position(np.zeros(1))[0], traj.q0, atol=1e-15)


def test_velocity_and_acceleration_are_finite_difference_derivatives():
    traj = _random_traj()
    t, h = np.linspace(0.0, 40.0, 201), 1e-5
    np.testing.assert_allclose(traj.velocity(t), (traj.position(t + h) - traj.position(t - h)) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(traj.acceleration(t), (traj.velocity(t + h) - traj.velocity(t - h)) / (2 * h), atol=1e-8)


def test_blended_reference_starts_at_rest_and_equals_raw_after_T_b():
    traj = FourierTrajectory.from_config(CFG)
    raw = FourierTrajectory(traj.q0, traj.a, traj.b, traj.omega_f, None)
    t = np.arange(0.0, 40.0, 0.01)
    ref, unblended = traj.joint_state_reference(t), raw.joint_state_reference(t)
    assert ref.shape == (t.size, 12)
    np.testing.assert_allclose(ref[0, :6], traj.q0, atol=1e-15)
    np.testing.assert_allclose(ref[0, 6:], 0.0, atol=1e-15)
    after = t >= traj.blend.duration
    np.testing.assert_allclose(ref[after], unblended[after], atol=1e-14)
    assert np.abs(ref[~after] - unblended[~after]).max() > 1e-2  # blending does change the first T_b seconds
    np.testing.assert_allclose(np.gradient(ref[:, :6], t, axis=0)[1:-1], ref[1:-1, 6:], atol=1e-3)
    assert np.abs(ref[:, 6:]).max() < 1.0  # within the Table 6.10 velocity limit of 1 rad/s


def test_blend_from_another_start():
    traj = FourierTrajectory.from_config(CFG)
    q_start = traj.q0 + 0.2
    ref = traj.joint_state_reference(np.array([0.0, 1.0]), q_start=q_start)
    np.testing.assert_allclose(ref[0], np.r_[q_start, np.zeros(6)], atol=1e-15)
    with pytest.raises(ConfigError):
        traj.joint_state_reference(np.array([0.0]), q_start=np.zeros(5))


def test_q0_argument_overrides_config():
    q0 = np.linspace(-1, 1, 6)
    np.testing.assert_allclose(FourierTrajectory.from_config(CFG, q0=q0).q0, q0)


def test_bad_configs_raise():
    with pytest.raises(ConfigError, match="n_harmonics"):
        FourierTrajectory.from_config(OmegaConf.merge(CFG, {"n_harmonics": 4}))
    with pytest.raises(ConfigError, match="kind"):
        FourierTrajectory.from_config(OmegaConf.merge(CFG, {"kind": "trefoil3d"}))
    with pytest.raises(ConfigError, match="blending.kind"):
        FourierTrajectory.from_config(OmegaConf.merge(CFG, {"blending": {"kind": "cubic"}}))
    bad = OmegaConf.to_container(CFG)
    del bad["omega_f"]
    with pytest.raises(ConfigError, match="trajectory.omega_f"):
        FourierTrajectory.from_config(bad)
    with pytest.raises(ConfigError):
        FourierTrajectory(np.zeros(6), np.zeros((5, 5)), np.zeros((5, 5)), 0.1)
