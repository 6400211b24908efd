"""Shared command-line flags: help texts, caps and the option objects they build (validated).

Imported by the command modules; light (typer only at the top), so usage errors answer fast.
"""

from __future__ import annotations

import math
from typing import Any

from morphquad.cli.common import check

PLAN_FILES = (
    "plan.json",
    "trajectory.csv",
    "plan.npz",
    "plan.mcap",
    "interactive_3d.html",
    "trajectory_3d.png",
    "top_view.png",
    "arm_length.png",
    "dynamics.png",
    "gates.png",
)
"""What ``plan --out`` writes (checked against the folder before planning; the commit checks again)."""
FLIGHT_FILES = (
    "flight.json",
    "flight.csv",
    "flight.npz",
    "flight.mcap",
    "interactive_3d.html",
    "position.png",
    "outer_outputs.png",
    "attitude.png",
    "torques.png",
    "arm_rotors.png",
    "flight_top_view.png",
)
"""What ``track --out`` writes beside the plan's files."""
DEMO_FILES = (*PLAN_FILES, *FLIGHT_FILES, "summary.json", "summary.md")
REPRODUCE_FILES = ("report.md", "report.html", "interactive_3d.html")

MAX_RATE_HZ = 1000.0
"""Cap on ``--rate`` (trajectory.csv rows per second); 1 kHz is the simulator's rate."""

REFINE_HELP = "least pieces per segment of the refinement (1-16)"
PENALTY_HELP = "constraint handling: alm (augmented Lagrangian) or smoothed-l1 (eq. 15 literally)"
FAST_HELP = "one-shot plan (one piece per segment), no refinement: quicker, slower laps"
CLEARANCE_HELP = "kept between the frame and every hole, m (default: 0.001, or the scenario's [limits])"
POINT_GATES_HELP = (
    "TOGT's point model: only the centre must pass each ball or gate opening (for like-for-like "
    "comparisons with TOGT-Planner); default: the whole frame at the planned attitude"
)


MAX_DISTURBANCE_MPS2 = 50.0
"""Cap on ``--disturbance`` (5 g per axis): beyond it no multirotor flies, and the flight would only
measure the divergence detector."""


MAX_TILT_HELP = (
    "the controller's tilt bound, deg (default: improved the vehicle's capability, at most 80; paper "
    "the paper's pi/5 = 36); a plan made for tracking stays below it"
)


def planner_options(
    *,
    rigid: bool = False,
    arm_length: float | None = None,
    fast: bool = False,
    refine_pieces: int = 3,
    penalty: str = "alm",
    minco_order: int = 4,
    clearance_margin: float | None = None,
    point_gates: bool = False,
) -> Any:
    """The :class:`~morphquad.planning.options.PlannerOptions` of the CLI flags (validated)."""
    from morphquad.planning.options import PlannerOptions

    check(arm_length is None or rigid, "--arm-length only applies to a rigid plan (add --rigid)")
    kw: dict[str, Any] = dict(
        rigid=rigid,
        arm_length_m=arm_length,
        two_stage=not fast,
        minco_order=minco_order,
        penalty=penalty,
        refine_pieces=refine_pieces,
        point_gates=point_gates,
    )
    if clearance_margin is not None:
        kw["clearance_margin_m"] = clearance_margin
    try:
        return PlannerOptions.from_mapping(kw)
    except Exception as exc:
        from morphquad.errors import OptionsError

        if isinstance(exc, OptionsError):
            flag = {
                "refine_pieces": "--refine-pieces",
                "clearance_margin_m": "--clearance-margin",
                "arm_length_m": "--arm-length",
            }
            msg = str(exc)
            for k, v in flag.items():
                msg = msg.replace(k, v)
            raise OptionsError(msg) from None
        raise


def controller_options(kind: str, max_tilt_deg: float | None) -> Any:
    """:class:`~morphquad.control.ControllerOptions` of the ``--controller`` / ``--max-tilt`` flags."""
    from morphquad.control import ControllerOptions

    if max_tilt_deg is None:
        return ControllerOptions(kind=kind)
    check(
        math.isfinite(max_tilt_deg) and 5 <= max_tilt_deg <= 80,
        f"--max-tilt must be in [5, 80] deg, got {max_tilt_deg:g}",
    )
    return ControllerOptions(kind=kind, tilt_max_rad=math.radians(max_tilt_deg))


def check_flight_flags(seed: int, disturbance: float) -> None:
    """Refuse a negative ``--seed`` or a ``--disturbance`` outside [0, MAX_DISTURBANCE_MPS2]."""
    check(seed >= 0, f"--seed must be an integer >= 0, got {seed}")
    check(
        math.isfinite(disturbance) and 0 <= disturbance <= MAX_DISTURBANCE_MPS2,
        f"--disturbance must be in [0, {MAX_DISTURBANCE_MPS2:g}] m/s^2, got {disturbance:g}",
    )
