"""The ``morphquad`` command line (the only layer that prints or exits).

Commands are registered here; their modules import only typer and click at the top, so
``morphquad --version``, ``--help`` and every usage error answer without loading numpy's
planning stack, numba or matplotlib.
"""

from __future__ import annotations

import typer

from morphquad._version import __version__
from morphquad.cli import demo as demo_cmd
from morphquad.cli import fly as fly_cmd
from morphquad.cli import identify as identify_cmd
from morphquad.cli import plan as plan_cmd
from morphquad.cli import sweep as sweep_cmd
from morphquad.cli import togt as togt_cmd
from morphquad.cli import track as track_cmd
from morphquad.cli import vehicle as vehicle_cmd
from morphquad.cli.common import EXIT_BAD_INPUT, configure_logging, install_signal_handlers, silence_stdout

MAX_NUMBA_THREADS = 1024
"""Cap on ``NUMBA_NUM_THREADS`` (numba starts that many OpenMP threads; 100 000 crash the process)."""

app = typer.Typer(
    name="morphquad",
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
    help="Time-optimal planning and dual-loop MPC for morphing quadrotors.\n\n"
    "Exit codes: 0 success, 2 bad input, 3 infeasible plan or failed flight, 130 interrupted.",
)
app.command("demo")(demo_cmd.demo)
app.command("plan")(plan_cmd.plan)
app.command("track")(track_cmd.track)
app.command("fly")(fly_cmd.fly)
app.command("compare")(plan_cmd.compare)
app.command("scenarios")(plan_cmd.scenarios)
app.command("bound")(plan_cmd.bound)
app.command("reproduce")(demo_cmd.reproduce_cmd)
app.command("identify")(identify_cmd.identify)
app.command("import-togt")(togt_cmd.import_togt)
app.command("sweep")(sweep_cmd.sweep)
app.add_typer(vehicle_cmd.app, name="vehicle")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"morphquad {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="print the version and exit"
    ),
    verbose: int = typer.Option(
        0, "--verbose", "-v", count=True, help="more log output on stderr (-v info, -vv debug and tracebacks)"
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress or warnings on stderr, errors only"),
) -> None:
    """Time-optimal planning and dual-loop MPC for morphing quadrotors."""
    configure_logging(verbose, quiet)


def environment_problem(env: dict[str, str]) -> str | None:
    """Why the environment cannot work (checked before numba loads), or None."""
    raw = env.get("NUMBA_NUM_THREADS")
    if raw is None or raw.strip() == "":
        return None
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if not 1 <= n <= MAX_NUMBA_THREADS:
        return f"NUMBA_NUM_THREADS must be a whole number in [1, {MAX_NUMBA_THREADS}], got {raw!r}"
    return None


def main() -> None:
    """Console-script entry point (exit codes: see the module docstring of :mod:`morphquad.cli.common`)."""
    import os
    import sys

    from morphquad.cli.common import interrupted_exit

    problem = environment_problem(dict(os.environ))
    if problem:
        sys.stderr.write(f"error: {problem}\n")
        raise SystemExit(EXIT_BAD_INPUT)
    install_signal_handlers()
    code = 0
    try:
        app()
    except KeyboardInterrupt as exc:  # outside a command (argument parsing, imports)
        code = interrupted_exit(exc, "nothing was written")
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except OSError as exc:  # writing --version or --help failed
        silence_stdout()
        if not isinstance(exc, BrokenPipeError):
            sys.stderr.write(f"error: cannot write to standard output: {exc.strerror or exc}\n")
            code = EXIT_BAD_INPUT
    try:
        sys.stdout.flush()
    except OSError as exc:  # stdout on a full device or a closed pipe
        silence_stdout()
        if not isinstance(exc, BrokenPipeError):
            sys.stderr.write(f"error: cannot write to standard output: {exc.strerror or exc}\n")
            code = code or EXIT_BAD_INPUT
    raise SystemExit(code)


if __name__ == "__main__":
    main()
