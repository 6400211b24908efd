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


@dataclass(frozen=True)
class _Fit:
    """What deciding one crossing needs: the arm range (m), the frame's reach beyond the arm (m),
    the margins and the gate model."""

    arm_min: float
    arm_max: float
    frame_margin: float
    morphing: bool
    fixed_arm: float
    clearance_margin_m: float
    r_floor_m: float
    clip_margin: bool
    point_gates: bool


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
    fit = _Fit(
        arm_min=vehicle.arm_length_min_m if morphing else fixed_arm,
        arm_max=vehicle.arm_length_max_m if morphing else fixed_arm,
        frame_margin=float(vehicle.frame_margin_m),
        morphing=morphing,
        fixed_arm=fixed_arm,
        clearance_margin_m=clearance_margin_m,
        r_floor_m=r_floor_m,
        clip_margin=clip_margin,
        point_gates=point_gates,
    )
    rows: list[dict[str, Any]] = []
    problems: list[tuple[int, str]] = []  # one per impassable crossing; the first is raised, the count told
    items = crossings(scenario)
    for c in items:
        base: dict[str, Any] = dict(
            center=c.center_m, hole=c.radius_m, waypoint=c.waypoint, section=c.section, verts=None, edges=None
        )
        if c.is_ball and point_gates:
            row = _point_ball(c, fit)
        elif c.is_ball:
            row = _ball(c, fit)
        else:
            row = _planar(c, fit)
        if isinstance(row, str):
            problems.append((c.waypoint, row))
        else:
            rows.append(dict(base, **row))
    if problems:
        bad = {wp for wp, _ in problems}
        more = f"; {len(bad)} of {len(scenario.waypoints)} waypoints are impassable" if len(bad) > 1 else ""
        raise InfeasibleProblemError(problems[0][1] + more)
    return _pack(rows, items, fit)


def _point_ball(c: Crossing, fit: _Fit) -> dict[str, Any] | str:
    """TOGT's ball: the centre anywhere within it, the arm at its longest (or why not)."""
    i = c.waypoint
    r = c.radius_m - fit.clearance_margin_m
    if r < fit.r_floor_m:
        return (
            f"waypoint {i} (centre {_fmt(c.center_m)}): radius {c.radius_m:g} m minus the "
            f"clearance margin leaves {r:.4f} m < r_floor {fit.r_floor_m:g} m"
        )
    return dict(kind=BALL, radius=r + fit.arm_max, r_min=r, r_max=r, qsize=3)


def _ball(c: Crossing, fit: _Fit) -> dict[str, Any] | str:
    """A ball the whole frame passes (eqs. 9-11): the range of ``r = delta - l`` (or why none)."""
    i = c.waypoint
    hole = c.radius_m - fit.frame_margin  # the frame reaches frame_margin beyond the arm
    margin = float(fit.clearance_margin_m)
    room = max(hole - fit.arm_min - fit.r_floor_m - 1e-9, 0.0)
    if fit.clip_margin and room < margin - 5e-5:
        log.warning(
            "waypoint %d (hole %.3f m) leaves %.1f mm of play: its clearance margin is %.1f mm instead of %.1f mm",
            i,
            hole,
            1e3 * room,
            1e3 * room,
            1e3 * margin,
        )
        margin = room
    eff = hole - margin
    r_max = eff - fit.arm_min
    r_min = max(eff - fit.arm_max, fit.r_floor_m) if fit.morphing else r_max
    if r_max < fit.r_floor_m - 1e-12:
        need = fit.arm_min + fit.frame_margin + fit.r_floor_m + fit.clearance_margin_m
        arm_txt = f"the shortest arm {fit.arm_min:g} m" if fit.morphing else f"the fixed arm {fit.fixed_arm:g} m"
        return (
            f"waypoint {i} (centre {_fmt(c.center_m)}, hole radius {c.radius_m:g} m) is impassable with "
            f"{arm_txt}: hole - arm - frame margin - clearance margin = {r_max:.4f} m < r_floor "
            f"{fit.r_floor_m:g} m (needs a hole of at least {need:.4f} m)"
        )
    return dict(kind=BALL, radius=eff, r_min=min(r_min, r_max), r_max=r_max, qsize=3)


def _planar(c: Crossing, fit: _Fit) -> dict[str, Any] | str:
    """A planar gate: its opening shrunk by the margins, in world coordinates (or why it is
    impassable)."""
    assert c.opening_m is not None and c.rotation is not None  # a planar crossing
    opening = shrink(c.opening_m, fit.clearance_margin_m)
    if shrink_problem(c.opening_m, fit.clearance_margin_m):
        return (
            f"{c.label} ({c.shape} at {_fmt(c.center_m)}): its margins (the gate's margin_m + "
            f"{fit.clearance_margin_m:g} m clearance) leave no opening"
        )
    if not fit.point_gates:  # the frame's narrowest footprint is a segment of 2 (l + frame margin)
        reach = fit.arm_min + fit.frame_margin
        width = _widest_span(opening)
        if 2.0 * reach > width:
            arm = "the shortest arm" if fit.morphing else "the fixed arm"
            return (
                f"{c.label} ({c.shape} at {_fmt(c.center_m)}) is impassable: the frame spans "
                f"{2 * reach:.3f} m even at knife edge ({arm} {fit.arm_min:g} m + frame margin "
                f"{fit.frame_margin:g} m, twice); the opening's widest span after the margins is {width:.3f} m"
            )
    return dict(
        kind=PLANAR,
        radius=0.0,
        r_min=fit.arm_min,
        r_max=fit.arm_max,
        qsize=opening.shape[0],
        verts=c.center_m + opening @ c.rotation[:, :2].T,
        edges=world_edges(opening, c.rotation),
    )


def _pack(rows: list[dict[str, Any]], items: tuple[Crossing, ...], fit: _Fit) -> GateSet:
    """The :class:`GateSet` of the crossings' rows (planar vertices and edges padded to one size)."""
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
        frame=not fit.point_gates,
        frame_margin_m=fit.frame_margin,
        crossings=items,
    )
