"""Output folders that never lose a user's file: a manifest of what morphquad wrote, staged
writes, an all-or-nothing commit.

The rule (every command with ``--out``):

* morphquad deletes or overwrites only files it can prove it wrote: each output folder holds a
  manifest (:data:`MANIFEST`: every file's relative path, size and SHA-256), and a file counts as
  morphquad's only while it is a regular file of exactly that size and hash.  A file the user
  added, or one of morphquad's files the user edited since, is the user's: it is kept, and a
  command that would have to overwrite it refuses (exit 2, naming the folder and the file).
* An existing folder without a manifest is used only when it is empty.
* Everything is written into a hidden staging folder *inside* the output folder and moved into
  place only when all of it was written; Ctrl-C, SIGTERM, SIGHUP or a failure before that leave
  the folder as it was (and a folder this run created is removed again).  The moves run with
  those signals deferred, so they are not torn by them.
* ``--out`` may be a symbolic link to a folder: the folder it points to is written, the link
  stays.
* ``prune=True`` (a new plan, a new flight from a scenario, the demo) also removes morphquad's
  earlier files that this run did not write again (they describe an earlier run);
  ``prune=False`` (a flight added to a plan folder) only adds and replaces.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import secrets
import shutil
import signal
import stat
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from morphquad.errors import OutputError

MANIFEST = ".morphquad-manifest.json"
"""The manifest file of an output folder (JSON: ``{"morphquad_manifest": 1, "files": {rel: {size, sha256}}}``)."""
LEGACY_MARKER = ".morphquad-output"
"""The marker of folders written by versions without a manifest (they cannot prove their files)."""
STAGING_PREFIX = ".morphquad-staging-"
"""Name prefix of the staging folder inside an output folder while a command writes."""
MAX_ENTRIES = 100_000
"""Files an existing output folder may hold before it is refused (the survey reads every one)."""
_LONGEST_INNER_NAME = 64
"""Room kept for the longest path morphquad writes inside an output folder (staging + file)."""
_DEFERRED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


@dataclass(frozen=True)
class FileRecord:
    """One manifest entry: size in bytes and SHA-256 (hex) of a file morphquad wrote."""

    size: int
    sha256: str


def sha256_file(path: Path) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _record(path: Path) -> FileRecord:
    return FileRecord(path.stat().st_size, sha256_file(path))


def is_verified(path: Path, rec: FileRecord) -> bool:
    """True when ``path`` is a regular file (not a link) with exactly the recorded size and hash."""
    try:
        st = path.lstat()
    except OSError:
        return False
    if not stat.S_ISREG(st.st_mode) or st.st_size != rec.size:
        return False
    try:
        return sha256_file(path) == rec.sha256
    except OSError:
        return False


def read_manifest(folder: Path) -> dict[str, FileRecord] | None:
    """The manifest of ``folder`` (None: there is none).

    Raises
    ------
    OutputError
        The manifest exists but is not one morphquad wrote (damaged or edited).
    """
    p = folder / MANIFEST
    try:
        if not p.is_file():
            return None
        data = json.loads(p.read_text(encoding="utf-8"))
        files = data["files"]
        if data.get("morphquad_manifest") != 1 or not isinstance(files, dict):
            raise ValueError("unknown manifest version")
        out = {}
        for rel, r in files.items():
            if not _safe_rel(rel) or not isinstance(r.get("size"), int) or not isinstance(r.get("sha256"), str):
                raise ValueError(f"bad entry {rel!r}")
            out[rel] = FileRecord(int(r["size"]), str(r["sha256"]))
        return out
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError) as exc:
        raise OutputError(
            f"{folder}: its manifest {MANIFEST} is damaged ({exc}), so morphquad cannot tell its files from "
            "yours; choose a new folder"
        ) from None


def _safe_rel(rel: object) -> bool:
    if not isinstance(rel, str) or not rel or rel.startswith("/") or "\\" in rel or "\x00" in rel:
        return False
    return all(part not in ("", ".", "..") for part in rel.split("/"))


def _write_manifest(folder: Path, files: dict[str, FileRecord]) -> None:
    from morphquad._version import __version__

    text = json.dumps(
        {
            "morphquad_manifest": 1,
            "written_by": f"morphquad {__version__}",
            "note": "the files morphquad wrote here (size, sha256); it replaces only these, unchanged",
            "files": {k: {"size": r.size, "sha256": r.sha256} for k, r in sorted(files.items())},
        },
        indent=1,
    )
    tmp = folder / f"{MANIFEST}.{secrets.token_hex(4)}.tmp"
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, folder / MANIFEST)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def walk_files(folder: Path) -> Iterator[str]:
    """Relative paths (``/``-joined) of every entry below ``folder`` that is not a folder (links
    included, not followed), skipping the manifest and staging folders."""
    stack = [(folder, "")]
    count = 0
    while stack:
        d, prefix = stack.pop()
        with os.scandir(d) as it:
            for e in it:
                if not prefix and (e.name == MANIFEST or e.name.startswith(STAGING_PREFIX)):
                    continue
                count += 1
                if count > MAX_ENTRIES:
                    raise OutputError(f"{folder}: holds more than {MAX_ENTRIES} files; choose a new folder")
                rel = f"{prefix}{e.name}"
                if e.is_dir(follow_symlinks=False):
                    stack.append((Path(e.path), rel + "/"))
                else:
                    yield rel


@dataclass(frozen=True)
class Survey:
    """What an output folder holds before a command writes into it.

    Attributes
    ----------
    target : Path                 the folder written (a symbolic link resolved)
    exists : bool
    ours : dict                   morphquad's files, verified (relative path -> record)
    foreign : tuple of str        every other file (the user's, or morphquad's edited since)
    """

    target: Path
    exists: bool
    ours: dict[str, FileRecord]
    foreign: tuple[str, ...]


def _name_limits(folder: Path) -> tuple[int, int]:
    try:
        return os.pathconf(folder, "PC_NAME_MAX"), os.pathconf(folder, "PC_PATH_MAX")
    except (OSError, ValueError, AttributeError):  # pragma: no cover - platforms without pathconf
        return 255, 4096


def _check_length(p: Path, target: Path, option: str, existing_parent: Path) -> None:
    name_max, path_max = _name_limits(existing_parent)
    for part in target.parts[1:]:
        if len(os.fsencode(part)) > name_max:
            raise OutputError(f"{option} {p}: a name in it is longer than this file system allows ({name_max} bytes)")
    if len(os.fsencode(str(target))) + _LONGEST_INNER_NAME > path_max:
        raise OutputError(
            f"{option} {p}: the path is too long to write files inside it (at most about "
            f"{path_max - _LONGEST_INNER_NAME} bytes)"
        )


def survey_output_dir(path: str | Path, *, option: str = "--out") -> Survey:
    """Check an output folder before any work is done and say what it holds.

    Accepted: a path that does not exist yet (its nearest existing parent a writable folder), an
    empty folder, or a folder with morphquad's manifest (its other files are kept).  A symbolic
    link to a folder stands for that folder.

    Raises
    ------
    OutputError
        Naming the option, the path and why: not a folder, a dangling link, files morphquad did not
        write and no manifest, a damaged manifest, a name too long, no permission.
    """
    p = Path(path)
    try:
        return _survey(p, option)
    except OSError as exc:
        raise OutputError(f"{option} {p}: {exc.strerror or exc}") from None


def _existing_parent(path: Path) -> Path:
    parent = path.parent
    while not os.path.exists(parent):  # os.path swallows ENAMETOOLONG and friends
        parent = parent.parent
    return parent


def _survey(p: Path, option: str) -> Survey:
    lexical = Path(os.path.abspath(p))
    _check_length(p, lexical, option, _existing_parent(lexical))
    if p.is_symlink():
        if not p.exists():
            raise OutputError(f"{option} {p}: is a symbolic link to nothing ({os.readlink(p)})")
        target = p.resolve()
    else:
        target = Path(os.path.abspath(p))
    if not target.exists():
        parent = _existing_parent(target)
        if not parent.is_dir():
            raise OutputError(f"{option} {p}: {parent} is not a folder")
        _check_length(p, target, option, parent)
        if not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError(f"{option} {p}: cannot create files in {parent} (permission denied or read-only)")
        return Survey(target, False, {}, ())
    if not target.is_dir():
        raise OutputError(f"{option} {p}: exists and is not a folder")
    _check_length(p, target, option, target)
    if not os.access(target, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {p}: cannot create files in it (permission denied or read-only)")
    entries = sorted(walk_files(target))
    manifest = read_manifest(target)
    if manifest is None:
        if entries:
            legacy = LEGACY_MARKER in entries
            shown = [e for e in entries if e != LEGACY_MARKER][:3]
            why = (
                "was written by an earlier morphquad that kept no manifest, so it cannot tell its files from yours"
                if legacy
                else f"holds files morphquad did not write ({', '.join(shown)}{', ...' if len(entries) > 3 else ''})"
            )
            raise OutputError(f"{option} {p}: the folder {why}; choose a new or empty folder")
        return Survey(target, True, {}, ())
    ours = {rel: rec for rel, rec in manifest.items() if is_verified(target / rel, rec)}
    foreign = tuple(e for e in entries if e not in ours)
    return Survey(target, True, ours, foreign)


def _conflicts(survey: Survey, names: Iterable[str]) -> list[str]:
    """The names among ``names`` that would overwrite a file that is not morphquad's (or sit
    where a file that is not morphquad's is in the way of a folder)."""
    foreign = set(survey.foreign)
    out = []
    for rel in names:
        parts = rel.split("/")
        prefixes = ["/".join(parts[: k + 1]) for k in range(len(parts) - 1)]
        if rel in foreign or any(pre in foreign for pre in prefixes):
            out.append(rel)
    return out


