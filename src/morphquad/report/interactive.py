"""A self-contained interactive 3-D view (plotly, its JavaScript embedded: opens offline, no
server): gates and balls, the planned path coloured by arm length, the flown path, the frame
disc at every planned crossing and the frame drawn along the flight (or the plan) at its arm
length and attitude.  A plan through a map adds the raw points (at most :data:`MAP_POINTS_SHOWN`
of them, a seeded random subset, so the page stays a few MB), the corridor's polytopes (their
edges), the front end's route and the frame's disc at its closest approach to the points (the
plan's, or the flight's) with the segment to the nearest point.  Written as
``interactive_3d.html`` by ``plan --out``, ``track --out``, ``demo`` and ``reproduce``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from morphquad.io_utils import atomic_write_text
from morphquad.model.rotation import quat_to_rotmat

FRAMES_ALONG = 40
"""At most this many frames are drawn along the path (at least 4 arm spans apart)."""
MAP_POINTS_SHOWN = 20_000
"""At most this many of a map's raw points are drawn (about 0.3 MB of the page)."""


def _xyz(points: np.ndarray) -> dict:
    p = np.asarray(points, float)
    return {"x": p[:, 0], "y": p[:, 1], "z": p[:, 2]}


def _segments(polylines: list[np.ndarray]) -> np.ndarray:
    """Many polylines as one trace (NaN-separated)."""
    out = []
    for pl in polylines:
        out.append(np.asarray(pl, float))
        out.append(np.full((1, 3), np.nan))
    return np.vstack(out) if out else np.zeros((0, 3))


def _frame_lines(p, rot, arm_m, rotor_r):
    from morphquad.report.shapes import circle

    lines = []
    for d in (rot[:, 0], rot[:, 1], -rot[:, 0], -rot[:, 1]):
        tip = p + arm_m * d
        lines.append(np.vstack([p, tip]))
        lines.append(circle(tip, rotor_r, rot[:, 2], 16))
    return lines


def interactive_figure(plan, flight=None):
    """The plotly ``Figure`` (see the module docstring)."""
    import plotly.graph_objects as go

    from morphquad.flatness.map import flat_state
    from morphquad.report.shapes import circle, frame_disc, gate_outline

    traj, v = plan.trajectory, plan.vehicle
    t = np.linspace(0.0, traj.duration_s, max(600, 30 * traj.num_pieces))
    flat = traj.sample(t)
    fig = go.Figure()
    fig.add_trace(
        go.Scatter3d(
            **_xyz(flat.position_m),
            mode="lines",
            name="plan (colour: arm length, m)",
            line={
                "width": 6,
                "color": flat.arm_length_m,
                "colorscale": "Viridis",
                "colorbar": {"title": "arm [m]", "len": 0.5},
            },
            hovertext=[f"t {a:.2f} s, arm {b:.3f} m" for a, b in zip(t, flat.arm_length_m, strict=True)],
            hoverinfo="text",
        )
    )
    rings, discs = [], []
    times = [w.time_s for w in plan.waypoints]
    zb = quat_to_rotmat(flat_state(v, traj.sample(times), plan.flatness).quaternion_wxyz)[:, :, 2] if times else []
    for k, w in enumerate(plan.waypoints):
        vel = traj.derivatives([w.time_s], 1)[1, 0, :3]
        rings.append(gate_outline(w.crossing, vel) if w.crossing is not None else circle(w.center_m, w.radius_m, vel))
        discs.append(frame_disc(w.position_m, zb[k], w.arm_length_m + v.frame_margin_m))
    fig.add_trace(
        go.Scatter3d(
            **_xyz(_segments(rings)),
            mode="lines",
            name="gates / balls",
            line={"width": 5, "color": "orange"},
            hoverinfo="skip",
        )
    )
    fig.add_trace(
        go.Scatter3d(
            **_xyz(_segments(discs)),
            mode="lines",
            name="planned frame at each crossing",
            line={"width": 3, "color": "crimson"},
            hoverinfo="skip",
        )
    )
    if plan.corridor is not None:
        _map_traces(fig, plan, flight)
    span = 8.0 * v.arm_length_max_m
    n_frames = int(np.clip(plan.path_length_m / span, 4, FRAMES_ALONG))
    if flight is not None:
        log = flight.log
        fig.add_trace(
            go.Scatter3d(
                **_xyz(log.position_m),
                mode="lines",
                name="flown",
                line={"width": 3, "color": "black", "dash": "dash"},
                hoverinfo="skip",
            )
        )
        tt = np.linspace(0.0, log.time_s[-1], n_frames)
        idx = np.clip(np.searchsorted(log.time_s, tt), 0, log.time_s.size - 1)
        pos, rots, arms = log.position_m[idx], quat_to_rotmat(log.quaternion_wxyz[idx]), log.arm_length_m[idx]
        label = "flown frame (arms, rotors)"
    else:
        tt = np.linspace(0.0, traj.duration_s, n_frames)
        f2 = traj.sample(tt)
        pos, rots = f2.position_m, quat_to_rotmat(flat_state(v, f2, plan.flatness).quaternion_wxyz)
        arms = f2.arm_length_m
        label = "planned frame (arms, rotors)"
    lines = []
    for k in range(pos.shape[0]):
        lines += _frame_lines(pos[k], rots[k], float(arms[k]), 0.3 * v.arm_length_min_m)
    fig.add_trace(
        go.Scatter3d(
            **_xyz(_segments(lines)),
            mode="lines",
            name=label,
            line={"width": 2, "color": "steelblue"},
            hoverinfo="skip",
        )
    )
    title = f"{plan.scenario_name} ({plan.mode}, vehicle {v.name!r}): {plan.lap_time_s:.3f} s"
    if flight is not None:
        title += f"; flown RMSE {100 * flight.metrics.position_rmse_m:.2f} cm"
    fig.update_layout(
        title=title,
        scene={"aspectmode": "data", "xaxis_title": "x [m]", "yaxis_title": "y [m]", "zaxis_title": "z [m] (up)"},
        legend={"x": 0.0, "y": 1.0},
        margin={"l": 0, "r": 0, "t": 40, "b": 0},
    )
    return fig


