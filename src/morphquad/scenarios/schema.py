"""Scenario data: frozen types and the validated TOML file shape.

File shape (see the planner issue; ``velocity``/``acceleration`` default to zero)::

    name = "seven-stage"
    description = "..."            # optional, one line
    vehicle = "morphing"           # preset name or path to a vehicle TOML (relative to the file)
    [start]
    position = [-5.0, 4.5, 1.2]    # m
    arm_length = 0.20              # optional, m (default: the vehicle's maximum)
    [end]
    position = [4.75, -0.9, 1.2]
    arm_length = 0.11              # optional, m (default: free, chosen by the planner)
    [[waypoints]]
    center = [-1.1, -1.6, 3.6]     # m
    radius = 0.19                  # m, the hole the frame must pass
    [limits]                       # optional: max_speed_mps, max_tilt_deg, max_body_rate_radps, min_height_m
    max_tilt_deg = 36.0
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
"""A number (an int is accepted; a string or a boolean is refused), finite."""
Vec3 = tuple[Finite, Finite, Finite]


@dataclass(frozen=True)
class BoundaryState:
    """Start or end state of a plan (world frame, z up).

    Attributes
    ----------
    position_m, velocity_mps, acceleration_mps2 : ndarray (3,)
    arm_length_m : float or None
        None: the vehicle's maximum at the start, free at the end.
    """

    position_m: np.ndarray
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    arm_length_m: float | None = None


@dataclass(frozen=True)
class Waypoint:
    """A ball of radius ``radius_m`` (the hole) around ``center_m`` that the whole frame must pass."""

    center_m: np.ndarray
    radius_m: float


@dataclass(frozen=True, kw_only=True)
class Limits:
    """Optional extra limits (None: not imposed).

    Attributes
    ----------
    max_speed_mps, max_tilt_deg, max_body_rate_radps, min_height_m : float or None
    max_total_thrust_n : float or None
        Upper bound on the total thrust (e.g. the controller's 2 m g).
    """

    max_speed_mps: float | None = None
    max_tilt_deg: float | None = None
    max_body_rate_radps: float | None = None
    min_height_m: float | None = None
    max_total_thrust_n: float | None = None

    def describe(self) -> str:
        """One line naming the limits in force."""
        parts = [f"{k}={v:g}" for k, v in self.__dict__.items() if v is not None]
        return ", ".join(parts) if parts else "vehicle limits only"


@dataclass(frozen=True)
class Scenario:
    """A planning scenario: start, ordered waypoint balls, end, vehicle and limits.

    ``source`` says where it came from (``builtin:NAME`` or a path) and ``text`` holds the file's
    text, so that outputs can record exactly what was planned (:mod:`morphquad.provenance`).
    """

    name: str
    description: str
    vehicle: str
    start: BoundaryState
    end: BoundaryState
    waypoints: tuple[Waypoint, ...]
    limits: Limits
    source: str = ""
    text: str = field(default="", repr=False, compare=False)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class BoundaryFile(_Model):
    """``[start]`` / ``[end]`` table."""

    position: Vec3
    velocity: Vec3 = (0.0, 0.0, 0.0)
    acceleration: Vec3 = (0.0, 0.0, 0.0)
    arm_length: Finite | None = Field(default=None, gt=0)


class WaypointFile(_Model):
    """One ``[[waypoints]]`` entry."""

    center: Vec3
    radius: Finite = Field(gt=0)


class LimitsFile(_Model):
    """``[limits]`` table."""

    max_speed_mps: Finite | None = Field(default=None, gt=0)
    max_tilt_deg: Finite | None = Field(default=None, gt=0, lt=180)
    max_body_rate_radps: Finite | None = Field(default=None, gt=0)
    min_height_m: Finite | None = None
    max_total_thrust_n: Finite | None = Field(default=None, gt=0)


class ScenarioFile(_Model):
    """The whole scenario TOML file."""

    name: str = Field(min_length=1, max_length=100, strict=True, pattern=r"^[^\x00-\x1f\x7f]+$")
    description: str = Field(default="", max_length=500, strict=True)
    vehicle: str = Field(default="morphing", min_length=1, max_length=1000, strict=True)
    start: BoundaryFile
    end: BoundaryFile
    waypoints: list[WaypointFile] = Field(min_length=1)
    limits: LimitsFile = LimitsFile()

    @field_validator("waypoints")
    @classmethod
    def _not_too_many(cls, v):
        if len(v) > 500:
            raise ValueError(f"at most 500 waypoints, got {len(v)}")
        return v

    def to_scenario(self, vehicle: str | None = None, *, source: str = "", text: str = "") -> Scenario:
        """Frozen :class:`Scenario` (``vehicle`` overrides the file's)."""

        def boundary(b: BoundaryFile) -> BoundaryState:
            return BoundaryState(np.array(b.position), np.array(b.velocity), np.array(b.acceleration), b.arm_length)

        return Scenario(
            name=self.name, description=self.description, vehicle=vehicle or self.vehicle,
            start=boundary(self.start), end=boundary(self.end),
            waypoints=tuple(Waypoint(np.array(w.center), float(w.radius)) for w in self.waypoints),
            limits=Limits(**self.limits.model_dump()), source=source, text=text)
