"""The waypoints as the planner sees them: one *crossing* per ball or planar gate (a tunnel gives
one per section), with the decision-variable maps that keep the crossing point inside, and the
frame-fit data of planar gates.  A crossing no allowed arm length can pass is refused, named.

* Ball (paper eqs. 9-11): the centre passes within ``r = delta - l`` of the ball's centre,
  ``r`` in ``[r_min, r_max]`` through eq. (11)'s sigmoid.
* Planar gate: the crossing point lies on the gate's plane inside its opening shrunk by the gate's
  margin and the clearance margin, through the polygon map of :mod:`morphquad.planning.kernels.maps`
  (convex weights of the vertices); the arm length is free in its range (sigmoid).  With the frame
  model the frame (a disc of radius ``l + frame_margin_m`` in the body x-y plane) must fit at the
  crossing: for every edge (outward normal ``u``, offset ``d``),
  ``(p - c) . u + (l + frame_margin) sqrt(1 - (u . z_b)^2) <= d``, enforced as a constraint of
  the optimiser; the point-gate mode (TOGT's model) drops it and keeps the point inside.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from morphquad.errors import InfeasibleProblemError
from morphquad.model.params import VehicleParams
from morphquad.scenarios.crossings import Crossing, crossings
from morphquad.scenarios.geometry import MAX_VERTICES, shrink, shrink_problem, world_edges
from morphquad.scenarios.schema import Scenario

log = logging.getLogger(__name__)

BALL, PLANAR = 0, 1


@dataclass(frozen=True)
class GateSet:
    """The crossings (n rows, in flight order).

    Attributes
    ----------
    kinds : (n,) int             BALL or PLANAR
    centers : (n, 3)             ball centre, or the section's centre on the gate plane, m
    radius : (n,)                ball: hole radius minus the clearance margin; planar: 0
    hole : (n,)                  ball: the true hole radius; planar: the opening's circumradius
    r_min, r_max : (n,)          ball: range of ``r = delta - l`` (eq. 11); planar: the arm range
    qsize : (n,) int             decision variables of the crossing point (3, or the vertex count)
    vertices : (n, V, 3)         planar: the shrunk opening's world vertices (rows past nvert unused)
    edges : (n, V, 4)            planar: world outward edge normals u (3) and offsets d, m
    nvert : (n,) int
    waypoint : (n,) int          the scenario waypoint each crossing belongs to
    section : (n,) int           the section of a tunnel (0 for a plain gate)
    frame : bool                 the frame-fit constraint is in force (False: point gates)
    frame_margin_m : float       the vehicle's frame radius beyond the arm length
    crossings : tuple of Crossing   the scenario's geometry of each row (for the verdict)
    """

    kinds: np.ndarray
    centers: np.ndarray
    radius: np.ndarray
    hole: np.ndarray
    r_min: np.ndarray
    r_max: np.ndarray
    qsize: np.ndarray
    vertices: np.ndarray
    edges: np.ndarray
    nvert: np.ndarray
    waypoint: np.ndarray
    section: np.ndarray
    frame: bool = True
    frame_margin_m: float = 0.0
    crossings: tuple[Crossing, ...] = ()

    @property
    def size(self) -> int:
        """Number of crossings."""
        return int(self.kinds.size)

    @property
    def any_planar(self) -> bool:
        """True when a crossing is a planar gate."""
        return bool(np.any(self.kinds == PLANAR))

    @property
    def qoff(self) -> np.ndarray:
        """Offsets of each crossing's point variables in the packed block, (n + 1,)."""
        return np.concatenate([[0], np.cumsum(self.qsize)]).astype(np.int64)


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:g}" for x in np.asarray(v, dtype=float)) + ")"


def _widest_span(opening: np.ndarray) -> float:
    """The opening's largest width over all in-plane directions (its diameter), m."""
    d = opening[:, None, :] - opening[None, :, :]
    return float(np.sqrt((d**2).sum(axis=2)).max())


