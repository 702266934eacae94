"""PyBullet back end: explicit viscous friction, motors off, agreement with Pinocchio, seeded noise, validation."""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest

from gpmpc.errors import ConfigError, MissingInputError
from gpmpc.sim.base import Measurement
from gpmpc.sim.pybullet_ import PyBulletSimulator

UR10E = Path(__file__).resolve().parents[2] / "data" / "robots" / "ur10e.urdf"
H = 0.005  # thesis §6.2 physics step [s]

# Link 1 swings about y (COM 0.25 m out along x), link 2 about z at the tip of link 1: a non-planar 3D chain.
# URDF joint damping is non-zero on purpose: the simulator must switch it off.
_LINKS = [
    dict(axis="0 1 0", origin="0 0 0.1", mass=2.0, com=0.25, inertia=(0.004, 0.04, 0.042), damping=0.7),
    dict(axis="0 0 1", origin="0.5 0 0", mass=1.0, com=0.2, inertia=(0.002, 0.015, 0.016), damping=0.3),
]
I_AXIS_1 = 0.04 + 2.0 * 0.25**2  # single link about its y axis: I_yy + m r^2 [kg m^2]


def _urdf(n_links: int) -> str:
    body = [
        '<link name="base"><inertial><mass value="1"/>'
        '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
    ]
    parent = "base"
    for i, ln in enumerate(_LINKS[:n_links], start=1):
        ixx, iyy, izz = ln["inertia"]
        body.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="{ln["origin"]}" rpy="0 0 0"/><axis xyz="{ln["axis"]}"/>'
            f'<limit lower="-1000" upper="1000" effort="1000" velocity="1000"/>'
            f'<dynamics damping="{ln["damping"]}"/></joint>'
            f'<link name="l{i}"><inertial><origin xyz="{ln["com"]} 0 0" rpy="0 0 0"/><mass value="{ln["mass"]}"/>'
            f'<inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        )
        parent = f"l{i}"
    return '<?xml version="1.0"?>\n<robot name="chain">\n' + "\n".join(body) + "\n</robot>\n"


@pytest.fixture
def urdf(tmp_path):
    def _write(n_links: int) -> Path:
        path = tmp_path / f"chain{n_links}.urdf"
        path.write_text(_urdf(n_links))
        return path

    return _write


def _sim(path, *, friction, gravity=0.0, dt=H, period=0.01, noise=0.0, seed=0, **kw) -> PyBulletSimulator:
    return PyBulletSimulator(
        path,
        dt=dt,
        control_period=period,
        velocity_noise_std=noise,
        seed=seed,
        viscous_friction=friction,
        gravity=gravity,
        **kw,
    )


# ---------------------------------------------------------------- viscous friction applied explicitly
def test_damping_torque_is_minus_fv_times_qd_at_the_substep(urdf):
    fv = np.array([1.5, 0.8])
    one = _sim(urdf(2), friction=fv, period=H)  # one sub-step per period
    two = _sim(urdf(2), friction=fv, period=2 * H)  # two sub-steps per period
    q0, qd0 = np.array([0.3, -0.7]), np.array([1.2, -0.9])
    one.reset(q0, qd0)
    two.reset(q0, qd0)
    one.step(np.zeros(2))
    np.testing.assert_allclose(one.last_damping_torque, -fv * qd0, rtol=0, atol=1e-14)
    qd_mid = one.true_state[2:]
    one.step(np.zeros(2))
    two.step(np.zeros(2))
    assert np.abs(qd_mid - qd0).max() > 1e-3  # the velocity really changed between the sub-steps
    np.testing.assert_allclose(two.last_damping_torque, -fv * qd_mid, rtol=0, atol=1e-14)
    np.testing.assert_allclose(two.true_state, one.true_state, rtol=0, atol=1e-14)


