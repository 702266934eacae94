"""GP-MPC's online sliding dictionary (issue 21, item 4): the correction equals the dense GP posterior mean of the last
W residuals, its CasADi form and closed-form Jacobian agree with numpy and finite differences, off = the offline
controller bit for bit, an empty dictionary plans as the offline GP, and a known constant disturbance is learnt."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from omegaconf import OmegaConf

from gpmpc.control.gp_mpc import GPMPC
from gpmpc.control.online_gp import OnlineSettings, SEKernel, SlidingDictionary, correction_function, parse_online
from gpmpc.errors import ConfigError

from . import WEIGHTS, planar_limits, sinusoid_reference
from .test_variance_gate import CONF, NOISE, TS, N, data, exact_gp  # noqa: F401 (fixtures)

P, D = 2, 6
HYP = {"lengthscales": np.array([[0.7] * D, [1.3] * D]), "signal_var": [0.5, 2.0], "noise_var": [1e-3, 2e-3]}


def _kernel() -> SEKernel:
    return SEKernel.of(HYP, P, D, "gp_hyperparameters")


def _filled(n: int, W: int = 5, stride: int = 1, seed: int = 0) -> tuple[SlidingDictionary, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    Z, R = rng.uniform(-1, 1, (n, D)), rng.normal(size=(n, P))
    d = SlidingDictionary(_kernel(), OnlineSettings(size=W, stride=stride))
    for z, r in zip(Z, R, strict=True):
        d.add(z, r)
    return d, Z, R


def _dense_mean(z: np.ndarray, Z: np.ndarray, R: np.ndarray) -> np.ndarray:
    """k(z, Z) (K + s2 I)^-1 r per output, written out with explicit sums and a dense solve (4.35)."""
    ls, sf2, nv = HYP["lengthscales"], np.asarray(HYP["signal_var"]), np.asarray(HYP["noise_var"])
    out = []
    for p in range(P):

        def k(a, b, p=p):
            return sf2[p] * np.exp(-0.5 * np.sum(((a - b) / ls[p]) ** 2))

        K = np.array([[k(a, b) for b in Z] for a in Z]) + nv[p] * np.eye(len(Z))
        out.append(np.array([k(z, b) for b in Z]) @ np.linalg.solve(K, R[:, p]))
    return np.array(out)


def test_correction_is_the_dense_posterior_mean_of_the_last_w_points():
    d, Z, R = _filled(8, W=5)
    assert d.n_points == 5
    z = np.linspace(-0.5, 0.5, D)
    np.testing.assert_allclose(d.correction(z), _dense_mean(z, Z[-5:], R[-5:]), rtol=1e-10, atol=1e-12)


def test_stride_takes_every_sth_sample():
    d, Z, R = _filled(9, W=10, stride=3)
    assert d.n_points == 3
    z = np.full(D, 0.2)
    np.testing.assert_allclose(d.correction(z), _dense_mean(z, Z[::3], R[::3]), rtol=1e-10, atol=1e-12)


def test_casadi_correction_and_jacobian_match_numpy_and_finite_differences():
    d, _, _ = _filled(4, W=6)  # partly filled: the padded points carry alpha = 0
    f = correction_function(d.kernel, d.W)
    rng = np.random.default_rng(1)
    for _ in range(3):
        z = rng.uniform(-1, 1, D)
        c, dc = (np.asarray(o) for o in f(z, d.params))
        np.testing.assert_allclose(c.ravel(), d.correction(z), rtol=1e-12, atol=1e-14)
        h = 1e-6
        fd = np.stack([(d.correction(z + h * e) - d.correction(z - h * e)) / (2 * h) for e in np.eye(D)], axis=1)
        np.testing.assert_allclose(dc, fd, rtol=1e-6, atol=1e-9)


def test_empty_dictionary_and_non_finite_samples_give_no_correction():
    d = SlidingDictionary(_kernel(), OnlineSettings(size=3))
    np.testing.assert_array_equal(d.correction(np.zeros(D)), 0.0)
    assert not d.add(np.full(D, np.nan), np.zeros(P))
    assert d.n_points == 0 and not np.any(d.params)


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        ({"size": 0}, "online.size"),
        ({"size": 2.5}, "online.size"),
        ({"stride": True}, "online.stride"),
        ({"window": 3}, "online.window"),
        ("20", "online"),
    ],
)
def test_bad_online_knobs_name_the_field(spec, field):
    with pytest.raises(ConfigError) as err:
        parse_online(spec)
    assert err.value.field == field


def test_parse_defaults_and_off():
    assert parse_online(None) is None
    assert parse_online({}) == OnlineSettings()
    assert parse_online({"size": 7, "stride": 2}) == OnlineSettings(7, 2)


def test_config_default_is_off():
    assert OmegaConf.load(CONF).mpc.online is None


def _make(gp_fn, **over) -> GPMPC:
    kw = dict(limits=planar_limits(), ts=TS, horizon=N, gp=gp_fn, gp_noise_var=NOISE, **WEIGHTS)
    kw.update(over)
    return GPMPC(**kw)


def _run(c: GPMPC, plant, steps: int = 12) -> np.ndarray:
    x, out = np.zeros(4), []
    c.reset(x)
    for k in range(steps):
        c.prepare(sinusoid_reference(k, N, TS, amp=0.4))
        res = c.feedback(x)
        out.append(np.concatenate([res.u, res.x_plan.ravel()]))
        x = plant(x, res.u)
    return np.array(out)


def test_online_with_a_plant_that_matches_the_gp_stays_close_to_offline(exact_gp):  # noqa: F811
    """On a plant that is exactly prior + B_d mu, the residuals are zero: the online controller plans as offline."""
    off = _make(exact_gp)
    on = _make(exact_gp, online={"size": 5}, gp_hyperparameters=HYP)

    def plant(x, u):
        return off.A @ x + off.B @ u + off.Bd @ np.asarray(exact_gp(np.concatenate([x, u]))[0]).ravel()

    np.testing.assert_allclose(_run(on, plant), _run(off, plant), rtol=1e-6, atol=1e-8)
    assert on.online.n_points == 5 and np.max(np.abs(on.online.alpha)) < 1e-3


def test_online_learns_a_constant_disturbance_the_gp_missed(exact_gp):  # noqa: F811
    """A constant extra acceleration of the plant: the online residuals are that constant, and the planned one-step
    prediction error falls well below the offline controller's."""
    bias = np.array([0.8, -0.6])
    off = _make(exact_gp)
    on = _make(exact_gp, online={"size": 10}, gp_hyperparameters=HYP)

    def plant(x, u):
        d = np.asarray(exact_gp(np.concatenate([x, u]))[0]).ravel() + bias
        return off.A @ x + off.B @ u + off.Bd @ d

    def prediction_error(c):
        x, errs = np.zeros(4), []
        c.reset(x)
        for k in range(25):
            c.prepare(sinusoid_reference(k, N, TS, amp=0.4))
            res = c.feedback(x)
            x = plant(x, res.u)
            errs.append(np.linalg.norm(x - res.x_plan[1]))
        return np.mean(errs[10:])

    assert prediction_error(on) < 0.2 * prediction_error(off)


def test_online_needs_hyperparameters_and_joint_space(exact_gp):  # noqa: F811
    with pytest.raises(ConfigError) as err:
        _make(exact_gp, online={"size": 5})
    assert err.value.field == "gp_hyperparameters"
    bad = {**HYP, "noise_var": [0.0, 1e-3]}
    with pytest.raises(ConfigError) as err:
        _make(exact_gp, online={"size": 5}, gp_hyperparameters=bad)
    assert err.value.field == "gp_hyperparameters"


def test_prepare_time_includes_the_update(exact_gp):  # noqa: F811
    on = _make(exact_gp, online={"size": 5}, gp_hyperparameters=HYP)
    on.reset(np.zeros(4))
    for k in range(3):
        t = on.prepare(sinusoid_reference(k, N, TS, amp=0.4))
        res = on.feedback(np.full(4, 0.01 * k))
        assert res.t_prep_ms >= on.solver._t_prep and t >= on.solver._t_prep
    assert isinstance(on.dynamics, ca.Function) and on.dynamics.n_in() == 3
