"""Why `gpmpc collect` adds excitation (collect.excitation_std): how well the trained GP knows how the disturbance
depends on the input, with and without it, on the planar arm (no evaluation run involved).

The GP-MPC dynamics are x+ = A x + B u + B_d d(x, u) (5.7); what the OCP needs from the GP besides its value is the
Jacobian dd/du. In simulation the true one is known: one control period of the true model from the collected state
with the prior inverse dynamics of u +- h e_j (5.1), turned into the training target (4.33). This script collects
planar2_train with each excitation, trains the default GP on it and compares the GP's dd/du (central differences of
its mean) with the true one at the collected points:

    .venv/bin/python tools/measure_excitation.py            # std 0 and 1, results in a temporary folder
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from gpmpc.control.double_integrator import disturbance_matrix, exact_discretisation
from gpmpc.gp import load_gp
from gpmpc.logs.reader import read_log
from gpmpc.sim.erk4 import ERK4Simulator
from gpmpc.stages import common, rollout, train
from gpmpc.stages.variants import compose_config


def true_input_jacobian(cfg, robot, x: np.ndarray, u: np.ndarray, h: float = 1e-4) -> np.ndarray:
    """d(target)/du (nq, nq) of the true simulated arm at (x, u): target = B_d^+ (x+ - A x - B u) (4.33)."""
    nq = robot.limits.nq
    ts = float(cfg.sim.control_period)
    A, B = exact_discretisation(nq, ts)
    Bd_pinv = np.linalg.pinv(disturbance_matrix(nq, ts))
    sim = ERK4Simulator(robot.true_model, dt=float(cfg.sim.dt), control_period=ts, velocity_noise_std=0.0, seed=0)

    def target(v: np.ndarray) -> np.ndarray:
        sim.reset(x[:nq], x[nq:])
        sim.step(robot.prior_model.inverse_dynamics(x[:nq], x[nq:], v))
        return Bd_pinv @ (sim.true_state - A @ x - B @ v)

    return np.column_stack([(target(u + h * e) - target(u - h * e)) / (2 * h) for e in np.eye(nq)])


def gp_input_jacobian(model, x: np.ndarray, u: np.ndarray, h: float = 1e-4) -> np.ndarray:
    nq = u.size
    cols = []
    for e in np.eye(nq):
        hi, _ = model.predict(np.concatenate([x, u + h * e])[None])
        lo, _ = model.predict(np.concatenate([x, u - h * e])[None])
        cols.append((hi[0] - lo[0]) / (2 * h))
    return np.column_stack(cols)


def measure(std: float, root: Path, points: int) -> dict[str, float]:
    overrides = [
        f"paths.data_dir={root / 'data'}",
        f"paths.results_dir={root / 'results'}",
        "progress_every=0",
        f"collect.excitation_std={std}",
        f"paths.variant=_std{std:g}",
    ]
    cfg = compose_config(("experiment=planar2_train", *overrides))
    rollout.run_collect(cfg)
    model = load_gp(train.run(cfg)["path"])
    robot = common.build_robot(cfg)
    log = read_log(common.collect_log_path(cfg))
    data = train.dataset_from_log(log, float(cfg.sim.control_period))
    nq = robot.limits.nq
    idx = np.linspace(0, data.num_samples - 1, points).round().astype(int)
    errs, mags = [], []
    for k in idx:
        x, u = data.Z[k, : 2 * nq], data.Z[k, 2 * nq :]
        J_true = true_input_jacobian(cfg, robot, x, u)
        J_gp = gp_input_jacobian(model, x, u)
        errs.append(np.linalg.norm(J_gp - J_true))
        mags.append(np.linalg.norm(J_true))
    errs = np.asarray(errs)
    return {
        "median_error": float(np.median(errs)),
        "median_true_norm": float(np.median(mags)),
        "median_relative_error": float(np.median(errs / np.asarray(mags))),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--std", type=float, nargs="+", default=[0.0, 1.0], help="excitation std values [rad/s^2]")
    ap.add_argument("--points", type=int, default=100, help="collected samples at which the Jacobians are compared")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for std in args.std:
            r = measure(std, Path(tmp), args.points)
            print(
                f"excitation_std={std:g}: ||dd/du_GP - dd/du_true||_F median {r['median_error']:.4g} "
                f"(||dd/du_true||_F median {r['median_true_norm']:.4g}; relative {r['median_relative_error']:.3g})"
            )


if __name__ == "__main__":
    main()
