"""The flight check of a plan through a map: the flown frame's distance to the raw points, the
same distance the plan's verdict measures (:func:`~morphquad.maps.verdict.map_clearance`: the
disc of radius arm + frame margin, ``h/2`` either side of the rotor plane), at the *flown*
position, attitude and arm length of every logged step, against the map the plan was made in
(``PlanResult.map_check``: its raw points, bounds and clearance margin), with the plant's frame.

A flight collides when a raw point lies inside the flown frame or the frame leaves the bounds.
Between two logged steps a thin disc could pass a point unseen, so the collision is judged with
the rotor plane counted at least as thick as the most the frame moves in one step
(``|dp| + (l + m) |dz_b| + |dl|``): a point the disc sweeps past is then inside it at the
nearest step.  Coming closer than the plan's margin is reported, not judged.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from morphquad.flight.metrics import FlightMetrics
from morphquad.maps.verdict import MapClearance, map_clearance
from morphquad.model.params import VehicleParams
from morphquad.model.rotation import quat_to_rotmat
from morphquad.planning.result import PlanResult
from morphquad.sim.log import SimLog


@dataclass(frozen=True)
class FlownMapClearance:
    """The flown frame against the map.

    Attributes
    ----------
    at_steps : MapClearance   the plant's frame at every logged step (the plan verdict's distance)
    swept : MapClearance      the same with the rotor plane ``sweep_m`` thick (if thicker)
    sweep_m : float           the most the frame moved in one logged step, m
    """

    at_steps: MapClearance
    swept: MapClearance
    sweep_m: float

    @property
    def distance_m(self) -> float:
        """Smallest distance from the flown frame to a raw point, m (negative: a point inside)."""
        return self.at_steps.distance_m

    @property
    def collides(self) -> bool:
        """A raw point inside the flown (swept) frame, or the frame outside the bounds."""
        return self.swept.distance_m < 0.0 or self.at_steps.bounds_m < 0.0

    def describe(self) -> str:
        """One line: where the frame came closest, or where it hit the map."""
        if not self.collides:
            return self.at_steps.describe()
        c = self.swept if self.swept.distance_m < 0.0 else self.at_steps
        p, q = c.position_m, c.nearest_point_m
        what = (
            f"a raw point {-c.distance_m * 1e3:.1f} mm inside the frame"
            if c.distance_m < 0.0
            else f"the frame {-c.bounds_m * 1e3:.1f} mm outside the bounds"
        )
        at = "" if np.isnan(q).any() or c.distance_m >= 0.0 else f", the point ({q[0]:.3f}, {q[1]:.3f}, {q[2]:.3f}) m"
        return (
            f"{what} at t = {c.time_s:.3f} s, centre ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m{at} "
            f"(rotor plane counted {max(self.sweep_m, 0.0) * 1e3:.1f} mm thick: the most the frame moved in a step)"
        )


def flown_map_clearance(log: SimLog, plan: PlanResult, plant_vehicle: VehicleParams) -> FlownMapClearance | None:
    """The flown frame's clearance from the plan's map at every logged step (the plant's frame:
    its margin and rotor-plane thickness), or None for a plan without a map."""
    check = plan.map_check
    if check is None:
        return None
    body_z = quat_to_rotmat(log.quaternion_wxyz)[:, :, 2]
    margin, h = float(plant_vehicle.frame_margin_m), float(plant_vehicle.frame_thickness_m)
    radius = log.arm_length_m + margin
    step = (
        np.linalg.norm(np.diff(log.position_m, axis=0), axis=1)
        + radius.max(initial=0.0) * np.linalg.norm(np.diff(body_z, axis=0), axis=1)
        + np.abs(np.diff(log.arm_length_m))
    )
    sweep = float(step.max(initial=0.0))

    def at(thickness: float) -> MapClearance:
        return map_clearance(
            check.index,
            check.bounds_m,
            log.time_s,
            log.position_m,
            body_z,
            log.arm_length_m,
            frame_margin_m=margin,
            thickness_m=thickness,
            margin_m=float(check.margin_m),
        )

    exact = at(h)
    return FlownMapClearance(exact, at(sweep) if sweep > h else exact, sweep)


def with_map_clearance(
    metrics: FlightMetrics, log: SimLog, plan: PlanResult, plant_vehicle: VehicleParams
) -> tuple[FlightMetrics, FlownMapClearance | None]:
    """``metrics`` with the smallest flown distance from the frame to the raw points
    (``map_clearance_m``), and the whole check (None, and ``metrics`` unchanged, without a map)."""
    flown = flown_map_clearance(log, plan, plant_vehicle)
    if flown is None:
        return metrics, None
    return dataclasses.replace(metrics, map_clearance_m=flown.distance_m), flown
