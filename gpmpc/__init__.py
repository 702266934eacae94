"""gpmpc: learning-based model predictive control of robot manipulators."""

__version__ = "0.1.0"