def _refuse(p: Path, option: str, names: list[str]) -> OutputError:
    return OutputError(
        f"{option} {p}: would overwrite {', '.join(names[:3])}{', ...' if len(names) > 3 else ''}, which "
        "morphquad did not write (or which was edited since); move it away or choose another folder"
    )


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP until the block is done, then deliver the first one that
    arrived (to the handler that was installed).  Outside the main thread: nothing is held."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    old = {}
    for s in _DEFERRED:
        try:
            old[s] = signal.signal(s, lambda signum, frame: pending.append(signum))
        except (ValueError, OSError):  # pragma: no cover
            pass
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if pending:
            first = pending[0]
            handler = old.get(signal.Signals(first))
            if callable(handler):
                handler(first, None)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), first)


class OutputDir:
    """Write an output folder by the rule of the module docstring: ``with OutputDir(path) as staging:``.

    Parameters
    ----------
    path : str or Path
        The ``--out`` folder.
    option : str
        The option named in messages.
    prune : bool
        Remove morphquad's earlier files that this run does not write again.
    expected : iterable of str
        Names the command will (or may) write: refused before any work if a file that is not
        morphquad's has one of them (the commit checks again, exactly).

    Raises
    ------
    OutputError
        At construction (before any work): the folder cannot be used (:func:`survey_output_dir`)
        or holds a file of the user's with an expected name.  At the end of the block: a file that
        is not morphquad's is in the way, or the disk is full / read-only; nothing was changed.
    """

    def __init__(self, path: str | Path, *, option: str = "--out", prune: bool = True, expected: Iterable[str] = ()):
        self.path = Path(path)
        self.option = option
        self.prune = prune
        self.survey = survey_output_dir(path, option=option)
        clash = _conflicts(self.survey, expected)
        if clash:
            raise _refuse(self.path, option, clash)
        self.staging: Path | None = None
        self._created: list[Path] = []

    @property
    def target(self) -> Path:
        """The folder written (``--out`` with a symbolic link resolved)."""
        return self.survey.target

    def __enter__(self) -> Path:
        target = self.target
        try:
            missing = []
            d = target
            while not d.exists():
                missing.append(d)
                d = d.parent
            for d in reversed(missing):
                d.mkdir()
                self._created.append(d)
            self.staging = target / f"{STAGING_PREFIX}{os.getpid()}-{secrets.token_hex(4)}"
            self.staging.mkdir()
        except OSError as exc:
            self._undo_created()
            raise OutputError(f"{self.option} {self.path}: cannot create it: {exc.strerror or exc}") from None
        return self.staging

    def _undo_created(self) -> None:
        for d in reversed(self._created):
            with contextlib.suppress(OSError):
                d.rmdir()  # only if empty: never a file of anybody's
        self._created = []

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        staging = self.staging
        assert staging is not None
        if exc_type is not None:
            shutil.rmtree(staging, ignore_errors=True)
            self._undo_created()
            if isinstance(exc, OSError) and not isinstance(exc, OutputError):
                raise _os_error(self.path, self.option, exc) from None
            if isinstance(exc, OutputError) and str(staging) in str(exc):  # name the file, not the staging
                raise OutputError(
                    f"{self.option} {self.path}: " + str(exc).replace(f"{staging}/", "") + "; nothing was changed"
                ) from None
            return
        try:
            staged = self._stage_records(staging)
            with deferred_signals():
                self._commit(staging, staged)
        except OSError as exc:
            shutil.rmtree(staging, ignore_errors=True)
            self._undo_created()
            raise _os_error(self.path, self.option, exc) from None
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            self._undo_created()
            raise

    def _stage_records(self, staging: Path) -> dict[str, FileRecord]:
        """Flush every staged file to disk and record its size and hash."""
        out = {}
        for rel in sorted(walk_files(staging)):
            f = staging / rel
            if f.is_symlink() or not f.is_file():
                continue
            with open(f, "rb") as fh:
                os.fsync(fh.fileno())
            out[rel] = _record(f)
        return out

    def _commit(self, staging: Path, staged: dict[str, FileRecord]) -> None:
        target = self.target
        # the folder may have changed while the command worked: look again, then move
        survey = survey_output_dir(target, option=self.option) if self.survey.exists else self.survey
        clash = _conflicts(survey, staged)
        if clash:
            raise _refuse(self.path, self.option, clash)
        for rel in staged:
            dest = target / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(staging / rel, dest)
        keep = dict(survey.ours)
        if self.prune:
            for rel in sorted(set(survey.ours) - set(staged)):
                with contextlib.suppress(FileNotFoundError):
                    (target / rel).unlink()
                keep.pop(rel)
                _remove_empty_parents(target, rel)
        keep.update(staged)
        _write_manifest(target, keep)
        shutil.rmtree(staging, ignore_errors=True)
        _fsync_dir(target)


