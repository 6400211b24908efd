"""The ``morphquad`` command the whole-process benchmarks time (shared by ``startup.py`` and ``peers.py``).

The console script pip installed beside this interpreter (what a virtual environment puts on
``PATH``), not whatever ``morphquad`` resolves to first: a pyenv shim is a bash script that
re-resolves the interpreter and adds 0.1-0.3 s to every call on its own.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path


def morphquad_command() -> list[str]:
    """The argv head that runs the installed CLI."""
    beside = Path(sys.executable).parent / "morphquad"
    if beside.is_file():
        return [str(beside)]
    exe = shutil.which("morphquad")
    return [exe] if exe else [sys.executable, "-m", "morphquad.cli.main"]
