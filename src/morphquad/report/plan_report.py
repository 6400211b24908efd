"""Plan outputs: JSON summary, trajectory CSV, reloadable ``plan.npz`` and the figures."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from morphquad.flatness.map import flat_state
from morphquad.io_utils import atomic_write_text, to_json
from morphquad.model.params import VehicleParams
from morphquad.model.presets import RPM_TO_RADPS
from morphquad.planning.plan_file import StoredMap, load_trajectory, save_plan_npz
from morphquad.planning.polynomial import PolyTrajectory
from morphquad.planning.result import PlanResult, PlanStatus
from morphquad.report.figures import new_3d_figure, new_figure, save_figure, styled
from morphquad.report.trajectory_csv import trajectory_table, write_trajectory_csv


def plan_summary(result: PlanResult, *, scenario=None, options=None) -> dict:
    """The ``plan --json`` object (see the CLI documentation), with its provenance."""
    from morphquad.provenance import provenance

    return {
        "scenario": result.scenario_name,
        "vehicle": result.vehicle.name,
        "mode": result.mode,
        "gate_model": "point" if result.point_gates else "frame",
        "lap_time_s": result.lap_time_s,
        "path_length_m": result.path_length_m,
        "arm_length_m": {"min": result.arm_length_min_m, "max": result.arm_length_max_m},
        "waypoints": [
            {
                "index": w.index,
                "waypoint": w.waypoint,
                "section": w.section,
                "shape": w.shape,
                "time_s": w.time_s,
                "position_m": w.position_m,
                "arm_length_m": w.arm_length_m,
                "clearance_m": w.clearance_m,
                "tilt_to_normal_deg": w.tilt_to_normal_deg,
                "bank_in_plane_deg": w.bank_in_plane_deg,
                "radius_used_fraction": w.radius_used_fraction,
                "allowed_offset_m": w.allowed_m,
            }
            for w in result.waypoints
        ],
        "max_excess": result.max_excess,
        "limits": {
            c.name: {
                "limit": c.limit,
                "worst": c.worst,
                "unit": c.unit,
                "tolerance": c.tolerance,
                "satisfied": c.satisfied,
            }
            for c in result.checks
        },
        "violated": [c.name for c in result.violated],
        "feasible": result.feasible,
        "status": result.status.value,
        "iterations": result.iterations,
        "evaluations": result.evaluations,
        "wall_time_s": result.wall_time_s,
        "extra_limits": result.limits.describe(),
        "stages": [
            {
                "pieces_per_segment": s.pieces_per_segment,
                "weight": s.weight_scale,
                "iterations": s.iterations,
                "lap_time_s": s.lap_time_s,
                "optimizer_status": s.optimizer_status,
                "max_sampled_violation": s.max_sampled_violation,
                "num_pieces": s.num_pieces,
            }
            for s in result.stages
        ],
        "map": None if result.map_clearance is None else map_summary(result),
        "provenance": provenance(vehicle=result.vehicle, scenario=scenario, planner_options=options),
    }


def clearance_summary(c) -> dict:
    """A :class:`~morphquad.maps.verdict.MapClearance` as JSON fields (m, s)."""
    return {
        "distance_m": c.distance_m,
        "margin_m": c.margin_m,
        "bounds_m": c.bounds_m,
        "time_s": c.time_s,
        "position_m": c.position_m,
        "nearest_point_m": c.nearest_point_m,
        "ok": c.ok,
    }


def map_summary(result: PlanResult) -> dict:
    """The ``map`` object of ``plan --json``: the frame's clearance from the raw points, the
    wall time of each stage (s), the corridor's size."""
    corridor, stages = result.corridor, result.map_stages
    assert stages is not None  # a map plan
    return {
        "clearance": clearance_summary(result.map_clearance),
        "stages_s": dataclasses.asdict(stages) | {"total_s": stages.total_s},
        "points": int(len(corridor.index.points_m)),
        "polytopes": len(corridor.polytopes),
        "legs": list(corridor.legs),
        "route_m": corridor.route_m,
        "ball_radius_m": corridor.ball_radius_m,
    }


