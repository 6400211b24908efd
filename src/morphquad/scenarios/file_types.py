"""The number and vector types of the scenario file schema (pydantic), shared by
:mod:`morphquad.scenarios.file` and :mod:`morphquad.scenarios.map_file`."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
"""A number (an int is accepted; a string or a boolean is refused), finite."""
Coordinate = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-1e5, le=1e5)]
"""A finite number within +-100 km (positions, velocities, angles): beyond that the geometry
overflows long before the planner could say anything useful."""
Vec3 = tuple[Coordinate, Coordinate, Coordinate]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=1000)]
"""A size in metres, > 0 and at most 1 km (a hole, a window side)."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
