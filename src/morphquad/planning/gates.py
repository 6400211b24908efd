"""The waypoints as the planner sees them: effective radii and the centre-radius range of
eq. (11), refused with the gate named when no allowed arm length passes it."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from morphquad.errors import InfeasibleProblemError
from morphquad.model.params import VehicleParams
from morphquad.scenarios.schema import Scenario

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GateSet:
    """The waypoint balls as the planner sees them (eqs. 9-11, SPEC-NOTES).

    Attributes
    ----------
    centers : (n, 3)   ball centres o_i, m
    radius : (n,)      effective hole radius delta_i minus the clearance margin, m
    hole : (n,)        true hole radius delta_i, m
    r_min, r_max : (n,)   range of the centre radius r_i = delta_i - l_i of eq. (11), m
    """

    centers: np.ndarray
    radius: np.ndarray    # effective hole radius (minus the clearance margin)
    hole: np.ndarray      # true hole radius
    r_min: np.ndarray
    r_max: np.ndarray


def gate_set(scenario: Scenario, vehicle: VehicleParams, *, clearance_margin_m: float, r_floor_m: float, morphing: bool,
             fixed_arm: float, clip_margin: bool = False) -> GateSet:
    """The gates of ``scenario`` for the planner.

    Raises
    ------
    InfeasibleProblemError
        A hole no allowed arm length passes (with the clearance margin), naming it.
    """
    centers = np.array([w.center_m for w in scenario.waypoints], dtype=float).reshape(-1, 3)
    hole = np.array([w.radius_m for w in scenario.waypoints], dtype=float)
    margin = np.full(hole.size, float(clearance_margin_m))
    if clip_margin:
        arm = vehicle.arm_length_min_m if morphing else fixed_arm
        room = np.maximum(hole - arm - r_floor_m - 1e-9, 0.0)
        small = np.flatnonzero(room < margin - 1e-6)
        for i in small:
            log.warning("waypoint %d (hole %.3f m) leaves %.1f mm of play: its clearance margin is %.1f mm instead "
                        "of %.1f mm", i, hole[i], 1e3 * room[i], 1e3 * room[i], 1e3 * margin[i])
        margin = np.minimum(margin, room)
    eff = hole - margin
    if morphing:
        r_max = eff - vehicle.arm_length_min_m
        r_min = np.maximum(eff - vehicle.arm_length_max_m, r_floor_m)
        need, arm_txt = vehicle.arm_length_min_m, f"the shortest arm {vehicle.arm_length_min_m:g} m"
    else:
        r_max = eff - fixed_arm
        r_min = r_max.copy()
        need, arm_txt = fixed_arm, f"the fixed arm {fixed_arm:g} m"
    bad = np.flatnonzero(r_max < r_floor_m - 1e-12)
    if bad.size:
        i = int(bad[0])
        raise InfeasibleProblemError(
            f"waypoint {i} (centre ({', '.join(f'{c:g}' for c in centers[i])}), hole radius {hole[i]:g} m) is impassable "
            f"with {arm_txt}: hole - arm - clearance margin = {r_max[i]:.4f} m < r_floor {r_floor_m:g} m "
            f"(needs a hole of at least {need + r_floor_m + clearance_margin_m:.4f} m)"
            + (f"; {bad.size} of {hole.size} waypoints are impassable" if bad.size > 1 else ""))
    r_min = np.minimum(r_min, r_max)
    return GateSet(centers, eff, hole, r_min, r_max)
