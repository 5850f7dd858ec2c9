"""Errors a user can cause, reported as one line.

Anything the user can get wrong (a model file, a value, a name) raises :class:`UserError`;
the command line prints ``str(error)`` and exits with code 2. Everything else is a bug and
keeps its traceback.
"""

from __future__ import annotations

#: ``studyctl``'s exit codes, one table for the command line and the study runner: a user's
#: mistake, a solver failure, a design target out of reach, a study case failed, interrupted
EXIT_OK, EXIT_USER, EXIT_SOLVER, EXIT_OUT_OF_REACH, EXIT_CASES_FAILED, EXIT_INTERRUPTED = \
    0, 2, 3, 4, 5, 130


class UserError(Exception):
    """A mistake in the user's input: names the file, the field and what is allowed."""

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None,
                 line: int | None = None):
        self.message = message
        self.file = file
        self.field = field
        self.line = line
        super().__init__(str(self))

    def __str__(self) -> str:
        where = []
        if self.file:
            where.append(f"{self.file}:{self.line}" if self.line else str(self.file))
        if self.field:
            where.append(f"field '{self.field}'")
        prefix = ": ".join(where)
        return f"{prefix}: {self.message}" if prefix else self.message


class SolverError(Exception):
    """The solver could not continue (Newton failed after all step cuts, or a NaN appeared).

    Carries the time it reached so that the message says where it stopped; never leaves a
    silent NaN in a result.
    """

    def __init__(self, message: str, *, time: float | None = None):
        self.time = time
        super().__init__(message)


class NoEquilibrium(SolverError):
    """Raised by a term's ``evaluate`` when it has no state at this Newton iterate — a
    free body that nothing holds: the implicit integrator treats the iterate as a failed
    Newton step (a smaller step is tried; where none helps, the run stops there)."""
