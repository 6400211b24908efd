"""Checks of a planning problem that run before any optimisation, so that a problem no plan can
satisfy is refused with its cause named (exit code 2) instead of failing after the solve."""

from __future__ import annotations

import logging

import numpy as np

from morphquad.errors import InfeasibleProblemError
from morphquad.model.params import VehicleParams
from morphquad.scenarios.schema import Limits, Scenario

log = logging.getLogger(__name__)

LONG_PLAN_PIECES = 400
"""Above this many polynomial pieces a plan is announced as long-running (a warning)."""


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:g}" for x in np.asarray(v, dtype=float)) + ")"


def validate_problem(
    scenario: Scenario,
    vehicle: VehicleParams,
    limits: Limits,
    *,
    max_center_offset_m: np.ndarray,
    pieces: int,
    rotor_floor_n: float | None = None,
    rotor_ceiling_n: float | None = None,
    external_acceleration_mps2=(0.0, 0.0, 0.0),
) -> None:
    """Refuse contradictions between the scenario, the vehicle and the limits.

    Parameters
    ----------
    max_center_offset_m : (n,)
        The largest distance of the vehicle centre from each waypoint centre the gates allow.
    pieces : int
        Polynomial pieces of the final stage (a long plan is announced).
    rotor_floor_n, rotor_ceiling_n : float, optional
        The per-rotor thrust range the plan must keep (with its margins); the start and end
        states must be reachable inside it.
    external_acceleration_mps2 : (3,)
        The environment's steady acceleration the plan assumes.

    Raises
    ------
    InfeasibleProblemError
        Naming the waypoint or boundary, the value and the limit.
    """
    _check_thrust_and_height(scenario, vehicle, limits, max_center_offset_m)
    ext = np.asarray(external_acceleration_mps2, dtype=float)
    for label, b in (("start", scenario.start), ("end", scenario.end)):
        need = vehicle.hover_rotor_thrust_n(ext, b.acceleration_mps2)
        if rotor_floor_n is not None and need < rotor_floor_n:
            raise InfeasibleProblemError(
                f"the {label} state needs {need:.3f} N per rotor, below the planning floor {rotor_floor_n:.3f} N "
                f"(rotor minimum {vehicle.rotor_thrust_min_n:.3f} N plus the floor margin): lower the margin or the "
                f"external acceleration"
            )
        if rotor_ceiling_n is not None and need > rotor_ceiling_n:
            raise InfeasibleProblemError(
                f"the {label} state needs {need:.3f} N per rotor, above the planning ceiling {rotor_ceiling_n:.3f} N"
            )
    if limits.max_speed_mps is not None:
        for label, b in (("start", scenario.start), ("end", scenario.end)):
            s = float(np.linalg.norm(b.velocity_mps))
            if s > limits.max_speed_mps:
                raise InfeasibleProblemError(
                    f"{label} velocity {_fmt(b.velocity_mps)} m/s ({s:.3f} m/s) exceeds "
                    f"limits.max_speed_mps = {limits.max_speed_mps:g} m/s"
                )
    if pieces > LONG_PLAN_PIECES:
        log.warning(
            "this plan has %d polynomial pieces: expect it to take a while (about %.0f s or more)",
            pieces,
            0.02 * pieces,
        )


def _check_thrust_and_height(scenario: Scenario, vehicle: VehicleParams, limits: Limits, max_center_offset_m) -> None:
    """The total-thrust limit against the weight and the rotors' floor; the height limit against
    the boundary states and the highest centre each waypoint allows."""
    weight = vehicle.weight_n
    if limits.max_total_thrust_n is not None:
        if limits.max_total_thrust_n <= weight:
            raise InfeasibleProblemError(
                f"limits.max_total_thrust_n = {limits.max_total_thrust_n:g} N is not above the weight "
                f"m g = {weight:.3f} N of vehicle '{vehicle.name}': it cannot climb or turn"
            )
        floor = 4.0 * vehicle.rotor_thrust_min_n
        if limits.max_total_thrust_n <= floor:
            raise InfeasibleProblemError(
                f"limits.max_total_thrust_n = {limits.max_total_thrust_n:g} N is below the rotors' minimum "
                f"total thrust {floor:.3f} N"
            )
    if limits.min_height_m is not None:
        z0 = limits.min_height_m
        for label, b in (("start", scenario.start), ("end", scenario.end)):
            if b.position_m[2] < z0:
                raise InfeasibleProblemError(
                    f"{label} position {_fmt(b.position_m)} m is below limits.min_height_m = {z0:g} m"
                )
        for i, w in enumerate(scenario.waypoints):
            top = w.center_m[2] + float(max_center_offset_m[i])
            if top < z0:
                raise InfeasibleProblemError(
                    f"waypoint {i} (centre {_fmt(w.center_m)} m) cannot be passed above limits.min_height_m = "
                    f"{z0:g} m: the highest allowed centre position is z = {top:.3f} m"
                )
