"""``morphquad vehicle show``: parameters with units, derived figures and assumptions."""

from __future__ import annotations

from typing import Any

import typer

from morphquad.cli.common import console, handle_errors, print_json, styled

app = typer.Typer(help="Inspect vehicle presets and files.", no_args_is_help=True, rich_markup_mode=None)


def vehicle_derived(v: Any) -> dict[str, Any]:
    """Derived figures: hover speed, thrust-to-weight, inertia and torque authority at the arm ends."""
    from morphquad.model.allocation import torque_bounds_nm
    from morphquad.model.presets import RPM_TO_RADPS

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
@handle_errors
def show(
    name_or_file: str = typer.Argument(..., metavar="NAME|FILE", help="preset name or vehicle file (.toml/.json)"),
    json_out: bool = typer.Option(False, "--json", help="print the complete vehicle file as JSON (loads back)"),
    toml_out: bool = typer.Option(False, "--toml", help="print the complete vehicle file as TOML (loads back)"),
    derived: bool = typer.Option(False, "--derived", help="with --json: wrap as {vehicle, derived}"),
) -> None:
    """Print a vehicle's parameters with units, derived figures and assumptions.

    --json and --toml print a complete vehicle file (field names as a vehicle file uses them):
    save it, edit it and pass it to --vehicle.
    """
    from rich.table import Table

    from morphquad.model.schema import rows
    from morphquad.model.vehicle_file import load_vehicle, vehicle_to_mapping, vehicle_toml

    v = load_vehicle(name_or_file)
    if toml_out:
        typer.echo(vehicle_toml(v), nl=False)
        return
    if json_out:
        mapping = vehicle_to_mapping(v)
        print_json({"vehicle": mapping, "derived": vehicle_derived(v)} if derived else mapping)
        return
    t = Table(title=f"vehicle '{v.name}' ({'rigid' if v.is_rigid else 'morphing'})")
    t.add_column("field")
    t.add_column("value", justify="right")
    t.add_column("unit")
    t.add_column("meaning")
    for n, val, unit, doc in rows(v):
        if n in ("name", "assumptions"):
            continue
        t.add_row(n, _fmt(val), unit, doc)
    d = Table(title="derived")
    d.add_column("figure")
    d.add_column("value", justify="right")
    for k, val in vehicle_derived(v).items():
        d.add_row(k, _fmt(val))
    with console() as c:
        c.print(t)
        c.print(d)
        c.print(styled("assumptions", "bold"))
        for a in v.assumptions:
            c.print(f"  - {a}")
