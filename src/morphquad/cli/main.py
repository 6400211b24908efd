"""The ``morphquad`` command line (the only layer that prints or exits)."""

from __future__ import annotations

import typer

from morphquad import __version__
from morphquad.cli import plan as plan_cmd
from morphquad.cli import track as track_cmd
from morphquad.cli import vehicle as vehicle_cmd

app = typer.Typer(name="morphquad", add_completion=False, no_args_is_help=True,
                  help="Time-optimal planning and dual-loop MPC for morphing quadrotors.",
                  pretty_exceptions_enable=False)
app.command("demo")(track_cmd.demo)
app.command("track")(track_cmd.track)
app.command("reproduce")(track_cmd.reproduce_cmd)
app.command("plan")(plan_cmd.plan)
app.command("compare")(plan_cmd.compare)
app.command("scenarios")(plan_cmd.scenarios)
app.command("bound")(plan_cmd.bound)
app.add_typer(vehicle_cmd.app, name="vehicle")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"morphquad {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="print the version and exit")) -> None:
    """Time-optimal planning and dual-loop MPC for morphing quadrotors."""


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":
    main()
