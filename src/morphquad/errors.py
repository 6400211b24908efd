"""Typed exceptions.  The library raises these; only the CLI turns them into exit codes."""


class MorphquadError(Exception):
    """Base class of every error morphquad raises on purpose."""


class VehicleParamsError(MorphquadError, ValueError):
    """A vehicle parameter is missing, unknown, non-finite or out of range.

    Attributes
    ----------
    field : str
        Dotted name of the offending field (e.g. ``"mass_kg"``).
    """

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f"{field}: {message}")


class InputFileError(MorphquadError, ValueError):
    """A user file (vehicle, scenario, CSV, plan) cannot be read or is invalid."""


class FlatnessSingularityError(MorphquadError, ValueError):
    """The flatness map is undefined (thrust ~ 0 or vehicle near inverted).

    Attributes
    ----------
    sample_index : int
        First offending sample.
    """

    def __init__(self, sample_index: int, message: str):
        self.sample_index = sample_index
        super().__init__(message)


class InfeasibleProblemError(MorphquadError, ValueError):
    """A problem is refused before solving because a constraint cannot be met."""
