"""One exception hierarchy for gpmpc.

Every error carries the data needed to act on it and a ``fix`` hint. Stages catch
:class:`GpmpcError` at the command line, print it and exit non-zero.
"""

from __future__ import annotations

from pathlib import Path


class GpmpcError(Exception):
    """Root of all gpmpc errors. ``fix`` says what the user should do."""

    exit_code = 2

    def __init__(self, message: str, fix: str = "") -> None:
        self.message = message
        self.fix = fix
        super().__init__(f"{message}" + (f"\n  fix: {fix}" if fix else ""))

    def __reduce__(self):
        """Pickled as its message and fields (the constructors take other arguments than ``args``), so an error
        raised in a worker process arrives whole."""
        return _rebuild_error, (type(self), self.args, dict(self.__dict__))


def _rebuild_error(cls: type[GpmpcError], args: tuple, state: dict) -> GpmpcError:
    err = Exception.__new__(cls)
    err.args = args
    err.__dict__.update(state)
    return err


class ConfigError(GpmpcError):
    """A configuration value is missing, unknown or has the wrong shape/type."""

    def __init__(self, field: str, problem: str, fix: str = "") -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"config field '{field}': {problem}", fix)


class MissingInputError(GpmpcError):
    """A stage input file does not exist (usually an earlier stage was not run)."""

    def __init__(self, path: str | Path, producer: str = "") -> None:
        self.path = Path(path)
        self.producer = producer
        fix = f"run `{producer}` first" if producer else "check the path"
        super().__init__(f"missing input file: {self.path}", fix)


class ArtifactError(GpmpcError):
    """A stored artifact (e.g. a trained GP) is malformed, of the wrong version or shape."""

    def __init__(self, path: str | Path, problem: str, fix: str = "") -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"bad artifact {self.path}: {problem}", fix or "re-create it with the stage that writes it")


class LogError(GpmpcError):
    """An MCAP log is corrupt, truncated or lacks an expected channel/field."""

    def __init__(self, path: str | Path, problem: str, fix: str = "") -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"bad log {self.path}: {problem}", fix or "delete it and re-run the stage that writes it")


class NonFiniteDataError(GpmpcError):
    """Data contain NaN or infinity; names what and the first offending sample index."""

    def __init__(self, what: str, index: int | tuple, fix: str = "") -> None:
        self.what = what
        self.index = index
        super().__init__(f"non-finite value in {what} at sample index {index}", fix or "inspect and re-create the data")


class NumericalError(GpmpcError):
    """A numerical routine failed (e.g. Cholesky of a kernel matrix despite jitter)."""

    def __init__(self, what: str, problem: str, fix: str = "") -> None:
        self.what = what
        self.problem = problem
        super().__init__(f"numerical failure in {what}: {problem}", fix)


class RunFailedError(GpmpcError):
    """A closed-loop run completed and was logged, but too many of its QP steps failed (exit code 3)."""

    exit_code = 3

    def __init__(self, path: str | Path, share: float, steps: int, limit: float) -> None:
        self.path, self.share, self.steps, self.limit = Path(path), share, steps, limit
        super().__init__(
            f"{100 * share:.1f} % of the {steps} QP steps failed (limit {100 * limit:.1f} %, "
            f"max_qp_failure_share); the run is logged to {self.path}",
            "see /solver/stats in the log (status per step): infeasible bounds or tightening, or "
            "raise max_qp_failure_share to accept the run",
        )


class SolverError(GpmpcError):
    """An optimisation problem could not be set up or solved at all (not a per-step QP failure)."""

    def __init__(self, solver: str, status: str, fix: str = "") -> None:
        self.solver = solver
        self.status = status
        super().__init__(f"{solver} failed with status '{status}'", fix)