def _map_traces(fig, plan, flight) -> None:
    """The map's points, the corridor, the route and the closest approach (module docstring)."""
    import plotly.graph_objects as go

    from morphquad.report.shapes import decimated, frame_disc, polytope_edges

    corridor = plan.corridor
    pts = corridor.index.points_m
    shown = decimated(pts, MAP_POINTS_SHOWN).astype(np.float32)
    fig.add_trace(
        go.Scatter3d(
            **_xyz(shown),
            mode="markers",
            name=f"map points ({len(shown)} of {len(pts)})",
            marker={"size": 1.5, "color": "dimgray", "opacity": 0.5},
            hoverinfo="skip",
        )
    )
    edges = [e for poly in corridor.polytopes for e in polytope_edges(poly.halfspaces)]
    fig.add_trace(
        go.Scatter3d(
            **_xyz(_segments(edges)),
            mode="lines",
            name=f"corridor ({len(corridor.polytopes)} polytopes)",
            line={"width": 1, "color": "seagreen"},
            opacity=0.6,
            hoverinfo="skip",
            visible="legendonly" if len(corridor.polytopes) > 60 else True,
        )
    )
    fig.add_trace(
        go.Scatter3d(**_xyz(corridor.route_m), mode="lines", name="front-end route", line={"width": 2, "color": "gray"})
    )
    c = plan.map_clearance if flight is None or flight.map_clearance is None else flight.map_clearance.at_steps
    if c is None:
        return
    if flight is None:
        z, arm = _planned_frame(plan, c.time_s)
    else:
        k = int(np.argmin(np.abs(flight.log.time_s - c.time_s)))
        z = quat_to_rotmat(flight.log.quaternion_wxyz[k : k + 1])[0, :, 2]
        arm = float(flight.log.arm_length_m[k])
    lines = [frame_disc(c.position_m, z, arm + plan.vehicle.frame_margin_m)]
    if not np.isnan(c.nearest_point_m).any():
        lines.append(np.vstack([c.position_m, c.nearest_point_m]))
    fig.add_trace(
        go.Scatter3d(
            **_xyz(_segments(lines)),
            mode="lines",
            name=f"closest approach: {c.distance_m * 1e3:.1f} mm at t = {c.time_s:.2f} s",
            line={"width": 5, "color": "red"},
            hoverinfo="skip",
        )
    )


def _planned_frame(plan, time_s: float) -> tuple[np.ndarray, float]:
    """The planned body z axis (3,) and arm length (m) at ``time_s``."""
    from morphquad.flatness.map import flat_state

    flat = plan.trajectory.sample(np.array([time_s]))
    q = flat_state(plan.vehicle, flat, plan.flatness).quaternion_wxyz
    return quat_to_rotmat(q)[0, :, 2], float(flat.arm_length_m[0])


def interactive_html(plan, flight=None) -> str:
    """The view as one HTML document with plotly.js embedded (works offline)."""
    fig = interactive_figure(plan, flight)
    return fig.to_html(
        full_html=True, include_plotlyjs=True, div_id="morphquad-3d", config={"displaylogo": False, "responsive": True}
    )


def write_interactive_html(path: str | Path, plan, flight=None) -> Path:
    """Write :func:`interactive_html` atomically to ``path``."""
    return atomic_write_text(path, interactive_html(plan, flight))
