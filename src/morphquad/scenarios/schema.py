"""Scenario data: the frozen types a plan is made from (the file shape is in
:mod:`morphquad.scenarios.file`).

File shape (``velocity``/``acceleration`` default to zero)::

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
    radius = 0.19                  # m, the hole the frame must pass (a ball, the paper's waypoint)
    [[waypoints]]                  # a planar gate (geometry conventions: morphquad.scenarios.geometry)
    shape = "rectangle"            # triangle | rectangle | pentagon | hexagon | polygon
    position = [9.2, 6.6, 1.0]     # m, the centre of the opening
    rpy_deg = [0.0, -90.0, -20.0]  # pose (or normal = [...] and angle_deg = ...)
    width_m = 1.2
    height_m = 0.25
    margin_m = 0.0                 # kept from every edge
    length_m = 0.0                 # > 0: a tunnel along the normal, with `midpoints` inner sections
    [limits]                       # optional: max_speed_mps, max_tilt_deg, max_body_rate_radps, min_height_m
    max_tilt_deg = 36.0
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from morphquad.maps.spec import MapSpec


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
class PlanarGate:
    """A planar gate (geometry conventions in :mod:`morphquad.scenarios.geometry`).

    Attributes
    ----------
    shape : str                       triangle, rectangle, pentagon, hexagon or polygon
    rotation : ndarray (3, 3)         world from gate: columns local x, y (in the plane) and z (normal)
    vertices_m : ndarray (n, 2)       the opening, local (x, y), counter-clockwise
    margin_m : float                  kept from every edge
    length_m : float                  > 0: a tunnel along the normal (its cross-section the polygon)
    midpoints : int                   inner sections of a tunnel the frame is checked at
    """

    shape: str
    rotation: np.ndarray
    vertices_m: np.ndarray
    margin_m: float = 0.0
    length_m: float = 0.0
    midpoints: int = 0

    @property
    def normal(self) -> np.ndarray:
        """The gate's normal (world), (3,)."""
        return self.rotation[:, 2]

    def world_vertices(self, center_m: np.ndarray, offset_m: float = 0.0) -> np.ndarray:
        """The vertices in the world frame, (n, 3), on the section ``offset_m`` along the normal."""
        r = self.rotation
        return center_m + self.vertices_m @ r[:, :2].T + offset_m * r[:, 2]


@dataclass(frozen=True)
class Waypoint:
    """A waypoint the whole frame must pass.

    Attributes
    ----------
    center_m : (3,)     the ball's centre or the gate's centre
    radius_m : float    a ball's hole radius; a gate's circumradius (plots, the point-mass bound)
    gate : PlanarGate or None   None: a ball (paper eqs. 9-11)
    name : str
    """

    center_m: np.ndarray
    radius_m: float
    gate: PlanarGate | None = None
    name: str = ""

    @property
    def kind(self) -> str:
        """``"ball"`` or the gate's shape."""
        return "ball" if self.gate is None else self.gate.shape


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
class GateMove:
    """A scheduled gate displacement (the scenario file's ``[[gate_moves]]``): waypoint
    ``gate_index`` (0-based) moves by ``displacement_m`` (3,) m, world frame, keeping its
    orientation; the move is announced at lap time ``announce_s`` (s; None: 1 s before the plan
    reaches the gate).  Planning ignores it; ``fly`` replans when it is announced."""

    gate_index: int
    displacement_m: np.ndarray
    announce_s: float | None = None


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
    clearance_margin_m: float | None = None
    """The file's ``[limits] clearance_margin_m`` (None: the planner's default)."""
    map: MapSpec | None = field(default=None, repr=False, compare=False)
    """The map to plan through (``[map]``), or None (holes and gates only)."""
    gate_moves: tuple[GateMove, ...] = field(default=(), repr=False, compare=False)
    """Gates that move during a flight (``[[gate_moves]]``), in the file's order."""