def test_spinning_link_decays_like_the_first_order_solution(urdf):
    """I qdd = -F_v qd: explicit friction per sub-step gives qd0 (1 - h F_v/I)^N exactly; the analytic
    qd0 exp(-F_v t/I) differs from that by ~ N (h F_v/I)^2 / 2 = 1 % over N = 200 steps with F_v/I = 2 /s."""
    fv = 2.0 * I_AXIS_1
    sim = _sim(urdf(1), friction=[fv])
    sim.reset(np.zeros(1), np.array([3.0]))
    for _ in range(100):  # 1 s = 200 sub-steps
        sim.step(np.zeros(1))
    qd = sim.true_state[1]
    np.testing.assert_allclose(qd, 3.0 * (1.0 - H * fv / I_AXIS_1) ** 200, rtol=1e-9)  # also: friction per dt
    np.testing.assert_allclose(qd, 3.0 * np.exp(-2.0), rtol=2e-2)


# ---------------------------------------------------------------- PyBullet's own damping and motors are off
def test_velocity_is_conserved_without_torque_gravity_and_friction(urdf):
    sim = _sim(urdf(1), friction=[0.0])
    sim.reset(np.array([0.4]), np.array([2.0]))
    for _ in range(100):
        sim.step(np.zeros(1))
    np.testing.assert_allclose(sim.true_state[1], 2.0, rtol=1e-12)
    np.testing.assert_allclose(sim.true_state[0], 0.4 + 2.0 * 1.0, rtol=1e-9)


def test_the_conservation_check_detects_pybullet_defaults(urdf):
    """Sensitivity of the test above: a raw PyBullet body (default velocity motor and damping) stops."""
    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(urdf(1)), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        p.setGravity(0, 0, 0, physicsClientId=cid)
        p.setTimeStep(H, physicsClientId=cid)
        p.resetJointState(body, 0, 0.4, 2.0, physicsClientId=cid)
        for _ in range(200):
            p.stepSimulation(physicsClientId=cid)
        assert abs(p.getJointState(body, 0, physicsClientId=cid)[1]) < 1.0
    finally:
        p.disconnect(physicsClientId=cid)


def test_pybullet_clamps_joint_speed_at_100_rad_per_s(urdf):
    """Documents PyBullet's built-in clamp (see the class docstring); nothing below it is touched."""
    sim = _sim(urdf(1), friction=[0.0])
    for qd0, expected in ((150.0, 100.0), (99.0, 99.0)):
        sim.reset(np.zeros(1), np.array([qd0]))
        sim.step(np.zeros(1))
        np.testing.assert_allclose(sim.true_state[1], expected, rtol=1e-12)


def test_pendulum_falls_under_gravity(urdf):
    """Horizontal link at rest: qdd = m g r / I about the pivot, so after two sub-steps qd = 2 h qdd."""
    sim = _sim(urdf(1), friction=[0.0], gravity=9.81)
    sim.reset(np.zeros(1), np.zeros(1))
    sim.step(np.zeros(1))
    np.testing.assert_allclose(sim.true_state[1], 2 * H * 2.0 * 9.81 * 0.25 / I_AXIS_1, rtol=1e-5)
    still = _sim(urdf(1), friction=[0.0], gravity=0.0)
    still.reset(np.zeros(1), np.zeros(1))
    still.step(np.zeros(1))
    assert still.true_state[1] == 0.0


# ---------------------------------------------------------------- agreement with Pinocchio forward dynamics
def _pin_fd(path: Path, fv: np.ndarray, gravity: float):
    model = pin.buildModelFromUrdf(str(path))
    model.gravity.linear[:] = [0.0, 0.0, -gravity]
    data = model.createData()
    return lambda q, v, tau: pin.aba(model, data, q, v, tau - fv * v)  # forward dynamics with -F_v qd added


def _erk4(fd, x, tau, h, n):  # classical RK4 (eq. 3.9)
    m = x.size // 2

    def f(s):
        return np.concatenate([s[m:], fd(s[:m], s[m:], tau)])

    for _ in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _symplectic_euler(fd, x, tau, h, n):
    m = x.size // 2
    q, v = x[:m].copy(), x[m:].copy()
    for _ in range(n):
        v = v + h * fd(q, v, tau)
        q = q + h * v
    return np.concatenate([q, v])


