"""The riccati back end's block split (``hpipm.split``; gpmpc/ocp/qp/riccati_blocks.py, riccati_blocks.c,
riccati_split.py, riccati_split.c) on a feedback-linearised arm with its bounds active: the blocks found from the QP
data; "blocks": one Riccati recursion per block, equal to the full recursion, and the full recursion when later stage
matrices couple two blocks; "qps" (fixed matrices): one QP per block, solving the whole QP."""

from __future__ import annotations

import platform
import shutil

import casadi as ca
import numpy as np
import pytest
import scipy.sparse as sp

from gpmpc.control.linear_mpc import LinearMPC
from gpmpc.errors import ConfigError, SolverError
from gpmpc.ocp.problem import OCP
from gpmpc.ocp.qp import SOLVED, make_qp_backend
from gpmpc.ocp.qp.riccati_blocks import StageBlocks, single_block, stage_blocks
from gpmpc.ocp.rti import RTISolver
from gpmpc.robots.limits import JointLimits
from tests.ocp.test_riccati import kkt_violation

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
TOL = {"res_g_max": 1e-10, "res_b_max": 1e-10, "res_d_max": 1e-10, "res_m_max": 1e-10}
NQ, N = 3, 12


def arm(split: str, jerk: bool = True, flags: tuple[str, ...] = ("-O3", "-march=native")) -> LinearMPC:
    """Linear MPC of a 3-joint feedback-linearised arm with soft state bounds and tight acceleration limits."""
    return LinearMPC(
        limits=JointLimits.symmetric([1.0, 1.2, 1.5], [0.8, 1.0, 1.2], [2.0, 3.0, 2.5]),
        ts=0.02,
        horizon=N,
        q_weight=[1e3, 5e2, 2e3],
        qd_weight=[10.0, 20.0, 5.0],
        r_weight=[0.1, 0.2, 0.05],
        qp_solver="riccati",
        hpipm={"hpipm": {**TOL, "split": split, "flags": list(flags)}},
        soft_state={"l1": 1e3, "l2": 1e4},
        jerk_weight=[5e-4, 1e-3, 2e-4] if jerk else None,
        unconstrained_first=False,
        cost_convention="acados",
    )


def reference(t: float) -> np.ndarray:
    """(N + 1, 2 NQ) joint reference [q, qd] reaching past the angle and velocity limits."""
    ts = 0.02 * np.arange(N + 1)[:, None] + t
    w = np.array([2.0, 3.0, 2.5])
    return np.hstack([1.4 * np.sin(w * ts), 1.4 * w * np.cos(w * ts)])


@pytest.mark.parametrize("jerk", [True, False])
def test_a_feedback_linearised_arm_splits_into_one_block_per_joint(jerk):
    c = arm(split="blocks", jerk=jerk)
    blocks = c.solver.qp.blocks
    per_joint = [(j, NQ + j, 2 * NQ + j) if jerk else (j, NQ + j) for j in range(NQ)]
    assert blocks.x == tuple(per_joint)
    assert blocks.u == tuple((j,) for j in range(NQ))
    assert arm(split="none", jerk=jerk).solver.qp.blocks.count == 1
    assert arm(split="qps", jerk=jerk).solver.qp.split_mode == "qps"  # linear MPC: fixed QP matrices


X86 = platform.machine().lower() in ("x86_64", "amd64")


