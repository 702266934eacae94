"""Our generated Riccati interior-point QP solver (back end "riccati"): its solution satisfies the KKT conditions of
the generic QP on random stage problems (hard and soft boxes, soft and hard path rows, infinite bounds, residual
costs with S != 0), equals HPIPM's, and its options, cache key and structural checks behave."""

from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest
import scipy.sparse as sp

from gpmpc.errors import ConfigError, SolverError
from gpmpc.ocp.problem import OCP
from gpmpc.ocp.qp import SOLVED, SOLVED_INACCURATE, make_qp_backend
from gpmpc.ocp.qp import riccati as ric
from gpmpc.ocp.rti import RTISolver
from gpmpc.stages.initial_state import initial_state

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
TOL = {"res_g_max": 1e-10, "res_b_max": 1e-10, "res_d_max": 1e-10, "res_m_max": 1e-10}


def random_ocp(seed: int, soft_x: bool, path: str) -> tuple[OCP, np.ndarray, np.ndarray]:
    """nx 4, nu 2, N 8: nonlinear dynamics, a least-squares residual coupling x and u (S != 0), random boxes with
    some infinite sides, path rows h = C x + D u + 0.1 sin(x_0) (path: none | hard | soft)."""
    rng = np.random.default_rng(seed)
    nx, nu, N = 4, 2, 8
    A = np.eye(nx) + 0.1 * rng.standard_normal((nx, nx))
    B = 0.3 * rng.standard_normal((nx, nu))
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    F = ca.Function("F", [x, u], [ca.mtimes(A, x) + ca.mtimes(B, u) + 0.05 * ca.sin(x)])
    res = ca.Function("r", [x, u], [ca.vertcat(x[0] + u[0] - 0.3 * u[1], x[2] * u[1])])
    M = rng.standard_normal((nx, nx))
    x_min, x_max = -1.0 - rng.random(nx), 1.0 + rng.random(nx)
    x_min[rng.random(nx) < 0.25] = -np.inf
    x_max[rng.random(nx) < 0.25] = np.inf
    kw = dict(
        N=N,
        nx=nx,
        nu=nu,
        F=F,
        Q=M @ M.T / nx + 0.1 * np.eye(nx),
        R=np.diag(0.1 + rng.random(nu)),
        P=2.0 * np.eye(nx),
        x_min=x_min,
        x_max=x_max,
        u_min=-0.5 - rng.random(nu),
        u_max=0.5 + rng.random(nu),
        residual=res,
        W=np.diag([3.0, 1.0]),
    )
    if soft_x:
        kw.update(slack_l1=np.full(nx, 50.0), slack_l2=np.full(nx, 5.0))
    if path != "none":
        C, D = rng.standard_normal((2, nx)), rng.standard_normal((2, nu))
        h = ca.Function("h", [x, u], [ca.mtimes(C, x) + ca.mtimes(D, u) + 0.1 * ca.sin(x[0])])
        kw.update(path_constraint=h, h_min=[-0.4, -np.inf], h_max=[0.4, 0.6])
        if path == "soft":
            kw.update(h_slack_l1=[40.0, 40.0], h_slack_l2=[4.0, 4.0])
    x0 = 0.6 * rng.uniform(-1, 1, nx)
    ref = np.tile(rng.choice([-1.0, 1.0], nx) * rng.uniform(2.0, 3.0, nx), (N + 1, 1))  # outside every finite box
    return OCP(**kw), x0, ref


def kkt_violation(d: dict, z: np.ndarray, y: np.ndarray) -> float:
    """Largest violation of the generic QP's KKT conditions (OSQP sign convention), scaled by the data."""
    P = d["P"] + sp.triu(d["P"], 1).T
    A, q, lo, hi = d["A"], d["q"], d["l"], d["u"]
    Az = A @ z
    scale = max(1.0, np.abs(q).max(), np.abs(y).max())
    stat = np.abs(P @ z + q + A.T @ y).max() / scale
    prim = max(np.max(lo - Az, initial=0.0), np.max(Az - hi, initial=0.0))
    gap_hi, gap_lo = np.minimum(hi - Az, 1e3), np.minimum(Az - lo, 1e3)  # an infinite side: y must vanish
    up = np.maximum(y, 0.0) * np.abs(gap_hi) / scale  # y > 0 only at an active upper bound (y * gap -> 0)
    dn = np.maximum(-y, 0.0) * np.abs(gap_lo) / scale
    return max(stat, prim, up.max(), dn.max())


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize(("soft_x", "path"), [(False, "none"), (True, "none"), (False, "hard"), (True, "soft")])
def test_solution_satisfies_the_kkt_conditions_and_equals_hpipm(seed, soft_x, path, captured):
    ocp, x0, ref = random_ocp(seed, soft_x, path)
    ours = RTISolver(ocp, {"backend": "riccati", "hpipm": TOL})
    hp = RTISolver(random_ocp(seed, soft_x, path)[0], {"backend": "hpipm", "hpipm": TOL})
    for s in (ours, hp):
        s.reset(x0)
    active = 0
    for step in range(3):  # RTI steps: the linearisation (A_k, B_k, S_k) changes, the warm start is the shifted plan
        ra = (ours.prepare(ref), ours.feedback(x0))[1]
        rb = (hp.prepare(ref), hp.feedback(x0))[1]
        if rb.status != SOLVED:  # a hard problem HPIPM calls infeasible: ours must not claim a solution either
            assert ra.status != SOLVED or kkt_violation(captured, ours._z, ours._y) < 1e-6
            continue
        assert ra.status in (SOLVED, SOLVED_INACCURATE), (step, ra.status, ours.last_qp.status_raw)
        assert kkt_violation(captured, ours._z, ours._y) < 1e-8
        np.testing.assert_allclose(ours._z, hp._z, atol=1e-6 * max(1.0, np.abs(hp._z).max()))
        np.testing.assert_allclose(ours._y, hp._y, atol=1e-5 * max(1.0, np.abs(hp._y).max()))
        active += int(np.sum(np.abs(ours._y[(ocp.N + 1) * ocp.nx :]) > 1e-6))
        x0 = ra.x_plan[1]
    if path == "none" and not soft_x:
        assert active > 0  # the draws do activate bounds


