"""HPIPM back ends (its C API, "hpipm", and CasADi's conic interface, "hpipm_casadi"): same QP solution and
multipliers as OSQP, same SQP/closed-loop plans, structure checks and failure handling."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import scipy.sparse as sp

from gpmpc.control.linear_mpc import LinearMPC
from gpmpc.errors import ConfigError, SolverError
from gpmpc.ocp.qp import SOLVED, make_qp_backend
from gpmpc.ocp.qp.hpipm_ import hpipm_settings
from gpmpc.ocp.rti import RTISolver
from gpmpc.robots.limits import JointLimits
from tests.ocp.test_rti import REF, TIGHT, X0, casadi_margins, make_ocp

HP = {
    "backend": "hpipm",
    "inf": 1e4,
    "hpipm": {"res_g_max": 1e-10, "res_b_max": 1e-10, "res_d_max": 1e-10, "res_m_max": 1e-10},
}
NO_GCC = shutil.which("gcc") is None  # without a compiler "hpipm" falls back to "hpipm_casadi"
BACKENDS = [pytest.param("hpipm", marks=pytest.mark.skipif(NO_GCC, reason="no C compiler")), "hpipm_casadi"]
# with our generated Riccati interior-point solver (gpmpc.ocp.qp.riccati): the same QP interface and options
ALL = [*BACKENDS, pytest.param("riccati", marks=pytest.mark.skipif(NO_GCC, reason="no C compiler"))]
_KIND = {"hpipm": ("hpipm", "native"), "hpipm_casadi": ("hpipm", "hpipm_"), "riccati": ("riccati", "riccati")}


@pytest.mark.parametrize("backend", ALL)
@pytest.mark.parametrize("margins", [False, True])
def test_one_qp_matches_osqp(margins, backend):
    hook = casadi_margins() if margins else None
    a, b = RTISolver(make_ocp(hook), TIGHT), RTISolver(make_ocp(hook), {**HP, "backend": backend})
    assert (b.qp.name, type(b.qp).__module__.rsplit(".", 1)[1].replace("hpipm_native", "native")) == _KIND[backend]
    for s in (a, b):
        s.reset(X0)
        s.prepare(REF)
        r = s.feedback(X0)
        assert r.status == SOLVED and not r.failed
    np.testing.assert_allclose(b.solution[0], a.solution[0], atol=1e-7)
    np.testing.assert_allclose(b.solution[1], a.solution[1], atol=1e-7)
    # multipliers in the OSQP sign convention (input bound active at u_0 = 1.5)
    np.testing.assert_allclose(b._y, a._y, atol=1e-5 * max(1.0, np.abs(a._y).max()))
    assert np.abs(a._y).max() > 1.0


@pytest.mark.parametrize("backend", ALL)
def test_sqp_matches_osqp_and_ipopt(backend):
    a, b = RTISolver(make_ocp(), TIGHT), RTISolver(make_ocp(), {**HP, "backend": backend})
    outs = []
    for s in (a, b):
        s.reset(X0)
        outs.append(s.solve_sqp(X0, REF, max_iter=50, tol=1e-9))
    assert all(o.converged for o in outs)
    np.testing.assert_allclose(b.solution[1], a.solution[1], atol=1e-7)
    ip = b.solve_ipopt(X0, REF)
    np.testing.assert_allclose(b.solution[1], ip.u_plan, atol=1e-6)


def test_linear_mpc_closed_loop_plans_agree():
    lim = JointLimits.symmetric([2.0, 2.0], [1.0, 1.0], [5.0, 5.0])
    kw = dict(limits=lim, ts=0.01, horizon=12, q_weight=[100.0, 100.0], qd_weight=[10.0, 10.0], r_weight=[1.0, 1.0])
    osqp = LinearMPC(**kw, qp={"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 50000})
    hpipm = LinearMPC(**kw, qp_solver="hpipm", hpipm={"inf": 1e4})
    assert hpipm.solver.qp.name == "hpipm" and osqp.solver.qp.name == "osqp"
    x = np.array([0.3, -0.2, 0.0, 0.0])
    ref = np.zeros((13, 4))
    ref[:, 0] = 1.0
    for c in (osqp, hpipm):
        c.reset(x)
    xa = xb = x
    for _ in range(15):
        ra = (osqp.prepare(ref), osqp.feedback(xa))[1]
        rb = (hpipm.prepare(ref), hpipm.feedback(xb))[1]
        assert not ra.failed and not rb.failed
        np.testing.assert_allclose(rb.u_plan, ra.u_plan, atol=1e-6)
        xa, xb = osqp.A @ xa + osqp.B @ ra.u, hpipm.A @ xb + hpipm.B @ rb.u
    assert abs(xa[0] - 0.3) > 0.05  # the run moved towards the reference


def test_bad_knobs_and_structure():
    with pytest.raises(ConfigError, match="qp_solver"):
        LinearMPC(
            limits=JointLimits.symmetric([1.0], [1.0], [1.0]),
            ts=0.01,
            horizon=3,
            q_weight=[1.0],
            qd_weight=[1.0],
            r_weight=[1.0],
            qp_solver="qpoases",
        )
    with pytest.raises(ConfigError, match="eps_abs"):
        hpipm_settings({"eps_abs": 1e-3})
    with pytest.raises(ConfigError, match="structure"):
        make_qp_backend("hpipm_casadi", {})
    with pytest.raises(ConfigError, match="layout"):
        make_qp_backend("hpipm", {})
    layout = {"N": 1, "nx": 1, "nu": 1, "nh": 0, "soft_x": False, "soft_h": False}
    with pytest.raises(ConfigError, match="hpipm.mode"):
        make_qp_backend("hpipm", {**layout, "hpipm": {"mode": "fastest"}})
    with pytest.raises(ConfigError, match="hpipm.eps_abs"):
        make_qp_backend("hpipm", {**layout, "hpipm": {"eps_abs": 1e-3}})
    for bad in (-1.0, 0.0, float("inf"), "big"):  # every back end refuses a bad inf, also those that do not use it
        with pytest.raises(ConfigError, match="hpipm.inf"):
            make_qp_backend("hpipm", {**layout, "inf": bad})
        with pytest.raises(ConfigError, match="hpipm.inf"):
            hpipm_settings({"inf": bad})
    with pytest.raises(SolverError, match="layout"):  # a QP not of RTISolver's layout
        make_qp_backend("hpipm", layout).setup(
            sp.csc_matrix(np.eye(2)), np.zeros(2), sp.csc_matrix(np.eye(2)), -np.ones(2), np.ones(2)
        )
    # a row coupling stages that is not a dynamics row is rejected with a typed error
    be = make_qp_backend("hpipm_casadi", {"N": 1, "nx": 1, "nu": 1})
    P = sp.csc_matrix(np.eye(3))
    A = sp.csc_matrix(np.array([[1.0, 0, 0], [-1.0, 1.0, -1.0], [0.0, 1.0, 1.0]]))
    with pytest.raises(SolverError, match="dynamics row"):
        be.setup(P, np.zeros(3), A, -np.ones(3), np.ones(3))


@pytest.mark.parametrize("backend", ALL)
def test_infeasible_qp_falls_back(backend):
    s = RTISolver(make_ocp(x_min=[-np.inf, -0.1], x_max=[np.inf, 0.1]), {**HP, "backend": backend})
    x0 = np.array([0.0, 0.8])  # |omega_1| <= 0.1 is unreachable with |u| <= 1.5 in one step
    s.reset(x0)
    s.prepare(REF)
    zb = s.linearisation_point
    r = s.feedback(x0)
    assert r.failed and r.status != SOLVED
    np.testing.assert_array_equal(r.x_plan, zb[0])


@pytest.mark.parametrize("backend", ALL)
@pytest.mark.parametrize(
    ("mode", "warm", "atol"),
    [
        ("speed", 1, 1e-6),
        ("speed_abs", 1, 1e-4),  # speed_abs: looser
        ("speed", 2, 1e-6),
    ],
)
def test_warm_start_matches_the_default(mode, warm, atol, backend, caplog):
    """HPIPM warm_start 1 (primal guess mapped into its layout) and 2 (with the previous multipliers): same RTI
    iterates, fewer iterations."""
    from tests.ocp.test_residual import W, residual

    fast = {"backend": backend, "inf": 1e4, "hpipm": {"mode": mode, "warm_start": warm}}
    a = RTISolver(make_ocp(residual=residual(), W=W), {"backend": backend, "inf": 1e4})
    b = RTISolver(make_ocp(residual=residual(), W=W), fast)
    xa = xb = X0
    for s in (a, b):
        s.reset(X0)
    iters = []
    for _ in range(10):
        ra = (a.prepare(REF), a.feedback(xa))[1]
        rb = (b.prepare(REF), b.feedback(xb))[1]
        assert not ra.failed and not rb.failed
        np.testing.assert_allclose(rb.u_plan, ra.u_plan, atol=atol)
        iters.append((ra.qp_iter, rb.qp_iter))
        xa, xb = ra.x_plan[1], rb.x_plan[1]
    if warm == 1:  # the primal guess saves iterations (warm_start 2 pays off on the GP-MPCs: gpmpc bench solver)
        assert sum(i[1] for i in iters) < sum(i[0] for i in iters)
    if warm == 2 and backend == "hpipm_casadi":  # no multiplier guess through CasADi: primal warm start
        assert b.qp.settings["hpipm"]["warm_start"] == 1 and "warm_start 2" in caplog.text


@pytest.mark.skipif(NO_GCC, reason="no C compiler")
def test_dual_warm_start_restarts_when_its_try_fails():
    """warm_start 2 with warm_iter_max 1: (almost) every multiplier-guess try stops unconverged and the solve is
    repeated from the primal guess alone -- same plans as warm_start 1, iterations of both tries counted."""
    from tests.ocp.test_residual import W, residual

    opts = {"mode": "speed", "warm_start": 1}
    a = RTISolver(make_ocp(residual=residual(), W=W), {"backend": "hpipm", "inf": 1e4, "hpipm": opts})
    b = RTISolver(
        make_ocp(residual=residual(), W=W),
        {"backend": "hpipm", "inf": 1e4, "hpipm": {**opts, "warm_start": 2, "warm_iter_max": 1}},
    )
    xa = xb = X0
    for s in (a, b):
        s.reset(X0)
    extra = 0
    for _ in range(6):
        ra = (a.prepare(REF), a.feedback(xa))[1]
        rb = (b.prepare(REF), b.feedback(xb))[1]
        assert not ra.failed and not rb.failed
        np.testing.assert_allclose(rb.u_plan, ra.u_plan, atol=1e-6)
        extra += rb.qp_iter - ra.qp_iter
        xa, xb = ra.x_plan[1], rb.x_plan[1]
    assert extra >= 4  # the failed one-iteration tries of steps 1..5 are counted


@pytest.mark.skipif(NO_GCC, reason="no C compiler")
def test_dual_warm_start_recovers_after_a_failed_solve():
    """warm_start 2 after a failed (infeasible) QP starts without the failed multipliers: the next feasible QP is
    solved as with warm_start 1."""
    ocp_kw = dict(x_min=[-np.inf, -0.1], x_max=[np.inf, 0.1])
    plans = []
    for warm in (1, 2):
        s = RTISolver(make_ocp(**ocp_kw), {**HP, "hpipm": {**HP["hpipm"], "mode": "speed", "warm_start": warm}})
        bad, good = np.array([0.0, 0.8]), np.array([0.1, 0.05])
        s.reset(bad)
        s.prepare(REF)
        assert s.feedback(bad).failed
        s.reset(good)
        s.prepare(REF)
        r = s.feedback(good)
        assert not r.failed
        plans.append(r.u_plan)
    np.testing.assert_allclose(plans[1], plans[0], atol=1e-7)


@pytest.mark.parametrize("backend", ALL)
def test_dual_warm_start_with_speed_abs_is_refused(backend):
    """speed_abs checks no residuals: with the previous multipliers it would return the guess unchanged."""
    with pytest.raises(ConfigError, match="hpipm.warm_start"):
        RTISolver(make_ocp(), {"backend": backend, "hpipm": {"mode": "speed_abs", "warm_start": 2}})


@pytest.mark.skipif(NO_GCC, reason="no C compiler")
def test_native_layer_is_cached_and_falls_back_without_compiler(tmp_path, caplog):
    from gpmpc.ocp.qp.hpipm_native import load_shim

    build = {"cache_dir": str(tmp_path), "compiler": "gcc", "flags": ["-O2"]}
    _, first = load_shim(build)
    _, second = load_shim(build)
    assert first > 0.0 and second == 0.0 and len(list(tmp_path.glob("hpipm_shim_*.so"))) == 1
    codegen = {"enabled": False, "compiler": "clang-999", "cache_dir": str(tmp_path / "empty")}
    with caplog.at_level("WARNING"):
        s = RTISolver(make_ocp(), HP, codegen=codegen)
    assert type(s.qp).__module__.endswith("hpipm_") and "hpipm_casadi" in caplog.text
    s.reset(X0)
    s.prepare(REF)
    assert s.feedback(X0).status == SOLVED
    caplog.clear()
    with caplog.at_level("WARNING"):  # the riccati solver too, its own options dropped for HPIPM's
        s = RTISolver(make_ocp(), {**HP, "backend": "riccati", "hpipm": {"tau": 0.99}}, codegen=codegen)
    assert type(s.qp).__module__.endswith("hpipm_") and "riccati" in caplog.text
    s.reset(X0)
    s.prepare(REF)
    assert s.feedback(X0).status == SOLVED