def closed_loop(c: LinearMPC, steps: int = 60) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plans, reported IPM iterations and split_active of ``steps`` RTI steps, the prediction model as the plant."""
    x = np.zeros(2 * NQ)
    c.reset(x)
    plan, iters, used = [], [], []
    for k in range(steps):
        c.prepare(reference(0.02 * k))
        res = c.feedback(x)
        assert not res.failed
        plan.append(res.u_plan.copy())
        iters.append(c.solver.last_qp.iterations)
        used.append(c.solver.qp.split_active)
        x = c.A @ x + c.B @ res.u
    return np.array(plan), np.array(iters), np.array(used)


@pytest.mark.parametrize(
    "fma", [pytest.param(False, marks=pytest.mark.skipif(not X86, reason="-mno-fma is an x86 flag")), True]
)
def test_the_block_recursion_equals_the_full_one(fma):
    """One QP, one Riccati recursion per block (split_mode "recursion", the mode of QPs whose matrices may change):
    the same products in the same order as the full recursion, less its exact zeros. Without fused multiply-adds
    (whose placement the compiler picks per loop) the closed loops are bit-identical, with them equal to rounding;
    the same iteration counts either way."""
    flags = ("-O3", "-march=native") if fma else ("-O3", "-march=native", "-mno-fma")
    split, full = arm("blocks", flags=flags), arm("none", flags=flags)
    assert (split.solver.qp.split_mode, full.solver.qp.split_mode) == ("recursion", "none")
    (pa, ia, ua), (pb, ib, ub) = closed_loop(split), closed_loop(full)
    assert ua.all() and not ub.any()
    np.testing.assert_array_equal(ia, ib)
    if fma:
        np.testing.assert_allclose(pa, pb, rtol=0.0, atol=1e-6 * np.abs(pb).max())
    else:
        np.testing.assert_array_equal(pa, pb)


def active_set_reference(d: dict, cache: dict) -> np.ndarray:
    """The generic QP of ``captured`` solved by qpOASES (an active-set method: exact up to rounding) through CasADi;
    ``cache`` keeps the solver between calls (the sparsity is the same)."""
    H = sp.csc_matrix(d["P"] + sp.triu(d["P"], 1).T)
    A = sp.csc_matrix(d["A"])
    dm = lambda M: ca.DM(ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist()), M.data)  # noqa: E731
    if "S" not in cache:
        opts = {"printLevel": "none", "sparse": True}
        cache["S"] = ca.conic("S", "qpoases", {"h": dm(H).sparsity(), "a": dm(A).sparsity()}, opts)
    r = cache["S"](h=dm(H), g=d["q"], a=dm(A), lba=d["l"], uba=d["u"])
    return np.asarray(r["x"]).ravel()


def qp_value(d: dict, z: np.ndarray) -> float:
    """0.5 z' P z + q' z of the generic QP ``d`` (P: its upper triangle)."""
    P = d["P"] + sp.triu(d["P"], 1).T
    return float(0.5 * z @ (P @ z) + d["q"] @ z)


def test_separate_block_qps_solve_the_whole_qp(captured):
    """Fixed stage matrices (linear MPC): one QP per block, each with its own iterations. Every solution meets the whole
    QP's KKT conditions, is feasible and within 1e-8 (relative) of the optimal value qpOASES finds for the whole QP.
    These soft-constrained QPs are flat along some directions (objective 1e-9 above the optimum 1e-4 away from
    qpOASES' minimiser), so values, not minimisers, are compared; the unsplit solver is no closer (measured: on step 29
    its plan is 4.4e-5 from qpOASES', the split one's 1.4e-8)."""
    c = arm("qps")
    assert c.solver.qp.split_mode == "qps"
    x = np.zeros(2 * NQ)
    c.reset(x)
    worst, active, cache = 0.0, 0, {}
    for k in range(40):
        c.prepare(reference(0.02 * k))
        res = c.feedback(x)
        assert not res.failed and c.solver.last_qp.status == SOLVED
        z, d = c.solver._z, captured
        worst = max(worst, kkt_violation(d, z, c.solver._y))
        Az = d["A"] @ z
        assert max(np.max(d["l"] - Az), np.max(Az - d["u"])) <= 1e-9 * max(1.0, np.abs(z).max())
        best = qp_value(d, active_set_reference(d, cache))
        assert qp_value(d, z) - best <= 1e-8 * max(1.0, abs(best))
        active += bool(np.any(np.abs(res.u_plan[0]) > 0.999 * np.array([2.0, 3.0, 2.5])))
        x = c.A @ x + c.B @ res.u
    assert worst < 1e-7  # the unsplit solver: 2.4e-8 on these QPs (their complementarity, scaled by the data)
    assert active > 10  # the acceleration bounds bite


def test_separate_block_qps_refuse_matrices_that_couple_the_blocks():
    c = arm("qps", jerk=False)
    c.reset(np.zeros(2 * NQ))
    c.prepare(reference(0.0))
    c.feedback(np.zeros(2 * NQ))
    s = c.solver
    Ax = s._Ax.copy()
    Ax[s._pos_jac[1]] = 0.5  # A_0[1, 0]: joint 1's angle driven by joint 0's
    s.qp.update(Ax=Ax)
    with pytest.raises(SolverError, match="couple"):
        s.qp.solve()


def drifting_ocp() -> OCP:
    """Two decoupled double integrators at the origin whose dynamics couple away from it (x0 * x1 terms)."""
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    dt = 0.05
    F = ca.Function(
        "F",
        [x, u],
        [ca.vertcat(x[0] + dt * x[2], x[1] + dt * x[3], x[2] + dt * (u[0] + 2.0 * x[0] * x[1]), x[3] + dt * u[1])],
    )
    return OCP(
        N=10,
        nx=4,
        nu=2,
        F=F,
        Q=np.diag([10.0, 10.0, 1.0, 1.0]),
        R=0.1 * np.eye(2),
        P=np.diag([20.0, 20.0, 2.0, 2.0]),
        x_min=np.full(4, -2.0),
        x_max=np.full(4, 2.0),
        u_min=np.full(2, -1.0),
        u_max=np.full(2, 1.0),
    )


def test_a_qp_that_couples_the_blocks_later_takes_the_full_recursion():
    ref = np.tile([1.5, -1.2, 0.0, 0.0], (11, 1))
    x0 = np.array([0.3, 0.4, 0.0, 0.0])
    out = []
    for split in ("qps", "none"):
        s = RTISolver(drifting_ocp(), {"backend": "riccati", "hpipm": {**TOL, "split": split}})
        assert s.qp.blocks.count == (2 if split == "qps" else 1)  # found at the origin linearisation
        assert s.qp.split_mode == ("recursion" if split == "qps" else "none")  # its matrices change: one QP
        s.reset(x0)
        s.prepare(ref)
        r = s.feedback(x0)
        assert r.status == SOLVED and not s.qp.split_active  # x0 * x1 != 0: the blocks are coupled
        out.append(s._z.copy())
    np.testing.assert_array_equal(out[0], out[1])  # the same code path: the same numbers


def uneven_ocp() -> OCP:
    """A double integrator (2 states, 1 input) beside a single integrator (1 state, 1 input): blocks of two sizes,
    affine (fixed QP matrices), soft state bounds, a reference beyond them."""
    x, u = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    dt = 0.1
    F = ca.Function("F", [x, u], [ca.vertcat(x[0] + dt * x[1], x[1] + dt * u[0], x[2] + dt * u[1])])
    return OCP(
        N=8,
        nx=3,
        nu=2,
        F=F,
        affine=True,
        Q=np.diag([10.0, 1.0, 5.0]),
        R=np.diag([0.1, 0.2]),
        P=np.diag([20.0, 2.0, 10.0]),
        x_min=np.array([-1.0, -0.5, -0.8]),
        x_max=np.array([1.0, 0.5, 0.8]),
        u_min=np.full(2, -0.7),
        u_max=np.full(2, 0.7),
        slack_l1=np.full(3, 50.0),
        slack_l2=np.full(3, 5.0),
    )


@pytest.mark.parametrize("split", ["qps", "blocks"])
def test_blocks_of_different_sizes_solve_the_qp_as_hpipm_does(split):
    ref = np.tile([2.0, 0.0, -1.5], (9, 1))
    ours = RTISolver(uneven_ocp(), {"backend": "riccati", "hpipm": {**TOL, "split": split}})
    hp = RTISolver(uneven_ocp(), {"backend": "hpipm", "hpipm": TOL})
    assert ours.qp.blocks.x == ((0, 1), (2,)) and ours.qp.blocks.u == ((0,), (1,))
    assert ours.qp.split_mode == ("qps" if split == "qps" else "recursion")
    x0 = np.array([0.2, -0.1, 0.3])
    for s in (ours, hp):
        s.reset(x0)
    for _ in range(5):
        ra, rb = ((s.prepare(ref), s.feedback(x0))[1] for s in (ours, hp))
        assert ra.status == rb.status == SOLVED and ours.qp.split_active
        np.testing.assert_allclose(ours._z, hp._z, atol=1e-6 * max(1.0, np.abs(hp._z).max()))
        x0 = rb.x_plan[1]


def test_blocks_of_coupled_or_path_constrained_qps_are_one():
    rng = np.random.default_rng(0)
    nx, nu, N_ = 3, 2, 4
    P = sp.eye((N_ + 1) * nx + N_ * nu, format="csc")
    A = sp.random((N_ + 1) * nx, (N_ + 1) * nx + N_ * nu, density=0.6, random_state=rng, format="csc")
    assert stage_blocks(P, A, N=N_, nx=nx, nu=nu, nh=0).count == 1
    assert stage_blocks(P, sp.csc_matrix(A.shape), N=N_, nx=nx, nu=nu, nh=1) == single_block(nx, nu)
    # no coupling at all: every state and input alone (inputs coupled to no state form blocks of their own)
    b = stage_blocks(P, sp.csc_matrix(A.shape), N=N_, nx=nx, nu=nu, nh=0)
    assert b.x == ((0,), (1,), (2,), (), ()) and b.u == ((), (), (), (0,), (1,))


def test_macros_describe_the_blocks():
    b = StageBlocks(x=((0, 2), (1, 3)), u=((0,), (1,)))
    assert b.macros() == [
        "-DNBK=2",
        "-DBKX=0,2,1,3",
        "-DBKXO=0,2,4",
        "-DBKU=0,1",
        "-DBKUO=0,1,2",
        "-DBKXID=0,1,0,1",
        "-DBKUID=0,1",
        "-DBKMX=2",
        "-DBKMU=1",
        "-DBKSAME=1",
    ]
    assert "-DBKSAME=1" not in StageBlocks(x=((0, 2), (1,)), u=((0,), (1,))).macros()
    assert single_block(4, 2).macros() == []


def test_split_must_be_a_known_mode():
    with pytest.raises(ConfigError) as e:
        make_qp_backend(
            "riccati", {"N": 2, "nx": 2, "nu": 1, "nh": 0, "soft_x": False, "soft_h": False, "hpipm": {"split": True}}
        )
    assert e.value.field == "hpipm.split"
