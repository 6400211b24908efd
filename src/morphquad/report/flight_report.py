"""Flight outputs: the paper's Fig. 4/5 style figures, the flown log as CSV and ``.npz``, summaries."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from morphquad.io_utils import atomic_write_text, to_json
from morphquad.model.presets import RPM_TO_RADPS
from morphquad.model.rotation import quat_to_euler_zyx
from morphquad.report.figures import new_figure, save_figure, styled
from morphquad.report.trajectory_csv import trajectory_table, write_trajectory_csv


def _aero_fit(result) -> dict | None:
    """The estimator's aerodynamic parameters at the end of the flight (None: not fitted)."""
    from morphquad.estimation.aero import parameter_names

    p = result.estimates.aero_parameters
    if p is None or not len(p):
        return None
    return dict(zip(parameter_names(), (float(x) for x in p[-1]), strict=True))


def flight_summary(result, *, scenario=None) -> dict:
    """The ``track --json`` object, with its provenance."""
    from morphquad.model.vehicle_file import vehicle_to_mapping
    from morphquad.provenance import provenance

    m = result.metrics
    opts = result.options
    suite = opts.sensor_suite
    return {
        "scenario": result.plan.scenario_name,
        "vehicle": result.plan.vehicle.name,
        "plant_vehicle": result.plant_vehicle.name,
        "controller": opts.controller.kind,
        "plant": opts.plant,
        "sensors": suite.name,
        "estimator": "truth (ideal sensors)"
        if suite.ideal
        else "error-state Kalman filter (IMU + delayed pose, re-propagated) + disturbance observers",
        "status": result.status.value,
        "passed": result.passed,
        "position_rmse_m": m.position_rmse_m,
        "position_rmse_settled_m": m.position_rmse_settled_m,
        "position_max_error_m": m.position_max_error_m,
        "estimation_rmse": {
            "position_m": m.estimation_position_rmse_m,
            "velocity_mps": m.estimation_velocity_rmse_mps,
            "attitude_rad": m.estimation_attitude_rmse_rad,
            "nis_mean": m.nis_mean,
            "pose_updates_rejected": m.pose_updates_rejected,
        },
        "attitude_rmse_rad": m.attitude_rmse_rad,
        "arm_length_rmse_m": m.arm_length_rmse_m,
        "rotor_saturation_fraction": m.rotor_saturation_fraction,
        "qp_fallbacks": m.qp_fallbacks,
        "controller_step_us": m.controller_step_us,
        "flight_time_s": m.flight_time_s,
        "sim_wall_time_s": m.sim_wall_time_s,
        "real_time_factor": m.flight_time_s / max(m.sim_wall_time_s, 1e-9),
        "rotor_speed_range_radps": [m.min_rotor_speed_radps, m.max_rotor_speed_radps],
        "max_tilt_deg": float(np.degrees(m.max_tilt_rad)),
        "max_servo_rate_radps": m.max_servo_rate_radps,
        "gates": [dataclasses.asdict(g) for g in m.gates],
        "all_gates_passed": m.all_gates_passed,
        "plan_lap_time_s": result.plan.lap_time_s,
        "lap_flown_s": m.lap_flown_s,
        "time_scale_min": m.time_scale_min,
        "aero_fit": _aero_fit(result),
        "plan_limits": result.plan.limits.describe(),
        "disturbance_mps2": opts.disturbance_mps2,
        "seed": opts.seed,
        "initial_offset_m": list(opts.initial_offset_m),
        "plan_external_acceleration_mps2": list(result.plan.flatness.external_acceleration_mps2),
        "initial_disturbance_estimate_mps2": list(opts.initial_disturbance_mps2),
        "map_clearance_m": m.map_clearance_m,
        "map_clearance": None if result.map_clearance is None else _flown_map(result.map_clearance),
        "provenance": provenance(
            vehicle=result.plan.vehicle,
            scenario=scenario,
            flight_options=opts,
            plant_vehicle=vehicle_to_mapping(result.plant_vehicle),
        ),
    }


def _flown_map(c) -> dict:
    """The flight's map check (:class:`~morphquad.flight.map_check.FlownMapClearance`) as JSON."""
    from morphquad.report.plan_report import clearance_summary

    return clearance_summary(c.at_steps) | {
        "collides": c.collides,
        "swept_distance_m": c.swept.distance_m,
        "sweep_m": c.sweep_m,
        "describe": c.describe(),
    }


