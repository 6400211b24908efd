"""File output helpers: atomic files and atomic output folders, JSON of numpy values.

An output folder (``--out``) is checked before any work starts (:func:`check_output_dir`), then
written as a whole (:class:`OutputDir`): every file goes into a staging folder beside the target,
is flushed to disk, and the staging folder is renamed onto the target only when everything was
written.  A failure, a full disk or Ctrl-C leaves the previous contents (or nothing) -- never a
half-written folder.  Files get the permissions the user's umask allows (not 0600).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from morphquad.errors import OutputError

MARKER = ".morphquad-output"
"""File marking a folder morphquad wrote (so a rerun may replace it)."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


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
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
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


def check_output_dir(path: str | Path, *, option: str = "--out") -> Path:
    """Refuse an output folder that cannot be used, before any work is done.

    Accepted: a path that does not exist yet (its nearest existing parent a writable folder), an
    empty folder, or a folder morphquad wrote before (it will be replaced as a whole).

    Raises
    ------
    OutputError
        Naming the option, the path and why.
    """
    p = Path(path)
    if p.exists() or p.is_symlink():
        if not p.is_dir():
            raise OutputError(f"{option} {p}: exists and is not a folder")
        entries = [e.name for e in p.iterdir()]
        if entries and MARKER not in entries:
            raise OutputError(
                f"{option} {p}: the folder holds other files ({', '.join(sorted(entries)[:3])}"
                f"{', ...' if len(entries) > 3 else ''}); choose a new or empty folder"
            )
        parent = p.resolve().parent
    else:
        parent = p.absolute().parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir():
            raise OutputError(f"{option} {p}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {p}: cannot create files in {parent} (permission denied or read-only)")
    return p


def check_output_file(path: str | Path, *, option: str = "-o") -> Path:
    """Refuse an output file path that cannot be written, before any work is done.

    Raises
    ------
    OutputError
        The path is a folder, or its folder cannot be created or written.
    """
    p = Path(path)
    if p.is_dir():
        raise OutputError(f"{option} {p}: is a folder; give a file name")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputError(f"{option} {p}: exists and is not writable")
    parent = p.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {p}: cannot create files in {parent} (permission denied or read-only)")
    return p


class OutputDir:
    """Write an output folder as a whole: ``with OutputDir(path) as staging: ...``.

    Files are written into ``staging`` (a hidden folder beside ``path``); on a clean exit they are
    flushed to disk and the folder replaces ``path``; on any exception (including Ctrl-C) the
    staging folder is removed and ``path`` is left as it was.
    """

    def __init__(self, path: str | Path, *, option: str = "--out"):
        self.path = check_output_dir(path, option=option)
        self.staging: Path | None = None

    def __enter__(self) -> Path:
        target = self.path.absolute()
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            self.staging = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp"))
        except OSError as exc:
            raise OutputError(f"cannot create {self.path}: {exc.strerror or exc}") from None
        (self.staging / MARKER).write_text("written by morphquad; a rerun may replace this folder\n")
        return self.staging

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        staging = self.staging
        assert staging is not None
        if exc_type is not None:
            shutil.rmtree(staging, ignore_errors=True)
            return
        target = self.path.absolute()
        old: Path | None = None
        try:
            for f in staging.rglob("*"):
                if f.is_file():
                    with open(f, "rb") as fh:
                        os.fsync(fh.fileno())
            os.chmod(staging, 0o777 & ~_umask())
            if target.exists():
                old = target.with_name(f".{target.name}.old-{os.getpid()}")
                os.replace(target, old)
            os.replace(staging, target)
            _fsync_dir(target.parent)
        except OSError as exc:
            if old is not None and not target.exists():
                os.replace(old, target)
            shutil.rmtree(staging, ignore_errors=True)
            raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        except BaseException:
            if old is not None and not target.exists():
                os.replace(old, target)
            shutil.rmtree(staging, ignore_errors=True)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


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
