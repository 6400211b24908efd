"""CLI plumbing: consoles, error-to-exit-code mapping, JSON output."""

from __future__ import annotations

import contextlib
from typing import Any

import typer
from rich.console import Console

from morphquad.errors import MorphquadError
from morphquad.io_utils import to_json

stdout = Console()
stderr = Console(stderr=True)

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_INFEASIBLE = 3


@contextlib.contextmanager
def user_errors():
    """Turn the library's typed errors into a one-line message and exit code 2 (no traceback)."""
    try:
        yield
    except MorphquadError as exc:
        stderr.print(f"[bold red]error:[/] {exc}", highlight=False, markup=True)
        raise typer.Exit(EXIT_BAD_INPUT) from None


def print_json(obj: Any) -> None:
    """Exactly one JSON object on standard output."""
    typer.echo(to_json(obj))