def _check_against_pinocchio(sim: PyBulletSimulator, fd, states, torques):
    """Two checks per state over one 10 ms period (2 sub-steps of h = 5 ms):
    1. PyBullet is semi-implicit Euler on the same dynamics: equal to pin.aba stepped that way to 1e-9.
    2. Against a fine ERK4 reference (h/50) the error is the scheme's leading-order truncation error over two
       steps, (q, qd) error = (h^2 a0, -h^2 da/dt(0)) (Taylor expansion); we require the residual after
       subtracting it to be < 25 % of its size (the O(h^3) rest measured ~10 %) -- so the tolerance is
       derived, not tuned, and a missing friction term or wrong inertia (errors ~ h|Δa|) fails it."""
    n = sim.nq
    for x0, tau in zip(states, torques, strict=True):
        sim.reset(x0[:n], x0[n:])
        sim.step(tau)
        xp = sim.true_state
        np.testing.assert_allclose(xp, _symplectic_euler(fd, x0, tau, H, 2), rtol=0, atol=1e-9)
        xe = _erk4(fd, x0, tau, H / 50, 100)
        d = 1e-4
        xf, xb = _erk4(fd, x0, tau, d, 1), _erk4(fd, x0, tau, -d, 1)
        adot = (fd(xf[:n], xf[n:], tau) - fd(xb[:n], xb[n:], tau)) / (2 * d)
        predicted = np.concatenate([H**2 * fd(x0[:n], x0[n:], tau), -(H**2) * adot])
        assert np.abs((xp - xe) - predicted).max() < 0.25 * np.abs(predicted).max() + 1e-9


def test_one_period_matches_pinocchio_forward_dynamics(urdf):
    fv, g = np.array([1.5, 0.8]), 9.81
    rng = np.random.default_rng(3)
    states = np.hstack([rng.uniform(-2, 2, (6, 2)), rng.uniform(-1.5, 1.5, (6, 2))])
    torques = rng.uniform(-10, 10, (6, 2))
    _check_against_pinocchio(_sim(urdf(2), friction=fv, gravity=g), _pin_fd(urdf(2), fv, g), states, torques)


# ---------------------------------------------------------------- measurement noise
def test_noise_is_seeded_and_independent_of_the_physics(urdf):
    a = _sim(urdf(2), friction=[1.0, 1.0], gravity=9.81, noise=2e-4, seed=7)
    b = _sim(urdf(2), friction=[0.0, 0.0], gravity=0.0, noise=2e-4, seed=7)
    c = _sim(urdf(2), friction=[1.0, 1.0], gravity=9.81, noise=2e-4, seed=8)
    quiet = _sim(urdf(2), friction=[1.0, 1.0], gravity=9.81, noise=0.0, seed=7)
    a.reset(np.array([0.1, 0.2]), np.zeros(2))
    b.reset(np.array([-1.0, 0.5]), np.array([0.3, 0.3]))
    c.reset(np.array([0.1, 0.2]), np.zeros(2))
    quiet.reset(np.array([0.1, 0.2]), np.zeros(2))
    noise = {s: [] for s in "abc"}
    for k in range(1500):
        tau = np.array([np.sin(0.01 * k), 1.0])
        for name, sim in zip("abc", (a, b, c), strict=True):
            sim.step(tau if name != "b" else -tau)
            m = sim.measure()
            assert isinstance(m, Measurement)
            np.testing.assert_array_equal(m.q, sim.true_state[:2])  # angles are noise-free
            noise[name].append(m.qd - sim.true_state[2:])
        quiet.step(tau)
    na, nb, nc = (np.array(noise[s]) for s in "abc")
    np.testing.assert_allclose(na, nb, rtol=0, atol=1e-12)  # same seed, different physics: same noise
    assert not np.allclose(na, nc, atol=1e-6)
    assert abs(na.std() - 2e-4) < 1.5e-5 and abs(na.mean()) < 1.5e-5
    np.testing.assert_array_equal(a.true_state, quiet.true_state)  # measuring never perturbs the physics
    np.testing.assert_array_equal(quiet.measure().qd, quiet.true_state[2:])


def test_instances_do_not_share_state_and_close_cleanly(urdf):
    x0 = np.array([0.5, -0.5, 0.2, 0.1])
    with _sim(urdf(2), friction=[0.5, 0.5], gravity=9.81) as ref:
        ref.reset(x0[:2], x0[2:])
        for _ in range(20):
            ref.step(np.array([1.0, 0.0]))
        expected = ref.true_state
    a = _sim(urdf(2), friction=[0.5, 0.5], gravity=9.81)
    b = _sim(urdf(2), friction=[0.0, 0.0], gravity=0.0)
    a.reset(x0[:2], x0[2:])
    b.reset(np.zeros(2), np.array([3.0, -3.0]))
    for _ in range(20):
        a.step(np.array([1.0, 0.0]))
        b.step(np.array([-5.0, 5.0]))
    np.testing.assert_array_equal(a.true_state, expected)
    a.close()
    a.close()  # idempotent
    with pytest.raises(Exception, match="closed"):
        a.step(np.zeros(2))


