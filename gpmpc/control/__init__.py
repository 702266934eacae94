"""Controllers: linear MPC (eq. 5.5) and GP-MPC (eq. 5.9) on the feedback-linearised arm.

Names are imported lazily (``gpmpc.ocp.rti`` imports ``gpmpc.control.base``; eager imports here
would cycle).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "StepResult": "gpmpc.control.base",
    "Controller": "gpmpc.control.base",
    "LinearMPC": "gpmpc.control.linear_mpc",
    "GPMPC": "gpmpc.control.gp_mpc",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'gpmpc.control' has no attribute {name!r}")
