"""The ways a run can end without a plan, each with its exit code (INTERFACE.md)."""

from __future__ import annotations


class PlannerError(Exception):
    """Base class: a message meant for a person, one clear sentence."""

    exit_code = 1


class InputError(PlannerError):
    """Bad input: a file, key or line is wrong (exit code 2)."""

    exit_code = 2


class InfeasibleError(PlannerError):
    """The race cannot be finished under the car's limits (exit code 1).

    ``shortfall_wh`` carries the energy missing, where it is known [Wh].
    """

    exit_code = 1

    def __init__(self, message: str, shortfall_wh: float | None = None):
        super().__init__(message)
        self.shortfall_wh = shortfall_wh


class SolverFailure(PlannerError):
    """The optimiser did not converge after every retry (exit code 1)."""

    exit_code = 1


class OutputError(PlannerError):
    """The plan's files could not be written, a full disk say (exit code 1).

    Nothing of the run is left behind: the output folder holds what it held before.
    """

    exit_code = 1
