"""File output helpers: atomic files, single output files morphquad can recognise as its own,
JSON of numpy values.  Output folders (``--out``) are :mod:`morphquad.outputs`.

Files get the permissions the user's umask allows (not 0600).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from morphquad.errors import OutputError

OWNED_HEADER = "# written by morphquad (sha256 of the lines below: "
"""First line of a single output file morphquad writes (``-o``): it names the hash of the rest,
so that a rerun overwrites the file only while it is unchanged."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], object]) -> Path:
    """Call ``write(fh)`` on a temporary binary file, flush it to disk and rename it onto ``path``.

    A failure never leaves a partial file at ``path``; the file gets ``0666 & ~umask``.

    Raises
    ------
    OutputError
        The file cannot be written (read-only location, disk full, ...).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # a short temporary name: a legal long file name must not become an illegal one
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:40]}.", suffix=".tmp")
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Atomically write UTF-8 text."""
    return atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def _body_hash(body: str) -> str:
    return hashlib.sha256(body.encode("utf-8")).hexdigest()


def owned_text(body: str) -> str:
    """``body`` behind the :data:`OWNED_HEADER` line that lets morphquad recognise the file later."""
    return f"{OWNED_HEADER}{_body_hash(body)})\n{body}"


def is_owned_file(path: str | Path) -> bool:
    """True when ``path`` is a file :func:`owned_text` wrote and nobody changed since."""
    p = Path(path)
    try:
        if p.is_symlink() or not p.is_file() or p.stat().st_size > 50_000_000:
            return False
        text = p.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    head, sep, body = text.partition("\n")
    return bool(sep) and head == f"{OWNED_HEADER}{_body_hash(body)})"


def check_output_file(path: str | Path, *, option: str = "-o") -> Path:
    """Refuse an output file path that cannot be written, before any work is done.

    An existing file is replaced only when morphquad wrote it (:func:`owned_text`) and it is
    unchanged since; any other file is the user's and is never overwritten.

    Raises
    ------
    OutputError
        The path is a folder, a file morphquad did not write (or one edited since), a name too long,
        or its folder cannot be created or written.
    """
    p = Path(path)
    try:
        if p.is_dir():
            raise OutputError(f"{option} {p}: is a folder; give a file name")
        if p.exists() or p.is_symlink():
            if not is_owned_file(p):
                raise OutputError(
                    f"{option} {p}: exists and morphquad did not write it (or it was edited since); "
                    "it is never overwritten: choose another name or move it away"
                )
            if not os.access(p, os.W_OK):
                raise OutputError(f"{option} {p}: exists and is not writable")
        parent = p.absolute().parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError(f"{option} {p}: cannot create files in {parent} (permission denied or read-only)")
        name_max = os.pathconf(parent, "PC_NAME_MAX") if hasattr(os, "pathconf") else 255
    except OSError as exc:
        raise OutputError(f"{option} {p}: {exc.strerror or exc}") from None
    if any(len(os.fsencode(part)) > name_max for part in p.absolute().parts[1:]):
        raise OutputError(f"{option} {p}: a name in it is longer than this file system allows ({name_max} bytes)")
    return p


def _jsonable(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def to_json(obj: Any) -> str:
    """JSON text of nested dicts/lists/arrays (non-finite numbers become null)."""
    return json.dumps(_jsonable(obj), indent=2)


def compact_toml(text: str) -> str:
    """``tomli_w`` output with arrays of numbers (and arrays of such arrays) on one line each,
    for files people read (the values are untouched)."""
    import re

    flat = re.compile(r"\[\s*\n((?:\s*[-+0-9.eEinfa]+,\s*\n)+)\s*\]")
    inner = re.compile(r"\[\s*\n((?:\s*\[[^\[\]\n]*\],\s*\n)+)\s*\]")

    def one_line(m: re.Match) -> str:
        items = [x.strip().rstrip(",") for x in m.group(1).strip().splitlines()]
        return "[" + ", ".join(items) + "]"

    return inner.sub(one_line, flat.sub(one_line, text))
