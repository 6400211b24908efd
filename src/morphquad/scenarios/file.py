"""The scenario TOML file shape (pydantic: strict numbers, unknown keys refused, the gate and the
field named in every message).  Converting to the frozen :class:`~morphquad.scenarios.schema.Scenario`
happens in :meth:`ScenarioFile.to_scenario`; numpy loads only then, so a bad file is refused fast.
The fields are documented in :mod:`morphquad.scenarios.schema` and :mod:`morphquad.scenarios.geometry`.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from morphquad.scenarios.file_types import Coordinate, Finite, Positive, Vec3, _Model
from morphquad.scenarios.map_file import MapFile

MAX_WAYPOINTS = 500
SIZE_FIELDS = {
    "rectangle": ("width_m", "height_m"),
    "triangle": ("width_m", "height_m"),
    "pentagon": ("radius_m",),
    "hexagon": ("side_m",),
    "polygon": ("vertices_m",),
}


class BoundaryFile(_Model):
    """``[start]`` / ``[end]`` table."""

    position: Vec3
    velocity: Vec3 = (0.0, 0.0, 0.0)
    acceleration: Vec3 = (0.0, 0.0, 0.0)
    arm_length: Finite | None = Field(default=None, gt=0)


class WaypointFile(_Model):
    """One ``[[waypoints]]`` entry: a ball (``center``, ``radius``) or a planar gate."""

    shape: Literal["ball", "triangle", "rectangle", "pentagon", "hexagon", "polygon"] = "ball"
    name: str = Field(default="", max_length=100, strict=True)
    center: Vec3 | None = None
    position: Vec3 | None = None
    radius: Positive | None = None
    rpy_deg: Vec3 | None = None
    normal: Vec3 | None = None
    angle_deg: Finite | None = None
    width_m: Positive | None = None
    height_m: Positive | None = None
    radius_m: Positive | None = None
    side_m: Positive | None = None
    vertices_m: list[tuple[Coordinate, Coordinate]] | None = None
    margin_m: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0, le=1000)] = 0.0
    length_m: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0, le=1000)] = 0.0
    midpoints: Annotated[int, Field(strict=True, ge=0, le=20)] = 0

    @model_validator(mode="after")
    def _consistent(self) -> WaypointFile:
        where = self.position if self.position is not None else self.center
        if self.center is not None and self.position is not None:
            raise ValueError("give 'center' or 'position', not both")
        if where is None:
            raise ValueError("needs a 'position' (or 'center' for a ball)")
        if self.shape == "ball":
            extra = [
                k
                for k in ("rpy_deg", "normal", "angle_deg", "width_m", "height_m", "radius_m", "side_m", "vertices_m")
                if getattr(self, k) is not None
            ]
            if extra or self.length_m or self.midpoints:
                raise ValueError(f"a ball takes 'center' and 'radius' only, not {', '.join(extra) or 'a tunnel'}")
            if self.radius is None:
                raise ValueError("a ball needs 'radius' (the hole, m)")
            return self
        if self.radius is not None:
            raise ValueError(f"a {self.shape} takes radius_m (pentagon) or its own size fields, not 'radius'")
        need = SIZE_FIELDS[self.shape]
        missing = [k for k in need if getattr(self, k) is None]
        if missing:
            raise ValueError(f"a {self.shape} needs {', '.join(missing)}")
        other = [
            k
            for k in ("width_m", "height_m", "radius_m", "side_m", "vertices_m")
            if k not in need and getattr(self, k) is not None
        ]
        if other:
            raise ValueError(f"a {self.shape} does not take {', '.join(other)}")
        if (self.rpy_deg is None) == (self.normal is None):
            raise ValueError("a planar gate needs its pose: 'rpy_deg' or 'normal' (not both)")
        if self.angle_deg is not None and self.normal is None:
            raise ValueError("'angle_deg' goes with 'normal'")
        if self.normal is not None and sum(x * x for x in self.normal) < 1e-12:
            raise ValueError("'normal' must not be zero")
        if self.midpoints and not self.length_m:
            raise ValueError("'midpoints' needs a tunnel (length_m > 0)")
        from morphquad.scenarios.geometry import convexity_problem, inradius, shape_vertices, shrink_problem

        v = shape_vertices(
            self.shape,
            width_m=self.width_m,
            height_m=self.height_m,
            radius_m=self.radius_m,
            side_m=self.side_m,
            vertices_m=self.vertices_m,
        )
        why = convexity_problem(v)
        if why:
            raise ValueError(f"the {self.shape} {why}")
        if inradius(v) <= 0:
            raise ValueError(f"the {self.shape}'s position must lie inside its opening")
        why = shrink_problem(v, self.margin_m)
        if why:
            raise ValueError(f"margin_m: {why} of the {self.shape}")
        return self


class LimitsFile(_Model):
    """``[limits]`` table."""

    max_speed_mps: Finite | None = Field(default=None, gt=0)
    max_tilt_deg: Finite | None = Field(default=None, gt=0, lt=180)
    max_body_rate_radps: Finite | None = Field(default=None, gt=0)
    min_height_m: Finite | None = None
    max_total_thrust_n: Finite | None = Field(default=None, gt=0)
    clearance_margin_m: Finite | None = Field(default=None, ge=0, lt=1)


MAX_GATE_MOVE_M = 2.0
"""A gate moved further than this is a different course, not a moved gate."""


class GateMoveFile(_Model):
    """One ``[[gate_moves]]`` entry: gate ``gate`` (numbered from 1) moves by ``delta`` m (world
    frame), announced at lap time ``at_s`` (default 1 s before the plan reaches it)."""

    gate: int = Field(strict=True, ge=1, le=MAX_WAYPOINTS)
    delta: Vec3
    at_s: Finite | None = Field(default=None, ge=0, le=3600)

    @model_validator(mode="after")
    def _short(self) -> GateMoveFile:
        if sum(x * x for x in self.delta) ** 0.5 > MAX_GATE_MOVE_M:
            raise ValueError(f"delta: a move of more than {MAX_GATE_MOVE_M:g} m is a different course")
        return self


class ScenarioFile(_Model):
    """The whole scenario TOML file."""

    name: str = Field(min_length=1, max_length=100, strict=True, pattern=r"^[^\x00-\x1f\x7f]+$")
    description: str = Field(default="", max_length=500, strict=True)
    vehicle: str = Field(default="morphing", min_length=1, max_length=1000, strict=True)
    start: BoundaryFile | None = None
    end: BoundaryFile | None = None
    waypoints: list[WaypointFile] = Field(default_factory=list)
    limits: LimitsFile = LimitsFile()
    map: MapFile | None = None
    """A map to plan through (:mod:`morphquad.scenarios.map_file`); waypoints are then optional."""
    gate_moves: list[GateMoveFile] = Field(default_factory=list, max_length=MAX_WAYPOINTS)
    """Gates that move during a flight (``fly`` replans when each is announced)."""

    @field_validator("waypoints")
    @classmethod
    def _not_too_many(cls, v: list[Any]) -> list[Any]:
        if len(v) > MAX_WAYPOINTS:
            raise ValueError(f"at most {MAX_WAYPOINTS} waypoints, got {len(v)}")
        return v

    @model_validator(mode="after")
    def _ends(self) -> ScenarioFile:
        m = self.map
        from_map = m is not None and (m.start is not None or m.generator is not None)
        if from_map and (self.start is not None or self.end is not None):
            raise ValueError("the map gives the start and goal: drop [start] / [end] (or map.start / map.goal)")
        if not from_map and (self.start is None or self.end is None):
            raise ValueError("needs [start] and [end]" + (" (or map.start and map.goal)" if m is not None else ""))
        if m is None and not self.waypoints:
            raise ValueError("needs at least one [[waypoints]] entry (or a [map])")
        for i, g in enumerate(self.gate_moves):
            if g.gate > len(self.waypoints):
                raise ValueError(
                    f"gate_moves[{i}]: gate {g.gate} does not exist (the scenario has {len(self.waypoints)})"
                )
        return self

    def to_scenario(self, vehicle: str | None = None, *, source: str = "", text: str = "", base_dir: str = "."):
        """Frozen :class:`~morphquad.scenarios.schema.Scenario` (``vehicle`` overrides the file's;
        a map's relative cloud ``file`` is read from ``base_dir``)."""
        import numpy as np

        from morphquad.scenarios.geometry import (
            circumradius,
            rotation_from_normal,
            rotation_from_rpy_deg,
            shape_vertices,
        )
        from morphquad.scenarios.schema import BoundaryState, GateMove, Limits, PlanarGate, Scenario, Waypoint

        def boundary(b: BoundaryFile) -> BoundaryState:
            return BoundaryState(np.array(b.position), np.array(b.velocity), np.array(b.acceleration), b.arm_length)

        def waypoint(w: WaypointFile) -> Waypoint:
            c = np.array(w.position if w.position is not None else w.center, dtype=float)
            if w.shape == "ball":
                return Waypoint(c, float(w.radius), name=w.name)  # type: ignore[arg-type]
            rot = (
                rotation_from_rpy_deg(w.rpy_deg)
                if w.rpy_deg is not None
                else rotation_from_normal(w.normal, w.angle_deg or 0.0)
            )
            v = shape_vertices(
                w.shape,
                width_m=w.width_m,
                height_m=w.height_m,
                radius_m=w.radius_m,
                side_m=w.side_m,
                vertices_m=w.vertices_m,
            )
            gate = PlanarGate(
                shape=w.shape,
                rotation=rot,
                vertices_m=v,
                margin_m=float(w.margin_m),
                length_m=float(w.length_m),
                midpoints=int(w.midpoints),
            )
            return Waypoint(c, circumradius(v), gate=gate, name=w.name)

        lim = self.limits.model_dump()
        lim.pop("clearance_margin_m")
        spec = None
        if self.map is not None:
            from morphquad.scenarios.map_file import to_map_spec

            spec, ends = to_map_spec(self.map, base_dir=base_dir, source=source or self.name)
            if ends is not None:
                zero = np.zeros(3)
                start, end = BoundaryState(ends[0], zero, zero), BoundaryState(ends[1], zero, zero)
        if spec is None or ends is None:
            start, end = boundary(self.start), boundary(self.end)  # type: ignore[arg-type]
        return Scenario(
            name=self.name,
            description=self.description,
            vehicle=vehicle or self.vehicle,
            start=start,
            end=end,
            waypoints=tuple(waypoint(w) for w in self.waypoints),
            limits=Limits(**lim),
            source=source,
            text=text,
            clearance_margin_m=self.limits.clearance_margin_m,
            map=spec,
            gate_moves=tuple(GateMove(g.gate - 1, np.array(g.delta, dtype=float), g.at_s) for g in self.gate_moves),
        )
