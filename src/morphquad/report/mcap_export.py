"""MCAP recordings for Foxglove: ``plan.mcap`` and ``flight.mcap`` (foxglove-sdk writer, a private
:class:`foxglove.Context` per file, so nothing global is touched).

Topics (log times are simulation time from 0, ns):

==================  ======================  =====================================================
topic               schema                  content
==================  ======================  =====================================================
``/scene``          foxglove.SceneUpdate    at t = 0: gates and balls, the planned path (and the
                                            flown one), the frame disc at every planned crossing
``/tf``             foxglove.FrameTransform ``world`` -> ``base_link`` (the flown pose; the
                                            planned pose in ``plan.mcap``), 50 Hz
``/tf_plan``        foxglove.FrameTransform ``world`` -> ``plan_link`` (the planned pose), 50 Hz
``/frame``          foxglove.SceneUpdate    the frame in ``base_link``: four arms at the current
                                            arm length and the rotor discs, 50 Hz
``/state``          JSON                    position, velocity, roll/pitch/yaw, arm length, rotor
                                            speeds (flown and planned), 50 Hz
``/controller``     JSON                    (flight) saturation, QP fallbacks so far, estimation
                                            error, at the controller's outer rate
``/map``            foxglove.PointCloud     (a plan through a map) at t = 0: every raw point the
                                            verdict measured against, ``x y z`` float32 in
                                            ``world``; ``/scene`` then also holds the corridor
                                            (each polytope's edges, a line list), the front
                                            end's route and the closest approach of the frame
==================  ======================  =====================================================

The metadata record ``morphquad`` holds the provenance (version, vehicle, scenario, options,
seeds) as JSON strings.  Coordinates: world z up, quaternions body -> world.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import numpy as np

from morphquad.errors import OutputError
from morphquad.io_utils import to_json
from morphquad.model.rotation import quat_to_euler_zyx, quat_to_rotmat

RATE_HZ = 50.0
_NS = 1_000_000_000


def _ns(t: float) -> int:
    return int(round(float(t) * _NS))


class _Scene:
    """Builders for foxglove messages (imported lazily)."""

    def __init__(self):
        from foxglove import messages

        self.m = messages

    def ts(self, t: float):
        ns = _ns(t)
        return self.m.Timestamp(sec=ns // _NS, nsec=ns % _NS)

    def pose(self, p=(0.0, 0.0, 0.0), q_wxyz=(1.0, 0.0, 0.0, 0.0)):
        m = self.m
        return m.Pose(
            position=m.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=m.Quaternion(w=float(q_wxyz[0]), x=float(q_wxyz[1]), y=float(q_wxyz[2]), z=float(q_wxyz[3])),
        )

    def line(self, points, rgba, thickness=0.02, loop=False):
        m = self.m
        kind = m.LinePrimitiveLineType.LineLoop if loop else m.LinePrimitiveLineType.LineStrip
        return m.LinePrimitive(
            type=kind,
            pose=self.pose(),
            thickness=thickness,
            scale_invariant=False,
            points=[m.Point3(x=float(a), y=float(b), z=float(c)) for a, b, c in np.asarray(points)],
            color=m.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
        )

    def transform(self, t, parent, child, p, q_wxyz):
        m = self.m
        return m.FrameTransform(
            timestamp=self.ts(t),
            parent_frame_id=parent,
            child_frame_id=child,
            translation=m.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
            rotation=m.Quaternion(w=float(q_wxyz[0]), x=float(q_wxyz[1]), y=float(q_wxyz[2]), z=float(q_wxyz[3])),
        )


ORANGE, BLUE, BLACK, RED = (1.0, 0.55, 0.1, 1.0), (0.2, 0.55, 0.9, 1.0), (0.1, 0.1, 0.1, 1.0), (0.85, 0.2, 0.2, 1.0)


def _static_scene(sc: _Scene, plan, flown_position_m=None, closest=None):
    """The ``/scene`` entities: gates, paths, frame discs at the planned crossings; for a plan
    through a map the corridor, the route and the ``closest`` approach (a
    :class:`~morphquad.maps.verdict.MapClearance`: the plan's, or the flight's)."""
    from morphquad.report.shapes import circle, frame_disc, gate_outline

    traj, v = plan.trajectory, plan.vehicle
    t = np.linspace(0.0, traj.duration_s, max(400, 20 * traj.num_pieces))
    planned = traj.sample(t).position_m
    lines = [sc.line(planned, BLUE, 0.03)]
    if flown_position_m is not None:
        lines.append(sc.line(flown_position_m, BLACK, 0.02))
    gates, discs = [], []
    from morphquad.flatness.map import flat_state

    times = [w.time_s for w in plan.waypoints]
    zb = (
        quat_to_rotmat(flat_state(v, traj.sample(times), plan.flatness).quaternion_wxyz)[:, :, 2]
        if times
        else np.zeros((0, 3))
    )
    for k, w in enumerate(plan.waypoints):
        vel = traj.derivatives([w.time_s], 1)[1, 0, :3]
        ring = gate_outline(w.crossing, vel) if w.crossing is not None else circle(w.center_m, w.radius_m, vel)
        gates.append(sc.line(ring, ORANGE, 0.04))
        discs.append(sc.line(frame_disc(w.position_m, zb[k], w.arm_length_m + v.frame_margin_m), RED, 0.01, loop=True))
    m = sc.m
    entities = [
        m.SceneEntity(timestamp=sc.ts(0.0), frame_id="world", id="gates", lines=gates),
        m.SceneEntity(timestamp=sc.ts(0.0), frame_id="world", id="paths", lines=lines),
        m.SceneEntity(timestamp=sc.ts(0.0), frame_id="world", id="planned_frame_at_crossings", lines=discs),
    ]
    if plan.corridor is not None:
        entities.append(
            m.SceneEntity(
                timestamp=sc.ts(0.0), frame_id="world", id="corridor", lines=_corridor_lines(sc, plan, closest)
            )
        )
    return m.SceneUpdate(entities=entities)


GREEN, GREY = (0.2, 0.7, 0.3, 0.8), (0.4, 0.4, 0.4, 1.0)


def _corridor_lines(sc: _Scene, plan, closest) -> list:
    """The corridor's polytopes (their edges, one line list each), the front end's route and the
    segment from the frame's centre to the nearest raw point at the closest approach."""
    from morphquad.report.shapes import polytope_edges

    m = sc.m
    out = []
    for poly in plan.corridor.polytopes:
        edges = polytope_edges(poly.halfspaces)
        pts = [m.Point3(x=float(a), y=float(b), z=float(c)) for e in edges for a, b, c in e]
        out.append(
            m.LinePrimitive(
                type=m.LinePrimitiveLineType.LineList,
                pose=sc.pose(),
                thickness=0.01,
                scale_invariant=False,
                points=pts,
                color=m.Color(r=GREEN[0], g=GREEN[1], b=GREEN[2], a=GREEN[3]),
            )
        )
    out.append(sc.line(plan.corridor.route_m, GREY, 0.015))
    c = closest if closest is not None else plan.map_clearance
    if c is not None and not np.isnan(c.nearest_point_m).any():
        out.append(sc.line(np.vstack([c.position_m, c.nearest_point_m]), RED, 0.02))
    return out


