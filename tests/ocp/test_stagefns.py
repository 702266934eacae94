"""Fused per-stage preparation of large stages: the same outputs as the separate horizon functions, with the
forward-dynamics Jacobian shared by the ERK4, the qdd residual and the qdd path constraint."""

import casadi as ca
import numpy as np

from gpmpc.control.nmpc import NMPC
from gpmpc.ocp.stagefns import constraint_function, fused_stage_function, gauss_newton_function, linearisation_function
from gpmpc.resources import robots_dir
from gpmpc.robots.limits import JointLimits
from gpmpc.robots.rigid_body import RigidBodyModel


def _nmpc():
    model = RigidBodyModel(robots_dir() / "ur10e.urdf", sx_prune_tol=1e-9)
    lim = JointLimits.symmetric([6.0] * 6, [2.0] * 6, [10.0] * 6)
    return NMPC(
        limits=lim,
        ts=0.01,
        horizon=4,
        prior_model=model,
        q_weight=[1.0] * 6,
        qd_weight=[0.1] * 6,
        r_qdd_weight=[1e-2] * 6,
        r_tau_weight=[1e-2] * 6,
        tau_max=[300.0] * 6,
        soft_qdd={"l1": 1.0, "l2": 10.0},
    )


def test_fused_stage_function_equals_the_separate_functions():
    ctrl = _nmpc()
    ocp, N, nx, nu = ctrl.solver.ocp, 4, 12, 6
    assert ocp.F.is_a("MXFunction")  # the mapped (large-stage) case
    fused = fused_stage_function(ocp, nx, nu, N, with_lin=True, margin=None)
    parts = [
        linearisation_function(ocp.F, nx, nu, N),
        gauss_newton_function(ocp, nx, nu, N),
        constraint_function(ocp.path_constraint, nx, nu, N),
    ]
    rng = np.random.default_rng(0)
    X, U = rng.uniform(-1, 1, (nx, N + 1)), rng.uniform(-50, 50, (nu, N))
    got = [np.asarray(o) for o in fused(X, U)]
    want = [np.asarray(o) for o in parts[0](X[:, :N], U)]
    want += [np.asarray(o) for f in parts[1:] for o in f(X, U)]
    assert len(got) == len(want) == 9
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(w).max()))


def test_fused_stage_shares_the_dynamics_jacobian():
    """One fused stage costs less than its three parts expanded separately (the shared Jacobian is evaluated once)."""
    ctrl = _nmpc()
    ocp, nx, nu = ctrl.solver.ocp, 12, 6
    fused = fused_stage_function(ocp, nx, nu, 1, with_lin=True, margin=None).expand()
    separate = sum(
        f.expand().n_instructions()
        for f in (
            linearisation_function(ocp.F, nx, nu, 1),
            gauss_newton_function(ocp, nx, nu, 1),
            constraint_function(ocp.path_constraint, nx, nu, 1),
        )
    )
    assert fused.n_instructions() < 0.8 * separate
    assert isinstance(fused, ca.Function)


def test_fused_stage_function_with_stagewise_margins_equals_the_horizon_margins():
    """GP-MPC: the margins' stage terms inside the fused stage give the margin_fn's margins (and the same
    linearisation) as the separate whole-horizon margin call."""
    from dataclasses import replace

    from gpmpc.control.gp_mpc import GPMPC
    from tests.control import WEIGHTS, planar_limits, toy_gp

    ctrl = GPMPC(
        limits=planar_limits(),
        ts=0.05,
        horizon=5,
        gp=toy_gp(seed=0),
        gp_noise_var=[1e-3, 2e-3],
        jerk_weight=[1e-3, 1e-3],
        **WEIGHTS,
    )
    ocp, N, nx, nu = ctrl.solver.ocp, 5, 6, 2
    assert ocp.margin_stages is not None and ocp.nx == nx  # input-rate augmented: padded split
    split = fused_stage_function(ocp, nx, nu, N, with_lin=True, margin=ocp.margin_fn)
    whole = fused_stage_function(replace(ocp, margin_stages=None), nx, nu, N, with_lin=True, margin=ocp.margin_fn)
    rng = np.random.default_rng(1)
    X, U = rng.uniform(-0.5, 0.5, (nx, N + 1)), rng.uniform(-1, 1, (nu, N))
    got, want = split(X, U), whole(X, U)
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-12, atol=1e-14)
    assert np.asarray(got[3]).max() > 0  # margins present
