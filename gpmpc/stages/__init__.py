"""Pipeline stages. Each module exposes ``run(cfg) -> dict`` (testable) used by a thin Hydra entry point."""