def flight_table(result) -> np.ndarray:
    """The flown log in the trajectory CSV format (derivatives by finite differences)."""
    log, v = result.log, result.plan.vehicle
    t = log.time_s
    acc = np.gradient(log.velocity_mps, t, axis=0)
    jerk = np.gradient(acc, t, axis=0)
    snap = np.gradient(jerk, t, axis=0)
    rot_acc = np.gradient(log.body_rate_radps, t, axis=0)
    thrust = v.thrust_coeff_n_per_radps2 * log.rotor_speed_radps**2
    servo = log.servo_angle_rad if v.arm is not None else None
    return trajectory_table(
        t,
        log.position_m,
        log.velocity_mps,
        log.quaternion_wxyz,
        log.body_rate_radps,
        acc,
        rot_acc,
        thrust,
        jerk,
        snap,
        log.arm_length_m,
        log.arm_rate_mps,
        np.gradient(log.arm_rate_mps, t),
        servo,
    )


@styled
def plot_flight(result, out_dir: str | Path, prefix: str = "") -> list[Path]:
    """Figures like the paper's Figs. 4 and 5 plus arm, rotors and the flown top view."""
    out = Path(out_dir)
    log, plan, tr = result.log, result.plan, result.trace.arrays()
    v = plan.vehicle
    traj = plan.trajectory
    t = log.time_s
    ref = traj.sample(np.minimum(t, traj.duration_s))
    kind = result.options.controller.kind
    title = f"{plan.scenario_name}, {kind} controller: RMSE {100 * result.metrics.position_rmse_m:.2f} cm"
    paths = []
    # Fig. 4a: position
    fig, ax = new_figure(3, 1, width_in=8, height_in=7, sharex=True)
    for i, lab in enumerate("xyz"):
        ax[i, 0].plot(t, ref.position_m[:, i], "r-", lw=1.5, label="desired")
        ax[i, 0].plot(t, log.position_m[:, i], "k--", lw=1, label="actual")
        ax[i, 0].set_ylabel(f"{lab} [m]")
    ax[0, 0].legend(), ax[0, 0].set_title("position tracking: " + title), ax[2, 0].set_xlabel("t [s]")
    paths.append(save_figure(fig, out / f"{prefix}position.png"))
    # Fig. 4b: outer outputs raw and filtered with bounds
    to = tr["outer_time_s"]
    raw, filt = tr["outer_raw"], tr["outer_filtered"]
    cs = result.options.controller.resolve(v)
    fig, ax = new_figure(3, 1, width_in=8, height_in=7, sharex=True)
    labels = ("phi [rad]", "theta [rad]", "T [N]")
    bounds = (
        (-cs.tilt_max_rad, cs.tilt_max_rad),
        (-cs.tilt_max_rad, cs.tilt_max_rad),
        (0.0, cs.thrust_max_n),
    )
    for i in range(3):
        ax[i, 0].plot(to, raw[:, i], color="#8ecae6", lw=1, label="B-f (unfiltered)")
        ax[i, 0].plot(to, filt[:, i], color="#023e8a", lw=1.2, label="A-f (filtered)")
        for b in bounds[i]:
            ax[i, 0].axhline(b, color="k", ls="--", lw=0.8)
        ax[i, 0].set_ylabel(labels[i])
    ax[0, 0].legend(fontsize=7), ax[0, 0].set_title("outer-loop outputs and constraints"), ax[2, 0].set_xlabel("t [s]")
    paths.append(save_figure(fig, out / f"{prefix}outer_outputs.png"))
    # Fig. 5a: attitude
    ti = tr["inner_time_s"]
    eul = quat_to_euler_zyx(log.quaternion_wxyz)
    des = tr["desired_attitude_rad"]
    fig, ax = new_figure(3, 1, width_in=8, height_in=7, sharex=True)
    for i, lab in enumerate(("phi", "theta", "psi")):
        ax[i, 0].plot(ti, des[:, i], "b-", lw=1.2, label="desired (outer loop)")
        ax[i, 0].plot(t, eul[:, i], "k--", lw=1, label="actual")
        ax[i, 0].set_ylabel(f"{lab} [rad]")
    ax[0, 0].legend(fontsize=7), ax[0, 0].set_title("attitude tracking"), ax[2, 0].set_xlabel("t [s]")
    paths.append(save_figure(fig, out / f"{prefix}attitude.png"))
    # Fig. 5b: torques with their arm-dependent bounds
    tq, tb = tr["torque_nm"], tr["torque_bound_nm"]
    fig, ax = new_figure(3, 1, width_in=8, height_in=7, sharex=True)
    for i in range(3):
        ax[i, 0].plot(ti, tq[:, i], color="tab:orange", lw=1, label="torque")
        ax[i, 0].plot(ti, tb[:, i], "k--", lw=0.8, label="bound (arm- and thrust-dependent)")
        ax[i, 0].plot(ti, -tb[:, i], "k--", lw=0.8)
        ax[i, 0].set_ylabel(f"tau_{i + 1} [N m]")
    ax[0, 0].legend(fontsize=7), ax[0, 0].set_title("inner-loop torques and constraints"), ax[2, 0].set_xlabel("t [s]")
    paths.append(save_figure(fig, out / f"{prefix}torques.png"))
    # arm length and rotor speeds
    fig, ax = new_figure(2, 1, width_in=8, height_in=6, sharex=True)
    ax[0, 0].plot(t, ref.arm_length_m, "r-", label="desired")
    ax[0, 0].plot(t, log.arm_length_m, "k--", label="actual")
    (
        ax[0, 0].axhline(v.arm_length_min_m, color="gray", ls=":"),
        ax[0, 0].axhline(v.arm_length_max_m, color="gray", ls=":"),
    )
    ax[0, 0].set_ylabel("arm length [m]"), ax[0, 0].legend(), ax[0, 0].set_title("arm length and rotor speeds")
    rpm = log.rotor_speed_radps / RPM_TO_RADPS
    for j in range(4):
        ax[1, 0].plot(t, rpm[:, j], lw=0.7, label=f"rotor {j + 1}")
    for y in (v.rotor_speed_min_radps, v.rotor_speed_max_radps):
        ax[1, 0].axhline(y / RPM_TO_RADPS, color="r", ls="--", lw=1)
    ax[1, 0].set_ylabel("rotor speed [rpm]"), ax[1, 0].set_xlabel("t [s]"), ax[1, 0].legend(ncol=4, fontsize=7)
    paths.append(save_figure(fig, out / f"{prefix}arm_rotors.png"))
    # flown top view with gates
    fig, ax = new_figure(1, 1, width_in=7, height_in=6)
    a = ax[0, 0]
    a.plot(ref.position_m[:, 0], ref.position_m[:, 1], "r-", lw=1.2, label="planned")
    a.plot(log.position_m[:, 0], log.position_m[:, 1], "k--", lw=1, label="flown")
    th = np.linspace(0, 2 * np.pi, 60)
    for w, g in zip(plan.waypoints, result.metrics.gates, strict=True):
        if w.crossing is not None and not w.crossing.is_ball:
            ring = w.crossing.world_opening()
            ring = np.vstack([ring, ring[:1]])
            a.plot(ring[:, 0], ring[:, 1], color="tab:orange")
        else:
            a.plot(w.center_m[0] + w.radius_m * np.cos(th), w.center_m[1] + w.radius_m * np.sin(th), color="tab:orange")
        a.annotate(
            f"{w.label}: {1e3 * g.clearance_m:.1f} mm",
            w.center_m[:2],
            textcoords="offset points",
            xytext=(5, 5),
            fontsize=7,
        )
    a.axis("equal"), a.set_xlabel("x [m]"), a.set_ylabel("y [m]"), a.legend(), a.set_title("flown clearance per gate")
    paths.append(save_figure(fig, out / f"{prefix}flight_top_view.png"))
    return paths


def write_flight_outputs(
    result, out_dir: str | Path, *, figures: bool = True, summary: dict | None = None
) -> list[Path]:
    """Write ``flight.json``, ``flight.csv`` (trajectory format), ``flight.npz``, ``flight.mcap``
    (Foxglove), ``interactive_3d.html`` and the figures."""
    from morphquad.report.interactive import write_interactive_html
    from morphquad.report.mcap_export import write_flight_mcap

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summary or flight_summary(result)
    paths = [
        atomic_write_text(out / "flight.json", to_json(summary) + "\n"),
        write_trajectory_csv(out / "flight.csv", flight_table(result)),
        result.log.save_npz(out / "flight.npz"),
        write_flight_mcap(result, out / "flight.mcap", summary.get("provenance")),
    ]
    if figures:
        paths += plot_flight(result, out)
        paths.append(write_interactive_html(out / "interactive_3d.html", result.plan, result))
    return paths