def plan_table(result: PlanResult, rate_hz: float = 200.0) -> np.ndarray:
    """Trajectory table sampled at ``rate_hz`` (the CSV rows)."""
    traj = result.trajectory
    t = np.arange(0.0, traj.duration_s, 1.0 / rate_hz)
    t = np.append(t, traj.duration_s) if t[-1] < traj.duration_s - 1e-9 else t
    flat = traj.sample(t)
    st = flat_state(result.vehicle, flat, result.flatness)
    return trajectory_table(
        t,
        flat.position_m,
        flat.velocity_mps,
        st.quaternion_wxyz,
        st.body_rate_radps,
        flat.acceleration_mps2,
        st.body_acc_radps2,
        st.rotor_thrust_n,
        flat.jerk_mps3,
        flat.snap_mps4,
        flat.arm_length_m,
        flat.arm_rate_mps,
        flat.arm_acc_mps2,
        st.servo_angle_rad,
    )


def load_plan_npz(path: str | Path) -> PolyTrajectory:
    """The trajectory of a ``plan.npz`` (:func:`morphquad.planning.plan_file.load_trajectory`)."""
    return load_trajectory(path)


def load_plan(path: str | Path, vehicle: VehicleParams | None = None) -> PlanResult:
    """A :class:`PlanResult` from a ``plan.npz`` (or the folder holding it), ready to fly.

    The file is read and checked by :func:`~morphquad.planning.plan_file.read_plan`.  The vehicle
    is the one stored in it (every parameter; a plan made from a vehicle file needs no
    ``--vehicle`` again) unless ``vehicle`` is given, which must be able to have the plan's arm
    lengths (:func:`~morphquad.planning.plan_file.check_vehicle_fits`).  The dense checks are not
    stored (``checks`` is empty) but the verdict is.  A plan through a map gets its stored map
    back as ``map_check`` (the raw points, bounds and clearance), so its flight is checked
    against the map as a flight of the scenario is.

    Raises
    ------
    InputFileError
        Not a plan file, an array that is not what morphquad writes, or a vehicle that cannot fly it.
    """
    from morphquad.planning.plan_file import check_vehicle_fits, read_plan
    from morphquad.planning.problem.check import crossing_passes

    stored = read_plan(path)
    traj = stored.trajectory
    grid = np.linspace(0, traj.duration_s, 4000)
    dense = traj.derivatives(grid, 1)
    arm_min, arm_max = float(dense[0, :, 3].min()), float(dense[0, :, 3].max())
    if vehicle is not None:
        check_vehicle_fits(str(stored.path), stored.vehicle, vehicle, arm_min, arm_max)
    v = vehicle if vehicle is not None else stored.vehicle
    passes, _ = crossing_passes(
        traj, v, stored.flatness, stored.crossings, stored.waypoint_times_s, point_model=stored.point_gates
    )
    return PlanResult(
        scenario_name=stored.scenario_name,
        vehicle=v,
        mode=stored.mode,
        trajectory=traj,
        lap_time_s=traj.duration_s,
        path_length_m=float(np.trapezoid(np.linalg.norm(dense[1, :, :3], axis=1), grid)),
        arm_length_min_m=arm_min,
        arm_length_max_m=arm_max,
        waypoints=tuple(passes),
        checks=(),
        status=PlanStatus(stored.status),
        iterations=0,
        evaluations=0,
        wall_time_s=0.0,
        limits=stored.limits,
        flatness=stored.flatness,
        point_gates=stored.point_gates,
        map_check=None if stored.map is None else _map_check(stored.map, v),
    )