def _log_cloud(ctx, points_m: np.ndarray) -> None:
    """The ``/map`` point cloud (``x y z`` float32, 12 bytes a point, ``world``) at t = 0."""
    from foxglove import messages as m
    from foxglove.channels import PointCloudChannel

    f32 = m.PackedElementFieldNumericType.Float32
    cloud = m.PointCloud(
        timestamp=m.Timestamp(sec=0, nsec=0),
        frame_id="world",
        pose=_Scene().pose(),
        point_stride=12,
        fields=[m.PackedElementField(name=n, offset=4 * k, type=f32) for k, n in enumerate("xyz")],
        data=np.ascontiguousarray(points_m, dtype="<f4").tobytes(),
    )
    PointCloudChannel("/map", context=ctx).log(cloud, log_time=0)


def _frame_entity(sc: _Scene, t: float, arm_m: float, disc: np.ndarray, frame_id: str = "base_link"):
    """The frame in its body frame: arms along +-x, +-y ('+' configuration) and rotor discs
    (``disc`` (N, 3): a rotor's outline about the origin, moved to each arm tip)."""
    lines = []
    for d in ((1, 0), (0, 1), (-1, 0), (0, -1)):
        tip = np.array([d[0] * arm_m, d[1] * arm_m, 0.0])
        lines.append(sc.line([[0.0, 0.0, 0.0], tip], BLACK, 0.015))
        lines.append(sc.line(tip + disc, BLUE, 0.008, loop=True))
    return sc.m.SceneUpdate(entities=[sc.m.SceneEntity(timestamp=sc.ts(t), frame_id=frame_id, id="frame", lines=lines)])


