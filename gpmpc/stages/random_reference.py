"""The reference a random trajectory family (``kind: random``, gpmpc/trajectories/random.py) draws for a run's
config, cached: every stage that builds the run's reference, initial state or metrics gets the same draw."""

from __future__ import annotations

import json
from functools import lru_cache
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf


def sampled_reference(cfg: DictConfig) -> tuple[dict[str, Any], np.ndarray]:
    """(trajectory config, q0 [rad]) of a random family; the draw depends on the trajectory, robot and q0_deg
    settings only (never on the controller), so every controller on a seed tracks the same reference."""
    key = json.dumps(
        {
            "trajectory": OmegaConf.to_container(cfg.trajectory, resolve=True),
            "robot": OmegaConf.to_container(cfg.robot, resolve=True),
            "q0_deg": list(OmegaConf.to_container(cfg.experiment, resolve=True).get("q0_deg") or []),
        },
        sort_keys=True,
        default=str,
    )
    traj, q0 = _draw_reference(key)
    return json.loads(traj), np.array(q0)


@lru_cache(maxsize=32)
def _draw_reference(key: str) -> tuple[str, tuple[float, ...]]:
    from gpmpc.stages import common
    from gpmpc.trajectories.random import sample_reference

    data = json.loads(key)
    robot = common.build_robot(OmegaConf.create({"robot": data["robot"]}))
    sampled = sample_reference(OmegaConf.create(data["trajectory"]), robot, np.deg2rad(data["q0_deg"]))
    return json.dumps(sampled.trajectory), tuple(float(v) for v in sampled.q0)