def _map_check(stored_map: StoredMap, vehicle: VehicleParams):
    """The :class:`~morphquad.planning.problem.corridor.MapCheck` of a plan file's map."""
    from morphquad.maps.grid import PointIndex
    from morphquad.planning.problem.corridor import MapCheck

    index = PointIndex.build(stored_map.points_m, stored_map.bounds_m)
    return MapCheck(
        index, stored_map.bounds_m, vehicle.frame_margin_m, vehicle.frame_thickness_m, stored_map.clearance_m
    )


def _frame_cross(ax, p, ell, yaw=0.0, **kw):
    for ang in (0.0, np.pi / 2):
        d = ell * np.array([np.cos(yaw + ang), np.sin(yaw + ang), 0.0])
        ax.plot([p[0] - d[0], p[0] + d[0]], [p[1] - d[1], p[1] + d[1]], [p[2] - d[2], p[2] + d[2]], **kw)


def _body_z(result: PlanResult, times) -> np.ndarray:
    from morphquad.model.rotation import quat_to_rotmat

    st = flat_state(result.vehicle, result.trajectory.sample(np.asarray(times, float)), result.flatness)
    return quat_to_rotmat(st.quaternion_wxyz)[:, :, 2]


@styled
def plot_gate_crossings(result: PlanResult, out_path: str | Path) -> Path | None:
    """One panel per planar-gate crossing, in the gate's own plane (local x up, local y across):
    the opening, the opening shrunk by the gate's margin and the frame's footprint (the disc of
    radius arm + frame margin at the planned attitude, projected on the plane).  None when the
    plan has no planar gate."""
    from morphquad.report.shapes import frame_disc

    rows = [w for w in result.waypoints if w.crossing is not None and not w.crossing.is_ball]
    if not rows:
        return None
    zb = _body_z(result, [w.time_s for w in rows])
    reach = 0.0 if result.point_gates else result.vehicle.frame_margin_m
    cols = min(4, len(rows))
    nrows = (len(rows) + cols - 1) // cols
    fig, ax = new_figure(nrows, cols, width_in=3.2 * cols, height_in=3.3 * nrows)
    for k, w in enumerate(rows):
        a = ax[k // cols, k % cols]
        c = w.crossing
        assert c is not None and c.rotation is not None and c.opening_m is not None  # planar rows only
        r = c.rotation

        def local(pts, c=c, r=r):
            d = np.atleast_2d(pts) - c.center_m
            return d @ r[:, 1], d @ r[:, 0]  # (across, up) as the viewer sees the gate

        ring = np.vstack([c.opening_m, c.opening_m[:1]])
        a.plot(ring[:, 1], ring[:, 0], color="tab:orange", lw=2, label="opening (minus margin_m)")
        if not result.point_gates:
            disc = frame_disc(w.position_m, zb[k], w.arm_length_m + reach)
            y, x = local(disc)
            a.fill(y, x, color="#4fa3e0", alpha=0.45, lw=0)
            a.plot(y, x, color="#1f6fb2", lw=2.0, label="frame footprint")
        y, x = local(w.position_m)
        a.plot(y, x, "k+", ms=8)
        half = 0.6 * max(float(np.ptp(ring[:, 0])), float(np.ptp(ring[:, 1])))
        a.set_xlim(-half, half), a.set_ylim(-half, half), a.set_aspect("equal")
        a.set_title(
            f"{w.label} {w.shape}: arm {w.arm_length_m:.3f} m, bank {w.bank_in_plane_deg:.0f} deg\n"
            f"clearance {1e3 * w.clearance_m:.1f} mm",
            fontsize=8,
        )
        a.set_xlabel("across [m]", fontsize=7), a.set_ylabel("up [m]", fontsize=7)
        if k == 0:
            a.legend(fontsize=6, loc="lower left")
    for k in range(len(rows), nrows * cols):
        ax[k // cols, k % cols].set_visible(False)
    fig.suptitle(f"{result.scenario_name} ({result.mode}): the frame at each gate, seen along the gate's normal")
    return save_figure(fig, Path(out_path))


@styled
def plot_plan(result: PlanResult, out_dir: str | Path, prefix: str = "") -> list[Path]:
    """The paper's Fig. 3 panels and the dynamic limits: returns the written PNG paths."""
    out = Path(out_dir)
    traj, v = result.trajectory, result.vehicle
    t = np.linspace(0.0, traj.duration_s, max(1500, 40 * traj.num_pieces))
    flat = traj.sample(t)
    st = flat_state(v, flat, result.flatness)
    pos = flat.position_m
    paths = []
    title = (
        f"{result.scenario_name} ({result.mode}, vehicle {v.name!r}): {result.lap_time_s:.3f} s, "
        f"{result.path_length_m:.2f} m"
    )
    # 3-D with frame crosses and waypoint circles (paper Fig. 3a)
    fig, ax = new_3d_figure(width_in=8, height_in=6.5)
    ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], color="#4fa3e0", lw=1.5, label="trajectory")
    for tc in np.linspace(0.0, traj.duration_s, 45):
        d = traj.derivatives([tc], 0)[0, 0]
        _frame_cross(ax, d[:3], d[3] * 4.0, color="k", lw=0.8)
    from morphquad.report.shapes import circle, frame_disc, gate_outline

    zb = _body_z(result, [w.time_s for w in result.waypoints]) if result.waypoints else np.zeros((0, 3))
    for k, w in enumerate(result.waypoints):
        vel = traj.derivatives([w.time_s], 1)[1, 0, :3]
        ring = gate_outline(w.crossing, vel) if w.crossing is not None else circle(w.center_m, w.radius_m, vel)
        ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color="tab:orange", lw=2)
        if w.crossing is not None and not w.crossing.is_ball and not result.point_gates:
            disc = frame_disc(w.position_m, zb[k], w.arm_length_m + v.frame_margin_m)
            ax.plot(disc[:, 0], disc[:, 1], disc[:, 2], color="tab:blue", lw=1.2)
    ax.plot([], [], "k-", lw=0.8, label="arm length (x4 scale)")
    ax.plot([], [], color="tab:orange", lw=2, label="waypoints / gates")
    ax.set_xlabel("x [m]"), ax.set_ylabel("y [m]"), ax.set_zlabel("z [m]"), ax.legend(loc="upper left")
    ax.set_title(title)
    paths.append(save_figure(fig, out / f"{prefix}trajectory_3d.png"))
    # top view (paper Fig. 3b / Fig. 2)
    fig, ax = new_figure(1, 1, width_in=7, height_in=6)
    a = ax[0, 0]
    a.plot(pos[:, 0], pos[:, 1], color="#4fa3e0", lw=1.5, label="trajectory")
    for w in result.waypoints:
        if w.crossing is not None and not w.crossing.is_ball:
            ring = gate_outline(w.crossing)
            a.plot(ring[:, 0], ring[:, 1], color="tab:orange")
        else:
            th = np.linspace(0, 2 * np.pi, 60)
            a.plot(w.center_m[0] + w.radius_m * np.cos(th), w.center_m[1] + w.radius_m * np.sin(th), color="tab:orange")
        a.annotate(w.label, w.center_m[:2], textcoords="offset points", xytext=(5, 5), fontsize=8)
    a.set_xlabel("x [m]"), a.set_ylabel("y [m]"), a.axis("equal"), a.set_title("top view: " + title), a.legend()
    paths.append(save_figure(fig, out / f"{prefix}top_view.png"))
    # arm length (paper Fig. 3c)
    fig, ax = new_figure(2, 1, width_in=8, height_in=5.5, sharex=True)
    a = ax[0, 0]
    a.plot(t, flat.arm_length_m, color="tab:blue", label="arm length")
    a.axhline(v.arm_length_min_m, color="gray", ls="--", lw=1, label="bounds")
    a.axhline(v.arm_length_max_m, color="gray", ls="--", lw=1)
    for w in result.waypoints:
        a.plot(w.time_s, w.arm_length_m, "o", color="tab:orange", ms=4)
        if w.shape == "ball":
            a.plot(w.time_s, w.radius_m, "v", color="tab:red", ms=4)
    a.plot([], [], "v", color="tab:red", label="hole radius (balls)")
    a.set_ylabel("arm length [m]"), a.legend(fontsize=7), a.set_title("arm length: " + title)
    a = ax[1, 0]
    if st.servo_angle_rad is not None:
        a.plot(t, st.servo_angle_rad, label="servo angle [rad]")
        a.plot(t, st.servo_rate_radps, label="servo rate [rad/s]", lw=0.8)
        arm = v.arm
        assert arm is not None  # a servo angle means an arm mechanism
        for y in (
            arm.servo_angle_min_rad,
            arm.servo_angle_max_rad,
            arm.servo_rate_max_radps,
            -arm.servo_rate_max_radps,
        ):
            a.axhline(y, color="gray", ls=":", lw=1)
        a.legend(fontsize=7)
    a.set_xlabel("t [s]"), a.set_ylabel("servo")
    paths.append(save_figure(fig, out / f"{prefix}arm_length.png"))
    # speed, tilt and rotor speeds with bounds
    fig, ax = new_figure(3, 1, width_in=8, height_in=7.5, sharex=True)
    speed = np.linalg.norm(flat.velocity_mps, axis=1)
    ax[0, 0].plot(t, speed, color="k")
    if result.limits.max_speed_mps:
        ax[0, 0].axhline(result.limits.max_speed_mps, color="r", ls="--")
    ax[0, 0].set_ylabel("speed [m/s]"), ax[0, 0].set_title("dynamics: " + title)
    ax[1, 0].plot(t, np.degrees(st.tilt_rad), color="tab:purple")
    if result.limits.max_tilt_deg:
        ax[1, 0].axhline(result.limits.max_tilt_deg, color="r", ls="--")
    ax[1, 0].set_ylabel("tilt [deg]")
    rpm = st.rotor_speed_radps / RPM_TO_RADPS
    for j in range(4):
        ax[2, 0].plot(t, rpm[:, j], lw=0.8, label=f"rotor {j + 1}")
    for y in (v.rotor_speed_min_radps, v.rotor_speed_max_radps):
        ax[2, 0].axhline(y / RPM_TO_RADPS, color="r", ls="--", lw=1)
    ax[2, 0].set_ylabel("rotor speed [rpm]"), ax[2, 0].set_xlabel("t [s]"), ax[2, 0].legend(ncol=4, fontsize=7)
    paths.append(save_figure(fig, out / f"{prefix}dynamics.png"))
    gates = plot_gate_crossings(result, out / f"{prefix}gates.png")
    if gates is not None:
        paths.append(gates)
    return paths


def write_plan_outputs(
    result: PlanResult,
    out_dir: str | Path,
    *,
    rate_hz: float = 200.0,
    figures: bool = True,
    summary: dict | None = None,
) -> list[Path]:
    """Write ``plan.json``, ``trajectory.csv``, ``plan.npz``, ``plan.mcap`` (Foxglove),
    ``interactive_3d.html`` and the figures into ``out_dir``."""
    from morphquad.report.interactive import write_interactive_html
    from morphquad.report.mcap_export import write_plan_mcap

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summary or plan_summary(result)
    paths = [
        atomic_write_text(out / "plan.json", to_json(summary) + "\n"),
        write_trajectory_csv(out / "trajectory.csv", plan_table(result, rate_hz)),
        save_plan_npz(result, out / "plan.npz", summary.get("provenance")),
        write_plan_mcap(result, out / "plan.mcap", summary.get("provenance")),
    ]
    if figures:
        paths += plot_plan(result, out)
        paths.append(write_interactive_html(out / "interactive_3d.html", result))
    return paths
