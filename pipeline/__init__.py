"""Thin Hydra entry points, one per stage; each wraps the testable ``gpmpc.stages.<stage>.run(cfg)``."""
