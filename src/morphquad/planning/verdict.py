"""The gate part of a plan's verdict: how the planned frame passes every crossing.

The frame is checked with the planned attitude and arm length at each crossing time
(:meth:`~morphquad.scenarios.crossings.Crossing.clearance_m`), the same test the flown check uses.
"""

from __future__ import annotations

import numpy as np

from morphquad.flatness.map import FlatnessOptions, flat_state
from morphquad.model.params import VehicleParams
from morphquad.model.rotation import quat_to_rotmat
from morphquad.planning.constraints import ConstraintCheck
from morphquad.planning.polynomial import PolyTrajectory
from morphquad.planning.result import WaypointPass
from morphquad.scenarios.crossings import Crossing

CLEARANCE_TOLERANCE_M = 1e-6
"""Largest negative clearance the verdict accepts (a ball's map is exact; a gate's frame fit is
held by the optimiser to its clearance margin, typically 1 mm, well inside this)."""


def crossing_passes(
    traj: PolyTrajectory,
    vehicle: VehicleParams,
    flatness: FlatnessOptions | None,
    items: tuple[Crossing, ...],
    times_s: np.ndarray,
    *,
    point_model: bool = False,
    passes: bool = True,
) -> tuple[tuple[WaypointPass, ...], ConstraintCheck]:
    """The :class:`WaypointPass` of every crossing at its planned time, and the ``gate_clearance``
    check (``excess`` = the worst negative clearance, m).

    ``point_model`` judges the centre only (TOGT's model, ``PlannerOptions.point_gates``): the
    reach is 0 instead of the arm length plus the frame margin.  ``passes=False`` gives the check
    alone (and no passes): the planner's checks between its rounds."""
    times_s = np.asarray(times_s, dtype=float)
    flat = traj.sample(times_s)
    st = flat_state(vehicle, flat, flatness)
    z = quat_to_rotmat(st.quaternion_wxyz)[:, :, 2]
    fm = 0.0 if point_model else float(vehicle.frame_margin_m)
    out = []
    worst = -np.inf
    for k, c in enumerate(items):
        p, ell = flat.position_m[k], float(flat.arm_length_m[k])
        clear = float(c.clearance_m(p, z[k], [0.0 if point_model else ell], fm)[0])
        worst = max(worst, -clear)
        if not passes:
            continue
        dist = float(np.linalg.norm(p - c.center_m))
        if c.is_ball:
            allowed = float(c.radius_m - (0.0 if point_model else ell) - fm)
            used = dist / allowed if allowed > 0 else float("inf")
        else:
            allowed = used = float("nan")
        tilt, bank = (float(a[0]) for a in c.attitude_deg(z[k]))
        out.append(
            WaypointPass(
                k,
                float(times_s[k]),
                p,
                ell,
                c.center_m,
                c.radius_m,
                dist,
                allowed,
                clear,
                used,
                waypoint=c.waypoint,
                section=c.section,
                shape=c.shape,
                tilt_to_normal_deg=tilt,
                bank_in_plane_deg=bank,
                crossing=c,
            )
        )
    if not items:
        worst = 0.0
    return tuple(out), ConstraintCheck("gate_clearance", "m", 0.0, -worst, worst, worst, CLEARANCE_TOLERANCE_M)