def test_dual_warm_start_restarts_and_matches_the_primal_one():
    """warm_start 2 (previous slacks and multipliers) gives the plans of warm_start 1; with warm_iter_max 1 every
    multiplier try that does not converge at once is repeated from the primal guess, its iteration counted."""
    plans = {}
    for name, opt in (
        ("w1", {"warm_start": 1}),
        ("w2", {"warm_start": 2}),
        ("w2cap", {"warm_start": 2, "warm_iter_max": 1}),
    ):
        ocp, x0, ref = random_ocp(3, True, "soft")
        s = RTISolver(ocp, {"backend": "riccati", "hpipm": {**TOL, "mode": "speed", **opt}})
        s.reset(x0)
        out = []
        for _ in range(5):
            r = (s.prepare(ref), s.feedback(x0))[1]
            assert not r.failed
            out.append((r.u_plan.copy(), r.qp_iter))
            x0 = r.x_plan[1]
        plans[name] = out
    for name in ("w2", "w2cap"):
        for (ua, _), (ub, _) in zip(plans["w1"], plans[name], strict=True):
            np.testing.assert_allclose(ub, ua, atol=1e-6)
    # a capped try stops after 1 iteration; more counted iterations on a step mean it was repeated from the primal guess
    assert max(i for _, i in plans["w2cap"][1:]) > 1


def test_bad_options_and_structure_name_the_field(tmp_path):
    layout = {"N": 2, "nx": 1, "nu": 1, "nh": 0, "soft_x": False, "soft_h": False}
    for opts, field in (
        ({"ric_alg": 1}, "hpipm.ric_alg"),
        ({"tau": 1.5}, "hpipm.tau"),
        ({"mu0": 0.0}, "hpipm.mu0"),
        ({"iter_max": 0}, "hpipm.iter_max"),
        ({"pivoting": 1}, "hpipm.pivoting"),
        ({"mode": "speed_abs", "warm_start": 2}, "hpipm.warm_start"),
    ):
        with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
            make_qp_backend("riccati", {**layout, "hpipm": opts})
    with pytest.raises(ConfigError, match="layout"):
        make_qp_backend("riccati", {})
    s = RTISolver(random_ocp(0, False, "none")[0], {"backend": "riccati", "cache_dir": str(tmp_path)})
    s.reset(np.zeros(4))
    s.prepare(np.zeros((9, 4)))
    s._l[0], s._u[0] = -1.0, 1.0  # initial-state rows that do not fix x_0
    with pytest.raises(SolverError, match="initial-state"):
        s.qp.update(l=s._l, u=s._u)
        s.qp.solve()


def test_library_is_cached_per_shape_and_target(tmp_path, monkeypatch):
    build = {"cache_dir": str(tmp_path), "compiler": "gcc", "flags": ["-O2"]}
    _, t_first = ric._load(build, (3, 2, 1, 0, 0, 0), ["-O2"])
    _, t_again = ric._load(build, (3, 2, 1, 0, 0, 0), ["-O2"])
    assert t_first > 0.0 and t_again == 0.0  # built once, then loaded from the verified cache
    ric._load(build, (4, 2, 1, 0, 0, 0), ["-O2"])
    assert len(list(tmp_path.glob("riccati_ipm_*.so"))) == 2  # one library per OCP shape
    monkeypatch.setattr(ric, "native_target", lambda compiler, flags: "another CPU")
    _, t_other = ric._load(build, (3, 2, 1, 0, 0, 0), ["-O2", "-march=native"])
    assert t_other > 0.0  # -march=native on another CPU: another key, never the build for this one


def test_a_warm_start_whose_residuals_still_fall_is_not_abandoned():
    """The UR10e NMPC with its thesis settings (QP tolerance 1e-5, warm_start 2): a warm-started solve reaches tiny
    complementarity while the equality/stationarity residuals are still above tolerance but falling fast. That is
    progress, not a stall; counted as a stall, the try was abandoned and repeated from the primal guess (2 + 4
    iterations on 22 % of the steps of the full ur10e_joint run, from step 3 of this one)."""
    from gpmpc.closed_loop import run_closed_loop
    from gpmpc.stages import common
    from gpmpc.stages.rollout import build_controller
    from tests.conftest import compose_cfg

    cfg = compose_cfg(
        ["experiment=ur10e_joint", "controller=nmpc", "experiment.duration=0.3", "controller.mpc.codegen.enabled=false"]
    )
    robot = common.build_robot(cfg)
    ctrl, _ = build_controller(cfg, robot)
    steps = common.n_steps(cfg)
    q0, qd0 = initial_state(cfg, robot.limits.nq)
    iterations = []

    class Counting:
        def __getattr__(self, name):
            return getattr(ctrl, name)

        def feedback(self, x0):
            out = ctrl.feedback(x0)
            iterations.append(ctrl.solver.profile.qp_iterations)
            return out

    run_closed_loop(
        sim=common.build_simulator(cfg, robot),
        controller=Counting(),
        prior_inverse_dynamics=robot.prior_model.inverse_dynamics,
        reference=common.controller_reference(cfg, robot, ctrl, steps + common.horizon(cfg)),
        q0=q0,
        qd0=qd0,
        steps=steps,
        writer=None,
    )
    assert len(iterations) == steps == 30
    assert max(iterations) <= 3, iterations
