"""``morphquad vehicle show``: parameters with units, derived figures and assumptions."""

from __future__ import annotations

from typing import Any

import typer
from rich.table import Table

from morphquad.cli.common import print_json, stdout, user_errors
from morphquad.model.allocation import torque_bounds_nm
from morphquad.model.params import VehicleParams
from morphquad.model.presets import RPM_TO_RADPS
from morphquad.model.vehicle_file import load_vehicle

app = typer.Typer(help="Inspect vehicle presets and files.", no_args_is_help=True)


def vehicle_rows(v: VehicleParams) -> list[tuple[str, Any, str]]:
    """(name, value, unit) for every parameter of ``v``."""
    rows = [
        ("mass", v.mass_kg, "kg"),
        ("arm length min", v.arm_length_min_m, "m"),
        ("arm length max", v.arm_length_max_m, "m"),
        ("inertia base (xx, yy, zz)", list(v.inertia_base_kgm2), "kg m^2"),
        ("inertia arm coeff (of l^2)", list(v.inertia_arm_kg), "kg"),
        ("thrust coeff k_T", v.thrust_coeff_n_per_radps2, "N/(rad/s)^2"),
        ("moment coeff k_M", v.moment_coeff_nm_per_radps2, "N m/(rad/s)^2"),
        ("rotor speed min", v.rotor_speed_min_radps, "rad/s"),
        ("rotor speed max", v.rotor_speed_max_radps, "rad/s"),
        ("motor time constant", v.motor_time_constant_s, "s"),
        ("rotor inertia", v.rotor_inertia_kgm2, "kg m^2"),
        ("linear drag", v.drag_coeff_per_s, "1/s"),
        ("max body rate", list(v.max_body_rate_radps) if v.max_body_rate_radps else None, "rad/s"),
    ]
    if v.arm is not None:
        g, d = v.arm.geometry, v.arm.dynamics
        rows += [
            ("arm geometry lx, lf, ld, lp", [g.lx_m, g.lf_m, g.ld_m, g.lp_m], "m"),
            ("arm dynamics a", d.a_per_s, "1/s"),
            ("arm dynamics b", d.b_per_s2, "1/s^2"),
            ("arm dynamics c", d.c_m_per_rad_s2, "m/(rad s^2)"),
            ("arm dynamics d", d.d_m_per_s2, "m/s^2"),
            ("servo angle range", [v.arm.servo_angle_min_rad, v.arm.servo_angle_max_rad], "rad"),
            ("servo rate max", v.arm.servo_rate_max_radps, "rad/s"),
        ]
    return rows


def vehicle_derived(v: VehicleParams) -> dict[str, Any]:
    """Derived figures: hover speed, thrust-to-weight, inertia and torque authority at the arm ends."""
    out: dict[str, Any] = {
        "hover_rotor_speed_radps": v.hover_rotor_speed_radps,
        "hover_rotor_speed_rpm": v.hover_rotor_speed_radps / RPM_TO_RADPS,
        "rotor_speed_range_rpm": [v.rotor_speed_min_radps / RPM_TO_RADPS, v.rotor_speed_max_radps / RPM_TO_RADPS],
        "thrust_to_weight": v.thrust_to_weight,
        "min_total_thrust_over_weight": 4 * v.rotor_thrust_min_n / v.weight_n,
        "rotor_thrust_range_n": [v.rotor_thrust_min_n, v.rotor_thrust_max_n],
        "inertia_at_arm_min_kgm2": v.inertia_diag_kgm2(v.arm_length_min_m),
        "inertia_at_arm_max_kgm2": v.inertia_diag_kgm2(v.arm_length_max_m),
        "hover_torque_bound_at_arm_min_nm": torque_bounds_nm(v, v.weight_n, v.arm_length_min_m),
        "hover_torque_bound_at_arm_max_nm": torque_bounds_nm(v, v.weight_n, v.arm_length_max_m),
    }
    if v.arm is not None:
        d = v.arm.dynamics
        out["arm_natural_frequency_radps"] = d.natural_frequency_radps
        out["arm_damping_ratio"] = d.damping_ratio
    return out


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, (list, tuple)) or hasattr(x, "tolist"):
        return "(" + ", ".join(_fmt(float(y)) for y in list(x)) + ")"
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


@app.command("show")
def show(name_or_file: str = typer.Argument(..., metavar="NAME|FILE", help="preset name or vehicle TOML"),
         json_out: bool = typer.Option(False, "--json", help="print one JSON object")) -> None:
    """Print a preset's or a file's parameters with units, derived figures and assumptions."""
    with user_errors():
        v = load_vehicle(name_or_file)
    derived = vehicle_derived(v)
    if json_out:
        print_json({"name": v.name, "rigid": v.is_rigid,
                    "parameters": {n: {"value": val, "unit": u} for n, val, u in vehicle_rows(v)},
                    "derived": derived, "assumptions": list(v.assumptions)})
        return
    t = Table(title=f"vehicle '{v.name}' ({'rigid' if v.is_rigid else 'morphing'})")
    t.add_column("parameter"), t.add_column("value", justify="right"), t.add_column("unit")
    for n, val, u in vehicle_rows(v):
        t.add_row(n, _fmt(val), u)
    stdout.print(t)
    d = Table(title="derived")
    d.add_column("figure"), d.add_column("value", justify="right")
    for k, val in derived.items():
        d.add_row(k, _fmt(val))
    stdout.print(d)
    stdout.print("[bold]assumptions[/]")
    for a in v.assumptions:
        stdout.print(f"  - {a}", highlight=False)
