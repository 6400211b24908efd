"""Sweep files by name (built-ins, package data) or path."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from morphquad.errors import InputFileError
from morphquad.sweep.spec import SweepSpec, parse_sweep

_BUILTIN = resources.files("morphquad.sweep") / "builtin"


def builtin_sweeps() -> list[tuple[str, str]]:
    """``(name, description)`` of every built-in sweep, sorted (read without validating)."""
    out = []
    for p in sorted(_BUILTIN.iterdir(), key=lambda p: p.name):
        if p.name.endswith(".toml"):
            data = tomllib.loads(p.read_text(encoding="utf-8"))
            out.append((p.name[:-5], str(data.get("description", ""))))
    return out


def load_sweep(name_or_path: str | Path) -> SweepSpec:
    """A built-in sweep by name or a sweep TOML by path.

    Raises
    ------
    InputFileError
        Unknown name, unreadable file or a field that fails validation (named).
    """
    text = str(name_or_path)
    names = [n for n, _ in builtin_sweeps()]
    if text in names:
        return parse_sweep((_BUILTIN / f"{text}.toml").read_text(encoding="utf-8"), f"builtin:{text}")
    from morphquad.input_files import is_file, read_text

    path = Path(text)
    if not is_file(path):
        raise InputFileError(f"sweep {text!r} is neither built in ({', '.join(names)}) nor a file")
    return parse_sweep(read_text(path), str(path.resolve()))