class Ledger:
    """The manifest of a folder written file by file (a sweep's: one part per finished case, each
    written atomically): its entries that still verify, the files written since added as they
    are written, the manifest rewritten at most every ``every_s`` seconds and at :meth:`flush`
    (with SIGINT, SIGTERM and SIGHUP deferred, so it is never torn).

    Raises
    ------
    OutputError
        The folder's manifest is damaged (:func:`read_manifest`).
    """

    def __init__(self, folder: Path, every_s: float = 1.0):
        self.folder = Path(folder)
        self.every_s = every_s
        old = read_manifest(self.folder) or {}
        self.files = {rel: rec for rel, rec in old.items() if is_verified(self.folder / rel, rec)}
        self._dirty = False
        self._last = time.monotonic()

    def ours(self, rel: str) -> bool:
        """True when ``rel`` (relative, ``/``-joined) is a file morphquad wrote here, unchanged."""
        return rel in self.files

    def add(self, paths: Iterable[Path]) -> None:
        """Record the files ``paths`` (inside the folder, just written by morphquad)."""
        root = self.folder.resolve()
        for p in paths:
            rel = Path(p).resolve().relative_to(root).as_posix()
            self.files[rel] = _record(self.folder / rel)
            self._dirty = True
        if self._dirty and time.monotonic() - self._last >= self.every_s:
            self.flush()

    def flush(self) -> None:
        """Write the manifest now (if anything was added since the last write)."""
        if self._dirty:
            with deferred_signals():
                _write_manifest(self.folder, self.files)
            self._dirty = False
        self._last = time.monotonic()


def record_files(folder: Path, paths: Iterable[Path]) -> None:
    """Add the files ``paths`` (inside ``folder``, just written by morphquad) to the folder's
    manifest, keeping its other entries that still verify."""
    ledger = Ledger(folder)
    ledger.add(paths)
    ledger.flush()


def _remove_empty_parents(root: Path, rel: str) -> None:
    d = (root / rel).parent
    while d != root:
        try:
            d.rmdir()
        except OSError:
            return
        d = d.parent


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


def _os_error(p: Path, option: str, exc: OSError) -> OutputError:
    why = {
        errno.ENOSPC: "the disk is full",
        errno.EDQUOT: "the disk quota is exceeded",
        errno.EROFS: "the file system is read-only",
        errno.ENAMETOOLONG: "a path is too long",
    }.get(exc.errno or 0, exc.strerror or str(exc))
    return OutputError(f"{option} {p}: cannot write the outputs: {why}; nothing was changed")
