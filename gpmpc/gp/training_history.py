"""Training trajectory of :func:`gpmpc.gp.training.fit_gp`: the :class:`TrainingHistory` record and the
``on_log`` callback that fills it."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass
class TrainingHistory:
    """Logged training trajectory (K logged steps; original units throughout).

    iteration (K,), objective (K,) = ELBO (svgp) / log marginal likelihood (exact, fitc) / collapsed bound
    (vfe) summed over outputs (plus the log lengthscale prior density for fitc / vfe with a prior),
    objective_per_output (K, P), rmse (K, P) of the mean on the full training set, noise_var (K, P),
    signal_var (K, P), lengthscales (K, P, D), wall_s (K,) seconds since training start.
    """

    iteration: np.ndarray
    objective: np.ndarray
    objective_per_output: np.ndarray
    rmse: np.ndarray
    noise_var: np.ndarray
    signal_var: np.ndarray
    lengthscales: np.ndarray
    wall_s: np.ndarray

    def records(self) -> list[dict]:
        """One flat dict per logged step (floats; lists for per-output values, lengthscales as P lists
        of D floats) -- ready to log as JSON messages."""
        return [
            {
                "iteration": float(self.iteration[k]),
                "objective": float(self.objective[k]),
                "objective_per_output": self.objective_per_output[k].tolist(),
                "rmse": self.rmse[k].tolist(),
                "noise_var": self.noise_var[k].tolist(),
                "signal_var": self.signal_var[k].tolist(),
                "lengthscales": self.lengthscales[k].tolist(),
                "wall_s": float(self.wall_s[k]),
            }
            for k in range(self.iteration.shape[0])
        ]

    def __len__(self) -> int:
        return int(self.iteration.shape[0])


class _Recorder:
    def __init__(self, total: int, progress: Callable[[int, int, float], None] | None) -> None:
        self.rows: list[tuple] = []
        self.total = total
        self.progress = progress
        self.t0 = time.perf_counter()

    def __call__(
        self,
        it: int,
        obj: np.ndarray,
        rmse: np.ndarray,
        ls: np.ndarray,
        sf2: np.ndarray,
        nv: np.ndarray,
        at: float | None = None,
    ) -> None:
        """One row; ``at``: the time.perf_counter() the state was reached, for a row recorded after the fact (the
        per-output VFE runs, whose progress :meth:`live` reported while they ran), else now (and progress)."""
        wall = (time.perf_counter() if at is None else at) - self.t0
        self.rows.append((it, obj.copy(), rmse.copy(), nv.copy(), sf2.copy(), ls.copy(), wall))
        if self.progress is not None and at is None:
            self.progress(it, self.total, float(obj.sum()))

    def live(self, it: int, objective: float) -> None:
        """Progress of a run whose rows are recorded afterwards (iteration, summed objective)."""
        if self.progress is not None:
            self.progress(it, self.total, objective)

    def history(self) -> TrainingHistory:
        cols = list(zip(*self.rows, strict=True))
        obj = np.array(cols[1])
        return TrainingHistory(
            iteration=np.array(cols[0], dtype=np.int64),
            objective=obj.sum(1),
            objective_per_output=obj,
            rmse=np.array(cols[2]),
            noise_var=np.array(cols[3]),
            signal_var=np.array(cols[4]),
            lengthscales=np.array(cols[5]),
            wall_s=np.array(cols[6]),
        )
