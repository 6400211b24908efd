"""A self-contained interactive 3-D view (plotly, its JavaScript embedded: opens offline, no
server): gates and balls, the planned path coloured by arm length, the flown path, the frame
disc at every planned crossing and the frame drawn along the flight (or the plan) at its arm
length and attitude.  Written as ``interactive_3d.html`` by ``plan --out``, ``track --out``,
``demo`` and ``reproduce``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from morphquad.io_utils import atomic_write_text
from morphquad.model.rotation import quat_to_rotmat

FRAMES_ALONG = 40
"""At most this many frames are drawn along the path (at least 4 arm spans apart)."""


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


def interactive_html(plan, flight=None) -> str:
    """The view as one HTML document with plotly.js embedded (works offline)."""
    fig = interactive_figure(plan, flight)
    return fig.to_html(
        full_html=True, include_plotlyjs=True, div_id="morphquad-3d", config={"displaylogo": False, "responsive": True}
    )


def write_interactive_html(path: str | Path, plan, flight=None) -> Path:
    """Write :func:`interactive_html` atomically to ``path``."""
    return atomic_write_text(path, interactive_html(plan, flight))
