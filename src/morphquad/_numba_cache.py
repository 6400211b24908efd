"""Where numba caches morphquad's compiled kernels, and when a cached kernel is stale.

numba's ``cache=True`` checks only the file that defines a function: a kernel that calls a
kernel from another module keeps its cached machine code when only the callee's file changes
(e.g. after ``git pull`` in an editable install) and would silently run the old code.  So
morphquad's kernels use their own cache locator, whose source stamp is a hash of *every*
package module that compiles with numba: any change there invalidates every cached kernel,
which numba then recompiles and overwrites in place.

The locator only claims functions defined inside this package; every other package's numba
functions keep numba's own locators, and ``numba.config`` is left untouched.  It is registered
when the first kernel module is imported (``import morphquad`` imports no kernel).

The folder is ``$NUMBA_CACHE_DIR/morphquad`` when the user set that variable, else
``$XDG_CACHE_HOME/morphquad/numba`` or ``~/.cache/morphquad/numba``, with one subfolder per numba
version (two environments with different numba versions would otherwise invalidate each other's
index files and recompile on every switch).  When that folder cannot be written (a read-only home,
say), the cache goes to a private folder in the temporary directory
(``$TMPDIR/morphquad-numba-<uid>``: created with mode 0700, used only while it is a real folder
owned by this user and closed to others), else to a fresh temporary folder for this run only.  It
never falls back to numba's in-tree locator, which would write into the installed package.
:func:`cache_root` names the folder actually used.
"""

from __future__ import annotations

import hashlib
import os
import stat
import tempfile
from functools import lru_cache
from pathlib import Path

import numba
from numba.core import caching

_PACKAGE = Path(__file__).resolve().parent


@lru_cache(maxsize=1)
def source_key() -> str:
    """Hash of the sources of every module that uses numba (16 hex digits)."""
    digest = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        text = path.read_bytes()
        if b"numba" in text:
            digest.update(path.relative_to(_PACKAGE).as_posix().encode())
            digest.update(text)
    return digest.hexdigest()[:16]


def configured_root() -> Path:
    """The folder the user's environment names for the cache (it may not be writable)."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user) / "morphquad"
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "morphquad" / "numba"


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except (OSError, ValueError):
        return False


def _private_temp_root() -> Path | None:
    """``$TMPDIR/morphquad-numba-<uid>`` if it is (or can be made) a folder of this user's alone."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    folder = Path(tempfile.gettempdir()) / f"morphquad-numba-{uid}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        st = os.lstat(folder)
    except OSError:
        return None
    # another user's folder, a link or one open to others could hold planted machine code
    if not stat.S_ISDIR(st.st_mode) or (hasattr(os, "getuid") and st.st_uid != uid) or st.st_mode & 0o077:
        return None
    return folder if _writable(folder) else None


def cache_root() -> Path:
    """The folder holding morphquad's compiled kernels (module docstring: the configured folder,
    else a private temporary one)."""
    return _resolve(configured_root())


@lru_cache(maxsize=8)
def _resolve(root: Path) -> Path:
    if _writable(root):
        return root
    private = _private_temp_root()
    if private is not None:
        return private
    try:
        return Path(tempfile.mkdtemp(prefix="morphquad-numba-"))
    except OSError:
        from morphquad.errors import OutputError

        raise OutputError(
            f"no writable folder for numba's compiled kernels ({root} and the temporary directory "
            "cannot be written): set NUMBA_CACHE_DIR to a writable folder"
        ) from None


def is_fallback() -> bool:
    """True when the configured folder could not be written and a temporary one is used."""
    return cache_root() != configured_root()


class MorphquadCacheLocator(caching._CacheLocator):
    """numba cache locator for morphquad's kernels (stamp: :func:`source_key`)."""

    def __init__(self, py_func, py_file: str):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        rel = Path(py_file).resolve().relative_to(_PACKAGE).with_suffix("")
        # one folder per numba version: environments with different numba versions would
        # otherwise overwrite each other's index files and recompile on every switch
        self._cache_path = str(cache_root() / f"numba-{numba.__version__}" / "_".join(rel.parts))

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self) -> str:
        return source_key()

    def get_disambiguator(self) -> str:
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            Path(py_file).resolve().relative_to(_PACKAGE)
        except (ValueError, OSError):
            return None  # not ours: numba's own locators decide
        # never None for our files: numba's next locator would write into the package's __pycache__
        return cls(py_func, py_file)


def register() -> None:
    """Put :class:`MorphquadCacheLocator` first among numba's locators (idempotent)."""
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # type: ignore[attr-defined]  # numba 0.60
    classes = impl._locator_classes
    if MorphquadCacheLocator not in classes:
        classes.insert(0, MorphquadCacheLocator)


register()
