"""``morphquad import-togt RACE.yaml [-o SCENARIO.toml]``: convert a TOGT-Planner race file
(conventions and the field mapping: :mod:`morphquad.scenarios.togt`)."""

from __future__ import annotations

from pathlib import Path

import typer

from morphquad.cli.common import console, handle_errors, print_json


@handle_errors
def import_togt(
    race: Path = typer.Argument(..., help="TOGT race file (YAML: initState, endState, orders, gates)"),
    output: Path = typer.Option(None, "-o", "--output", help="write the scenario TOML here (default: print it)"),
    name: str = typer.Option(None, "--name", help="scenario name (default: the file's stem)"),
    vehicle: str = typer.Option("cpc", "--vehicle", help="vehicle preset or file the scenario names"),
    min_height: float = typer.Option(
        0.3, "--min-height", help="[limits] min_height_m (TOGT's boundZ), m; negative: none"
    ),
    json_out: bool = typer.Option(False, "--json", help="print exactly one JSON object (a summary)"),
) -> None:
    """Convert a TOGT race track to a morphquad scenario (validated: a bad gate exits 2, named)."""
    import tomli_w

    from morphquad.errors import InputFileError
    from morphquad.io_utils import atomic_write_text, check_output_file, compact_toml, owned_text
    from morphquad.scenarios.loading import validate_mapping
    from morphquad.scenarios.togt import togt_to_mapping

    if output is not None:
        check_output_file(output, option="-o")
    from morphquad.input_files import is_file, read_text

    if not is_file(race):
        raise InputFileError(f"{race}: no such file")
    text = read_text(race)
    mapping = togt_to_mapping(
        text, source=str(race), name=name, vehicle=vehicle, min_height_m=None if min_height < 0 else min_height
    )
    sc = validate_mapping(mapping, str(race)).to_scenario()
    header = (
        f"# Converted by 'morphquad import-togt' from the TOGT-Planner race file {race.name}.\n"
        "# TOGT's margins are baked into the sizes (margin_m = 0); conventions: morphquad.scenarios.togt.\n"
    )
    toml = header + compact_toml(tomli_w.dumps(mapping))
    if output is not None:
        atomic_write_text(output, owned_text(toml))
    summary = {
        "race": str(race),
        "scenario": sc.name,
        "vehicle": sc.vehicle,
        "output": str(output) if output else None,
        "waypoints": [
            {
                "name": w.name,
                "shape": w.kind,
                "center_m": w.center_m.tolist(),
                "tunnel_length_m": w.gate.length_m if w.gate is not None else 0.0,
            }
            for w in sc.waypoints
        ],
    }
    if json_out:
        print_json(summary)
    elif output is None:
        typer.echo(toml, nl=False)
    else:
        with console() as c:
            c.print(f"wrote {output}: {len(sc.waypoints)} waypoints ({', '.join(w.kind for w in sc.waypoints)})")