def test_free_floating_base_reacts_and_reset_restores_it(urdf):
    """Space case (§6.4): zero gravity, free base. A joint torque spins the base too; reset puts it back."""
    sim = _sim(urdf(2), friction=[0.0, 0.0], gravity=0.0, fixed_base=False)
    sim.reset(np.zeros(2), np.zeros(2))
    pose0 = p.getBasePositionAndOrientation(sim._body, physicsClientId=sim._client)
    for _ in range(20):
        sim.step(np.array([0.0, 2.0]))
    moved = p.getBasePositionAndOrientation(sim._body, physicsClientId=sim._client)
    assert np.abs(np.subtract(moved[1], pose0[1])).max() > 1e-4
    sim.reset(np.zeros(2), np.zeros(2))
    back = p.getBasePositionAndOrientation(sim._body, physicsClientId=sim._client)
    np.testing.assert_allclose(np.concatenate(back), np.concatenate(pose0), atol=1e-12)
    sim.step(np.zeros(2))
    np.testing.assert_allclose(sim.true_state, np.zeros(4), atol=1e-12)  # at rest, no torque: stays at rest


# ---------------------------------------------------------------- argument validation
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        (dict(dt=0.0), "sim.dt"),
        (dict(period=0.012), "sim.control_period"),
        (dict(noise=-1e-4), "sim.velocity_noise_std"),
        (dict(friction=[1.0, 1.0, 1.0]), "sim.viscous_friction"),
        (dict(friction=[1.0, -1.0]), "sim.viscous_friction"),
        (dict(joint_names=["j1", "nope"]), "sim.joint_names"),
        (dict(gravity=float("nan")), "sim.gravity"),
    ],
)
def test_bad_arguments_raise_config_error_naming_the_field(urdf, kwargs, field):
    kwargs = {"friction": [1.0, 1.0], **kwargs}
    with pytest.raises(ConfigError, match=field) as info:
        _sim(urdf(2), **kwargs)
    assert info.value.field == field


def test_missing_urdf_and_joint_selection(urdf, tmp_path):
    with pytest.raises(MissingInputError):
        _sim(tmp_path / "absent.urdf", friction=[1.0])
    sim = _sim(urdf(2), friction=[0.0], joint_names=["j2"])
    assert sim.nq == 1 and sim.joint_names == ("j2",)


# ---------------------------------------------------------------- the UR10e of §6.2 (when its URDF exists)
@pytest.mark.skipif(not UR10E.is_file(), reason=f"{UR10E} not written yet")
def test_ur10e_one_period_matches_pinocchio():
    fv, g = np.array([8.0, 6.0, 0.5, 0.005, 0.01, 0.0]), 9.81  # F_v of §6.2 [N m s/rad]
    sim = _sim(UR10E, friction=fv, gravity=g)
    model = pin.buildModelFromUrdf(str(UR10E))
    assert sim.nq == 6 and list(sim.joint_names) == [model.names[i] for i in range(1, model.njoints)]
    q0 = np.deg2rad([100, -150, -50, -70, -70, 90])  # Table 6.10
    rng = np.random.default_rng(0)
    states = [np.concatenate([q0 + rng.uniform(-0.3, 0.3, 6), rng.uniform(-1.0, 1.0, 6)]) for _ in range(3)]
    data = model.createData()
    model.gravity.linear[:] = [0.0, 0.0, -g]
    # Torques giving accelerations within qdd_max = 10 rad/s^2 (Table 6.10), via inverse dynamics plus friction.
    torques = [pin.rnea(model, data, x[:6], x[6:], rng.uniform(-10, 10, 6)) + fv * x[6:] for x in states]
    _check_against_pinocchio(sim, _pin_fd(UR10E, fv, g), states, torques)