def gate_set(
    scenario: Scenario,
    vehicle: VehicleParams,
    *,
    clearance_margin_m: float,
    r_floor_m: float,
    morphing: bool,
    fixed_arm: float,
    clip_margin: bool = False,
    point_gates: bool = False,
) -> GateSet:
    """The crossings of ``scenario`` for the planner (module docstring).

    ``point_gates`` is TOGT's model: a ball is passed by the centre anywhere inside it and a gate
    by the centre inside its opening shrunk by the margins; the frame does not count.

    Raises
    ------
    InfeasibleProblemError
        A ball or gate no allowed arm length (and attitude) can pass, naming it and the numbers.
    """
    arm_min = vehicle.arm_length_min_m if morphing else fixed_arm
    arm_max = vehicle.arm_length_max_m if morphing else fixed_arm
    fm = float(vehicle.frame_margin_m)
    rows: list[dict[str, Any]] = []
    problems: list[tuple[int, str]] = []  # one per impassable crossing; the first is raised, the count told
    items = crossings(scenario)
    for c in items:
        i = c.waypoint
        base: dict[str, Any] = dict(
            center=c.center_m, hole=c.radius_m, waypoint=i, section=c.section, verts=None, edges=None
        )
        if c.is_ball and point_gates:  # TOGT's ball: the centre anywhere within it, the arm at its longest
            r = c.radius_m - clearance_margin_m
            if r < r_floor_m:
                problems.append(
                    (
                        i,
                        f"waypoint {i} (centre {_fmt(c.center_m)}): radius {c.radius_m:g} m minus the "
                        f"clearance margin leaves {r:.4f} m < r_floor {r_floor_m:g} m",
                    )
                )
                continue
            rows.append(dict(base, kind=BALL, radius=r + arm_max, r_min=r, r_max=r, qsize=3))
            continue
        if c.is_ball:
            hole = c.radius_m - fm  # the frame reaches frame_margin beyond the arm
            margin = float(clearance_margin_m)
            room = max(hole - arm_min - r_floor_m - 1e-9, 0.0)
            if clip_margin and room < margin - 5e-5:
                log.warning(
                    "waypoint %d (hole %.3f m) leaves %.1f mm of play: its clearance margin is %.1f mm instead "
                    "of %.1f mm",
                    i,
                    hole,
                    1e3 * room,
                    1e3 * room,
                    1e3 * margin,
                )
                margin = room
            eff = hole - margin
            r_max = eff - arm_min
            r_min = max(eff - arm_max, r_floor_m) if morphing else r_max
            if r_max < r_floor_m - 1e-12:
                need = arm_min + fm + r_floor_m + clearance_margin_m
                arm_txt = f"the shortest arm {arm_min:g} m" if morphing else f"the fixed arm {fixed_arm:g} m"
                problems.append(
                    (
                        i,
                        f"waypoint {i} (centre {_fmt(c.center_m)}, hole radius {c.radius_m:g} m) is impassable with "
                        f"{arm_txt}: hole - arm - frame margin - clearance margin = {r_max:.4f} m < r_floor "
                        f"{r_floor_m:g} m (needs a hole of at least {need:.4f} m)",
                    )
                )
                continue
            rows.append(dict(base, kind=BALL, radius=eff, r_min=min(r_min, r_max), r_max=r_max, qsize=3))
            continue
        assert c.opening_m is not None and c.rotation is not None  # a planar crossing
        opening = shrink(c.opening_m, clearance_margin_m)
        if shrink_problem(c.opening_m, clearance_margin_m):
            problems.append(
                (
                    i,
                    f"{c.label} ({c.shape} at {_fmt(c.center_m)}): its margins (the gate's margin_m + "
                    f"{clearance_margin_m:g} m clearance) leave no opening",
                )
            )
            continue
        if not point_gates:  # the frame's narrowest footprint is a segment of 2 (l + frame margin)
            reach = arm_min + fm
            width = _widest_span(opening)
            if 2.0 * reach > width:
                problems.append(
                    (
                        i,
                        f"{c.label} ({c.shape} at {_fmt(c.center_m)}) is impassable: the frame spans "
                        f"{2 * reach:.3f} m even at knife edge ({'the shortest arm' if morphing else 'the fixed arm'} "
                        f"{arm_min:g} m + frame margin {fm:g} m, twice); the opening's widest span after the margins "
                        f"is {width:.3f} m",
                    )
                )
                continue
        verts = c.center_m + opening @ c.rotation[:, :2].T
        rows.append(
            dict(
                base,
                kind=PLANAR,
                radius=0.0,
                r_min=arm_min,
                r_max=arm_max,
                qsize=opening.shape[0],
                verts=verts,
                edges=world_edges(opening, c.rotation),
            )
        )
    if problems:
        bad = {wp for wp, _ in problems}
        more = f"; {len(bad)} of {len(scenario.waypoints)} waypoints are impassable" if len(bad) > 1 else ""
        raise InfeasibleProblemError(problems[0][1] + more)
    n = len(rows)
    vmax = max([MAX_VERTICES] + [r["qsize"] for r in rows if r["kind"] == PLANAR])
    verts = np.zeros((n, vmax, 3))
    edges = np.zeros((n, vmax, 4))
    nvert = np.zeros(n, dtype=np.int64)
    for k, row in enumerate(rows):
        if row["kind"] == PLANAR:
            m = row["qsize"]
            verts[k, :m] = row["verts"]
            edges[k, :m] = row["edges"]
            nvert[k] = m

    def col(key, dtype=float):
        return np.array([r[key] for r in rows], dtype=dtype)

    return GateSet(
        kinds=col("kind", np.int64),
        centers=col("center").reshape(-1, 3),
        radius=col("radius"),
        hole=col("hole"),
        r_min=col("r_min"),
        r_max=col("r_max"),
        qsize=col("qsize", np.int64),
        vertices=verts,
        edges=edges,
        nvert=nvert,
        waypoint=col("waypoint", np.int64),
        section=col("section", np.int64),
        frame=not point_gates,
        frame_margin_m=fm,
        crossings=items,
    )