def _state_schema(names: list[str]) -> dict:
    return {"type": "object", "properties": {n: {"type": "number"} for n in names}}


def _write(path: Path, plan, provenance: dict | None, flight=None) -> Path:
    """Write one recording; a failed write (a full disk, a file size limit) raises
    :class:`~morphquad.errors.OutputError` naming ``path`` after the writer is closed (a failure
    while closing too is reported, never raised again)."""
    import foxglove

    ctx = foxglove.Context()
    path = Path(path)
    try:
        writer = foxglove.open_mcap(path, allow_overwrite=True, context=ctx)
    except (OSError, RuntimeError) as exc:
        raise _write_error(path, exc) from None
    try:
        _record(ctx, writer, plan, provenance, flight)
    except BaseException as exc:
        with contextlib.suppress(OSError, RuntimeError):  # the writer refuses every write after a failed one
            writer.close()
        if _is_write_failure(exc):
            raise _write_error(path, exc) from None
        raise
    try:
        writer.close()  # writes the summary and footer: a full disk may show only here
    except (OSError, RuntimeError) as exc:
        raise _write_error(path, exc) from None
    return path


def _is_write_failure(exc: BaseException) -> bool:
    return isinstance(exc, OSError) or (isinstance(exc, RuntimeError) and str(exc).startswith("FoxgloveError"))


def _write_error(path: Path, exc: BaseException) -> OutputError:
    why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc).removeprefix("FoxgloveError: ")
    if "I/O error" in why:
        why += " (is the disk full, or the file larger than allowed?)"
    return OutputError(f"cannot write {path}: {why}")


def _record(ctx, writer, plan, provenance: dict | None, flight) -> None:
    """Log every topic of the recording into ``writer`` (module docstring)."""
    import foxglove
    from foxglove.channels import FrameTransformChannel, SceneUpdateChannel

    from morphquad.flatness.map import flat_state
    from morphquad.report.shapes import circle

    sc = _Scene()
    scene = SceneUpdateChannel("/scene", context=ctx)
    frame = SceneUpdateChannel("/frame", context=ctx)
    tf = FrameTransformChannel("/tf", context=ctx)
    tf_plan = FrameTransformChannel("/tf_plan", context=ctx)
    traj, v = plan.trajectory, plan.vehicle
    end = traj.duration_s if flight is None else float(flight.log.time_s[-1])
    t = np.arange(0.0, end + 1e-9, 1.0 / RATE_HZ)
    ref = traj.sample(np.minimum(t, traj.duration_s))
    st = flat_state(v, ref, plan.flatness)
    q_plan = st.quaternion_wxyz
    flown = None if flight is None else flight.log.position_m
    closest = None if flight is None or flight.map_clearance is None else flight.map_clearance.at_steps
    scene.log(_static_scene(sc, plan, flown, closest), log_time=0)
    if plan.map_check is not None:  # (a stored plan has its map, not its corridor)
        _log_cloud(ctx, plan.map_check.index.points_m)
    names = [
        "t_s",
        "x_m",
        "y_m",
        "z_m",
        "vx_mps",
        "vy_mps",
        "vz_mps",
        "roll_deg",
        "pitch_deg",
        "yaw_deg",
        "arm_length_m",
        "rotor_1_radps",
        "rotor_2_radps",
        "rotor_3_radps",
        "rotor_4_radps",
    ]
    if flight is not None:
        names += ["plan_x_m", "plan_y_m", "plan_z_m", "plan_arm_length_m", "position_error_m"]
    state = foxglove.Channel("/state", schema=_state_schema(names), context=ctx)
    if flight is None:
        pos, vel, quat = ref.position_m, ref.velocity_mps, q_plan
        arm, rotor = ref.arm_length_m, st.rotor_speed_radps
    else:
        log = flight.log
        idx = np.clip(np.searchsorted(log.time_s, t), 0, log.time_s.size - 1)
        pos, vel, quat = log.position_m[idx], log.velocity_mps[idx], log.quaternion_wxyz[idx]
        arm, rotor = log.arm_length_m[idx], log.rotor_speed_radps[idx]
    euler = np.degrees(quat_to_euler_zyx(quat))
    rotor_r = 0.4 * float(np.min(arm)) if arm.size else 0.05
    disc = circle(np.zeros(3), rotor_r, [0.0, 0.0, 1.0], 24)  # the same at every frame
    for k, tk in enumerate(t):
        ns = _ns(tk)
        tf.log(sc.transform(tk, "world", "base_link", pos[k], quat[k]), log_time=ns)
        tf_plan.log(sc.transform(tk, "world", "plan_link", ref.position_m[k], q_plan[k]), log_time=ns)
        frame.log(_frame_entity(sc, tk, float(arm[k]), disc), log_time=ns)
        row = {
            "t_s": float(tk),
            "x_m": pos[k, 0],
            "y_m": pos[k, 1],
            "z_m": pos[k, 2],
            "vx_mps": vel[k, 0],
            "vy_mps": vel[k, 1],
            "vz_mps": vel[k, 2],
            "roll_deg": euler[k, 0],
            "pitch_deg": euler[k, 1],
            "yaw_deg": euler[k, 2],
            "arm_length_m": arm[k],
            "rotor_1_radps": rotor[k, 0],
            "rotor_2_radps": rotor[k, 1],
            "rotor_3_radps": rotor[k, 2],
            "rotor_4_radps": rotor[k, 3],
        }
        if flight is not None:
            row.update(
                {
                    "plan_x_m": ref.position_m[k, 0],
                    "plan_y_m": ref.position_m[k, 1],
                    "plan_z_m": ref.position_m[k, 2],
                    "plan_arm_length_m": ref.arm_length_m[k],
                    "position_error_m": float(np.linalg.norm(pos[k] - ref.position_m[k])),
                }
            )
        state.log({key: float(val) for key, val in row.items()}, log_time=ns)
    if flight is not None:
        _controller_channel(ctx, flight)
    meta = {
        k: (val if isinstance(val, str) else json.dumps(json.loads(to_json(val))))
        for k, val in (provenance or {}).items()
    }
    writer.write_metadata("morphquad", meta)


