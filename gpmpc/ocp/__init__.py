"""Optimal-control core: OCP description, SQP real-time iteration, QP back ends."""

from gpmpc.ocp.problem import OCP
from gpmpc.ocp.rti import RTISolver, SQPResult

__all__ = ["OCP", "RTISolver", "SQPResult"]
