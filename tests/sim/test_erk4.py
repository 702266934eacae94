"""ERK4 simulator: energy conservation, friction dissipation, seeded noise, config validation."""

import numpy as np
import pytest

from gpmpc.errors import ConfigError
from gpmpc.robots.planar2 import Planar2Model, Planar2Params
from gpmpc.sim.erk4 import ERK4Simulator

FRICTIONLESS = Planar2Params((1.0, 1.0), (5.0, 5.0), (6.25e-3, 6.25e-3), (0.0, 0.0))
WITH_FRICTION = Planar2Params((1.0, 1.0), (5.0, 5.0), (6.25e-3, 6.25e-3), (1.5, 1.5))


def _sim(params, noise=0.0, seed=0):
    return ERK4Simulator(Planar2Model(params), dt=1e-3, control_period=0.01, velocity_noise_std=noise, seed=seed)


@pytest.mark.parametrize("q0", [[0.3, 0.5], [-1.0, 0.8], [-1.8, 0.3]])
def test_energy_is_conserved_without_friction_and_input(q0):
    sim, m = _sim(FRICTIONLESS), Planar2Model(FRICTIONLESS)
    sim.reset(np.array(q0), np.array([0.5, -0.3]))
    e0 = m.energy(sim.true_state[:2], sim.true_state[2:])
    for _ in range(100):  # 1 s
        sim.step(np.zeros(2))
        x = sim.true_state
        assert abs(m.energy(x[:2], x[2:]) - e0) / abs(e0) < 1e-6


def test_viscous_friction_dissipates_at_the_modelled_rate():
    """dE/dt = -qd^T F_v qd with zero torque: integrate the dissipated power and compare."""
    sim, m = _sim(WITH_FRICTION), Planar2Model(WITH_FRICTION)
    sim.reset(np.array([0.2, 0.4]), np.array([1.0, -1.0]))
    e_prev, dissipated = m.energy(sim.true_state[:2], sim.true_state[2:]), 0.0
    e0 = e_prev
    for _ in range(50):
        qd_before = sim.true_state[2:]
        sim.step(np.zeros(2))
        qd_after = sim.true_state[2:]
        power = 0.5 * (1.5 * qd_before @ qd_before + 1.5 * qd_after @ qd_after)  # trapezoid over the period
        dissipated += power * 0.01
    e1 = m.energy(sim.true_state[:2], sim.true_state[2:])
    assert e1 < e0
    assert abs((e0 - e1) - dissipated) / dissipated < 0.02


def test_constant_torque_is_held_over_the_control_period():
    a, b = _sim(FRICTIONLESS), _sim(FRICTIONLESS)
    fine = ERK4Simulator(Planar2Model(FRICTIONLESS), dt=1e-3, control_period=1e-3, velocity_noise_std=0, seed=0)
    for s in (a, fine):
        s.reset(np.array([0.1, 0.2]), np.zeros(2))
    a.step(np.array([30.0, 5.0]))
    for _ in range(10):
        fine.step(np.array([30.0, 5.0]))
    np.testing.assert_allclose(a.true_state, fine.true_state, atol=1e-12)
    assert b is not a


def test_velocity_noise_is_seeded_and_has_the_configured_std():
    s1, s2, s3 = _sim(FRICTIONLESS, 2e-4, 7), _sim(FRICTIONLESS, 2e-4, 7), _sim(FRICTIONLESS, 2e-4, 8)
    for s in (s1, s2, s3):
        s.reset(np.array([0.1, 0.2]), np.zeros(2))
    m1 = np.array([s1.measure().qd for _ in range(4000)])
    m2 = np.array([s2.measure().qd for _ in range(4000)])
    m3 = np.array([s3.measure().qd for _ in range(4000)])
    np.testing.assert_array_equal(m1, m2)
    assert not np.allclose(m1, m3)
    assert abs(m1.std() - 2e-4) < 1e-5
    np.testing.assert_array_equal(s1.measure().q, s1.true_state[:2])  # angles are noise-free


def test_control_period_must_be_a_multiple_of_dt():
    with pytest.raises(ConfigError, match="sim.control_period"):
        ERK4Simulator(Planar2Model(FRICTIONLESS), dt=0.003, control_period=0.01, velocity_noise_std=0, seed=0)