def _controller_channel(ctx, flight) -> None:
    import foxglove

    arr = flight.trace.arrays()
    names = ["t_s", "saturated", "outer_us", "estimation_position_error_m"]
    ch = foxglove.Channel("/controller", schema=_state_schema(names), context=ctx)
    t_in = arr.get("inner_time_s", np.zeros(0))
    sat = arr.get("saturated", np.zeros(0)).astype(float)
    est = flight.estimates
    log = flight.log
    dt = log.time_s[1] - log.time_s[0] if log.time_s.size > 1 else 1e-3
    step = max(1, int(round((1.0 / RATE_HZ) / max(np.median(np.diff(t_in)) if t_in.size > 1 else dt, 1e-6))))
    outer_t, outer_us = arr.get("outer_time_s", np.zeros(0)), arr.get("outer_us", np.zeros(0))
    for k in range(0, t_in.size, step):
        tk = float(t_in[k])
        j = int(np.clip(np.searchsorted(outer_t, tk), 0, max(outer_t.size - 1, 0)))
        e = int(np.clip(np.searchsorted(est.time_s, tk), 0, max(est.time_s.size - 1, 0)))
        i = int(np.clip(np.rint(tk / dt), 0, log.time_s.size - 1))
        err = float(np.linalg.norm(est.position_m[e] - log.position_m[i])) if est.time_s.size else 0.0
        ch.log(
            {
                "t_s": tk,
                "saturated": float(sat[k]) if sat.size > k else 0.0,
                "outer_us": float(outer_us[j]) if outer_us.size else 0.0,
                "estimation_position_error_m": err,
            },
            log_time=_ns(tk),
        )


def write_plan_mcap(plan, path: str | Path, provenance: dict | None = None) -> Path:
    """``plan.mcap``: the plan's scene, pose and state over time (module docstring)."""
    return _write(Path(path), plan, provenance)


def write_flight_mcap(flight, path: str | Path, provenance: dict | None = None) -> Path:
    """``flight.mcap``: the flight against its plan (module docstring)."""
    return _write(Path(path), flight.plan, provenance, flight)
