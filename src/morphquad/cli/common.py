"""CLI plumbing: consoles, error-to-exit-code mapping, JSON output."""

from __future__ import annotations

import contextlib
import json
import math
from typing import Any

import numpy as np
import typer
from rich.console import Console

from morphquad.errors import MorphquadError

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


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def to_json(obj: Any) -> str:
    """JSON text of nested dicts/lists/arrays (non-finite numbers become null)."""
    return json.dumps(_jsonable(obj), indent=2)


def print_json(obj: Any) -> None:
    """Exactly one JSON object on standard output."""
    typer.echo(to_json(obj))
