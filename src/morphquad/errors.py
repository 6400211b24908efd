"""Typed exceptions.  The library raises these; only the CLI turns them into exit codes.

Every class carries the exit code the command line maps it to (``exit_code``): 2 for bad input
(the user can fix the command or the file), 3 for a problem that was well posed but could not be
solved or flown (an infeasible plan, a failed flight).  The hierarchy::

    MorphquadError
    +-- InputError (2, also a ValueError)
    |   +-- VehicleParamsError      a vehicle field is missing, unknown or out of range
    |   +-- InputFileError          a user file cannot be read or is invalid
    |   +-- OptionsError            an option (keyword, flag) is unknown or out of range
    |   +-- InfeasibleProblemError  refused before solving: a constraint cannot be met
    |   +-- UnknownNameError        a preset, scenario or sweep name is not known (also a KeyError)
    |   +-- OutputError             an output folder cannot be written
    |   +-- ExtraNotInstalledError  an optional extra is needed (also an ImportError)
    |   +-- MapInputError           a map (cloud, obstacle, bounds, grid) is unusable
    +-- SolveError (3, also a RuntimeError)
        +-- FlatnessSingularityError  the flatness map is undefined along a trajectory
        +-- MincoSingularError        MINCO's linear system is singular
        +-- PlanningFailedError       the optimiser could not produce a trajectory
        +-- FlightFailedError         a closed-loop flight diverged
        +-- NoPassageError            a map has no passage, even for the smallest frame
        +-- IdentificationFailedError a fit from a log is unstable or explains too little of it
"""

from __future__ import annotations


class MorphquadError(Exception):
    """Base class of every error morphquad raises on purpose."""

    exit_code = 2


class InputError(MorphquadError, ValueError):
    """Bad input: a file, a value or an option the user can correct (exit code 2)."""

    exit_code = 2


class VehicleParamsError(InputError):
    """A vehicle parameter is missing, unknown, non-finite or out of range.

    Attributes
    ----------
    field : str
        Dotted name of the offending field (e.g. ``"mass_kg"``, ``"arm.dynamics.a_per_s"``).
    """

    def __init__(self, field: str, message: str):
        self.field = field
        self.detail = message
        super().__init__(f"{field}: {message}")


class InputFileError(InputError):
    """A user file (vehicle, scenario, CSV, plan, sweep) cannot be read or is invalid."""


class OptionsError(InputError):
    """An option is unknown or out of range; the message names the option, value and limit."""


class InfeasibleProblemError(InputError):
    """A problem is refused before solving because a constraint cannot be met (names the cause)."""


class UnknownNameError(InputError, KeyError):
    """A preset, built-in scenario or built-in sweep name is not known (lists the known ones)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class OutputError(InputError):
    """An output path cannot be used (exists as a file, not writable, disk full)."""


class ExtraNotInstalledError(InputError, ImportError):
    """An optional extra (``rotorpy``, ``reference``, ...) is needed but not installed."""


class MapInputError(InputFileError):
    """A map is unusable: an unreadable, empty or non-finite cloud, a cloud in the wrong units,
    an unknown obstacle kind, a start or goal inside an obstacle or outside the bounds, or an
    occupancy grid above its memory cap.  The message names the file and the field."""


class SolveError(MorphquadError, RuntimeError):
    """A well-posed problem could not be solved or flown (exit code 3)."""

    exit_code = 3


class FlatnessSingularityError(SolveError):
    """The flatness map is undefined (thrust ~ 0 or vehicle near inverted).

    Attributes
    ----------
    sample_index : int
        First offending sample.
    """

    def __init__(self, sample_index: int, message: str):
        self.sample_index = sample_index
        super().__init__(message)


class MincoSingularError(SolveError):
    """MINCO's banded linear system is singular (degenerate piece durations)."""


class PlanningFailedError(SolveError):
    """The optimiser could not produce a trajectory (e.g. every trial point is singular)."""


class FlightFailedError(SolveError):
    """A closed-loop flight diverged (position error beyond the abort bound)."""


class NoPassageError(SolveError):
    """The front-end search found no route through the map for the smallest frame.

    Attributes
    ----------
    stopped_at_m : tuple of 3 floats
        The explored position closest to the goal (world, m): where the search stopped.
    """

    def __init__(self, stopped_at_m: tuple[float, float, float], message: str):
        self.stopped_at_m = stopped_at_m
        super().__init__(message)


class IdentificationFailedError(SolveError):
    """A model fitted from a flight log is unstable or explains too little of the log (names R^2)."""
