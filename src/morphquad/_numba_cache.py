"""Where numba caches morphquad's compiled kernels, keyed by the kernels' source.

numba's ``cache=True`` checks only the file that defines a function: a kernel that calls a
kernel from another module keeps its cached machine code when only the callee's file changes
(e.g. after ``git pull`` in an editable install), and would silently run the old code.  So the
cache lives in a folder named after a hash of every package module that compiles with numba;
any change there starts a fresh folder (siblings unused for a week are removed).

The folder is ``$NUMBA_CACHE_DIR`` if the user set it, else ``$XDG_CACHE_HOME/morphquad`` or
``~/.cache/morphquad``; if that is not writable numba's default (``__pycache__``) is kept.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path

_STALE_S = 7 * 24 * 3600.0

_PACKAGE = Path(__file__).resolve().parent


def source_key() -> str:
    """Hash of the sources of every module that uses numba (16 hex digits)."""
    digest = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        text = path.read_bytes()
        if b"numba" in text:
            digest.update(path.relative_to(_PACKAGE).as_posix().encode())
            digest.update(text)
    return digest.hexdigest()[:16]


def configure() -> Path | None:
    """Point numba's cache at the keyed folder (call before any kernel module is imported)."""
    import numba

    base = Path(os.environ.get("NUMBA_CACHE_DIR") or
                Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "morphquad")
    target = base / f"morphquad-{source_key()}"
    try:
        target.mkdir(parents=True, exist_ok=True)
        probe = target / ".writable"
        probe.touch()
    except OSError:
        return None
    now = time.time()
    for old in base.glob("morphquad-*"):
        try:
            stale = old != target and old.is_dir() and now - (old / ".writable").stat().st_mtime > _STALE_S
        except OSError:
            stale = False
        if stale:
            shutil.rmtree(old, ignore_errors=True)
    numba.config.CACHE_DIR = str(target)
    return target
