"""``morphquad identify arm|drag LOG.csv``: fit model terms from a flight log and write a vehicle
file with the fitted values.

Log format (CSV with a header; columns matched by name, others ignored; ``flight.csv`` written by
``track --out`` has all of them)::

    arm:   t, servo_angle, arm_length                                  (s, rad, m)
    drag:  t, v_x, v_y, v_z, q_w, q_x, q_y, q_z, u_1, u_2, u_3, u_4   (s, m/s world, body->world
           [, a_lin_x, a_lin_y, a_lin_z]                               quaternion, per-rotor thrust N,
                                                                       m/s^2 world; optional)
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path

import typer

from morphquad.cli.common import console, handle_errors, print_json


class What(str, Enum):
    """What to identify."""

    arm = "arm"
    drag = "drag"


@handle_errors
def identify(
    what: What = typer.Argument(..., help="arm (eq. 4 dynamics) or drag (linear and quadratic drag, lift)"),
    log: Path = typer.Argument(
        ..., help="the flight log: a CSV (flight.csv of 'track --out', or your own), a PX4 ULog or a ROS 2 bag"
    ),
    vehicle: str = typer.Option("morphing", "--vehicle", help="the vehicle the fit starts from (preset or file)"),
    output: Path = typer.Option(None, "-o", "--output", help="write the vehicle file with the fitted values (TOML)"),
    json_out: bool = typer.Option(False, "--json", help="print exactly one JSON object"),
) -> None:
    """Fit the arm dynamics (eq. 4) or the aerodynamic terms from a flight log; report the fit quality."""
    from morphquad.errors import InputFileError
    from morphquad.io_utils import atomic_write_text, check_output_file, owned_text
    from morphquad.model.vehicle_file import load_vehicle, vehicle_toml

    if output is not None:
        check_output_file(output, option="-o")
    from morphquad.flight_logs import log_format

    kind = log_format(log)  # "ulog", "bag" (a folder) or None (CSV)
    if not (log.is_dir() if kind == "bag" else log.is_file()):
        raise InputFileError(f"{log}: no such file")
    base = load_vehicle(vehicle)
    if what is What.arm:
        import dataclasses

        from morphquad.model.identification import identify_arm_dynamics_csv

        if base.arm is None:
            raise InputFileError(f"vehicle '{base.name}' is rigid: it has no arm to identify")
        if kind is None:
            fit = identify_arm_dynamics_csv(log)
        else:
            from morphquad.flight_logs import fit_arm_log

            fit = fit_arm_log(log)
        d = fit.dynamics
        fitted = dataclasses.replace(
            base,
            arm=dataclasses.replace(base.arm, dynamics=d),
            assumptions=tuple(base.assumptions)
            + (
                f"arm dynamics identified from {log.name}: a={d.a_per_s:.4g}, b={d.b_per_s2:.4g}, "
                f"c={d.c_m_per_rad_s2:.4g}, d={d.d_m_per_s2:.4g} (R^2 {fit.r_squared:.4f})",
            ),
        )
        result = {
            "what": "arm",
            "log": str(log),
            "samples": fit.num_samples,
            "r_squared": fit.r_squared,
            "residual_rms_m": fit.residual_rms_m,
            "fitted": {
                "a_per_s": d.a_per_s,
                "b_per_s2": d.b_per_s2,
                "c_m_per_rad_s2": d.c_m_per_rad_s2,
                "d_m_per_s2": d.d_m_per_s2,
                "natural_frequency_radps": d.natural_frequency_radps,
                "damping_ratio": d.damping_ratio,
            },
        }
    else:
        from morphquad.model.aero_identification import identify_aero_csv

        if kind is None:
            aero = identify_aero_csv(log, base)
        else:
            from morphquad.flight_logs import fit_drag_log

            aero = fit_drag_log(log, base)
        fitted = aero.apply(base)
        result = {
            "what": "drag",
            "log": str(log),
            "samples": aero.num_samples,
            "r_squared": aero.r_squared,
            "residual_rms_mps2": aero.residual_rms_mps2,
            "max_speed_mps": aero.max_speed_mps,
            "fitted": {
                "drag_coeff_per_s": aero.drag_coeff_per_s,
                "drag_quadratic_per_m": aero.drag_quadratic_per_m,
                "translational_lift_n_per_mps2": aero.translational_lift_n_per_mps2,
            },
            "std_errors": aero.std_errors.tolist(),
            "bias_mps2": aero.bias_mps2.tolist(),
        }
    if output is not None:
        atomic_write_text(output, owned_text(vehicle_toml(fitted)))
        result["vehicle_file"] = str(output)
    if json_out:
        print_json(result)
        return
    from rich.table import Table

    t = Table(title=f"identified {what.value} from {log.name} ({result['samples']} samples)")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    values: dict[str, float] = result["fitted"]  # type: ignore[assignment]
    for k, v in values.items():
        t.add_row(k, f"{v:.6g}")
    t.add_row("R^2", f"{result['r_squared']:.4f}")
    for k in ("residual_rms_m", "residual_rms_mps2", "max_speed_mps"):
        if k in result:
            t.add_row(k, f"{result[k]:.4g}")
    with console() as c:
        c.print(t)
        if output is not None:
            c.print(f"vehicle file written to {output}")
