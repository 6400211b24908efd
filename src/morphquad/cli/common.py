"""CLI plumbing: the one place exceptions become exit codes, progress on stderr, JSON output,
logging levels.  Only the CLI prints or exits.

Exit codes (every command)::

    0    success
    2    bad input: a file, value, option or output folder the user can correct
    3    well posed but failed: an infeasible plan, a flight that missed a gate or diverged
    130  interrupted (Ctrl-C); 143 / 129 terminated by SIGTERM / SIGHUP; outputs are written
         whole or not at all (:mod:`morphquad.outputs`)
"""

from __future__ import annotations

import contextlib
import errno
import functools
import logging
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from enum import Enum
from typing import Any, TypeVar

import typer

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_FAILED = 3
EXIT_INTERRUPTED = 130

F = TypeVar("F", bound=Callable[..., Any])


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived: unwinds like Ctrl-C (every cleanup runs), exit ``128 + signum``."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _terminate(signum: int, frame: object) -> None:
    raise Terminated(signum)


def install_signal_handlers() -> None:
    """Turn SIGTERM and SIGHUP into :class:`Terminated` in the main thread, so that staged outputs
    are removed and the command exits with a one-line message instead of dying mid-write."""
    for s in (signal.SIGTERM, signal.SIGHUP):
        with contextlib.suppress(ValueError, OSError):  # not the main thread / not on this platform
            signal.signal(s, _terminate)


def interrupted_exit(exc: KeyboardInterrupt, what: str = "outputs are written whole or not at all") -> int:
    """Print the one-line message of an interruption and return its exit code (130, or 128 + signal)."""
    if isinstance(exc, Terminated):
        _err(f"terminated by {signal.Signals(exc.signum).name}: {what}")
        return 128 + exc.signum
    _err(f"interrupted: {what}")
    return EXIT_INTERRUPTED


def esc(value: object) -> str:
    """``value`` as text that rich prints literally (a name such as ``[/]`` is not markup)."""
    from rich.markup import escape

    return escape(str(value))


def silence_stdout() -> None:
    """Point standard output at the null device (it failed: a closed pipe, a full device), so
    that the interpreter's last flush cannot fail again."""
    with contextlib.suppress(OSError, ValueError):
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)


class Settings:
    """Per-invocation output settings (set by the root callback)."""

    quiet = False
    verbose = 0


def _err(text: str) -> None:
    sys.stderr.write(text + "\n")
    sys.stderr.flush()


def configure_logging(verbose: int, quiet: bool) -> None:
    """Route the library's ``logging`` records to stderr: warnings by default, info with ``-v``,
    debug with ``-vv``, errors only with ``--quiet``."""
    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    log = logging.getLogger("morphquad")
    log.setLevel(level)
    if not any(getattr(h, "_morphquad", False) for h in log.handlers):
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(logging.Formatter("morphquad: %(levelname)s: %(message)s"))
        h._morphquad = True  # type: ignore[attr-defined]
        log.addHandler(h)
    Settings.quiet, Settings.verbose = quiet, verbose


def handle_errors(fn: F) -> F:
    """Run a command: library errors become a one-line message and their exit code, Ctrl-C
    becomes exit 130 with a one-line message; no traceback reaches the user (``-vv`` shows it)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from morphquad.errors import MorphquadError

        try:
            result = fn(*args, **kwargs)
            sys.stdout.flush()  # a closed pipe shows here, not in click's last flush (which exits 1)
            return result
        except MorphquadError as exc:
            if Settings.verbose >= 2:
                import traceback

                traceback.print_exc()
            _err(f"error: {exc}")
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt as exc:
            raise typer.Exit(interrupted_exit(exc)) from None
        except BrokenPipeError:  # stdout closed (e.g. piped into head)
            silence_stdout()
            raise typer.Exit(EXIT_OK) from None
        except OSError as exc:  # an output device failed (stdout on a full disk), or the OS refused
            device = exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EFBIG)
            if device and exc.filename is None:
                silence_stdout()
                _err(f"error: cannot write the output: {exc.strerror or exc}")
            else:
                _err(f"error: {exc.strerror or exc}" + (f": {exc.filename}" if exc.filename else ""))
            raise typer.Exit(EXIT_BAD_INPUT) from None
        except (RecursionError, MemoryError) as exc:
            kind = "nested too deeply" if isinstance(exc, RecursionError) else "too large for memory"
            _err(f"error: the input is {kind} to process")
            raise typer.Exit(EXIT_BAD_INPUT) from None

    return wrapper  # type: ignore[return-value]


def fail(message: str, code: int = EXIT_FAILED) -> None:
    """Print ``message`` on stderr and exit with ``code`` (a failed plan or flight: 3)."""
    _err(message)
    raise typer.Exit(code)


class Progress:
    """Progress of a long command on stderr: a live line on a terminal, otherwise one line per
    new stage (so a log or CI shows where a slow first run spends its time).  Silent with
    ``--quiet``.  Call with a message (a stage) and optionally a fraction in [0, 1]."""

    def __init__(self, enabled: bool = True):
        self.enabled = enabled and not Settings.quiet
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self._last = ""
        self._live: Any = None
        self._task: Any = None

    def __call__(self, message: str, fraction: float | None = None) -> None:
        if not self.enabled:
            return
        if not self.tty:
            if message != self._last:
                _err(f"[{time.perf_counter() - self.t0:6.1f} s] {message}")
                self._last = message
            return
        if self._live is None:
            from rich.console import Console
            from rich.progress import BarColumn, TextColumn, TimeElapsedColumn
            from rich.progress import Progress as RichProgress

            self._live = RichProgress(
                TextColumn("{task.description}"),
                BarColumn(),
                TimeElapsedColumn(),
                console=Console(stderr=True, emoji=False),
                transient=True,
            )
            self._live.start()
            self._task = self._live.add_task(esc(message), total=1.0)
        self._live.update(self._task, description=esc(message), completed=fraction or 0.0)

    def close(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def first_run_notice(progress: Progress) -> bool:
    """Say so when numba has no cached kernels for this version yet (the slow first run); True
    then."""
    from morphquad import _numba_cache

    root = _numba_cache.cache_root()
    marker = root / f".warm-{_numba_cache.source_key()}"
    if not marker.exists():
        where = f"in {root}"
        if _numba_cache.is_fallback():
            where = f"in {root} ({_numba_cache.configured_root()} cannot be written)"
        progress(
            f"first run of this version: numba compiles the kernels once and caches them {where} "
            "(about a minute on 2 cores)"
        )
        return True
    return False


def mark_warm() -> None:
    """Record that this version's kernels are compiled and cached."""
    from morphquad import _numba_cache

    with contextlib.suppress(OSError):
        root = _numba_cache.cache_root()
        root.mkdir(parents=True, exist_ok=True)
        (root / f".warm-{_numba_cache.source_key()}").touch()


def print_json(obj: Any) -> None:
    """Exactly one JSON object on standard output."""
    from morphquad.io_utils import to_json

    typer.echo(to_json(obj))


@contextlib.contextmanager
def console() -> Iterator[Any]:
    """A rich console on stdout (tables), imported on first use.  Markup is off: names, paths and
    messages print as written (a name such as ``[/]`` or ``:a:`` is text); style with :func:`styled`."""
    from rich.console import Console

    class _Console(Console):
        def on_broken_pipe(self) -> None:  # rich exits 1 here; a closed pipe is not a failure (exit 0)
            silence_stdout()
            raise BrokenPipeError

    yield _Console(highlight=False, markup=False, emoji=False)


def styled(text: str, style: str) -> Any:
    """``text`` in a rich style (``"green"``, ``"bold red"``), for a console without markup."""
    from rich.text import Text

    return Text(text, style=style)


def check(condition: bool, message: str) -> None:
    """Raise :class:`~morphquad.errors.OptionsError` with ``message`` unless ``condition``."""
    if not condition:
        from morphquad.errors import OptionsError

        raise OptionsError(message)


class Penalty(str, Enum):
    """``--penalty`` choices."""

    alm = "alm"
    smoothed_l1 = "smoothed-l1"


class MincoOrder(str, Enum):
    """``--minco-order`` choices."""

    snap = "4"
    jerk = "3"


class Controller(str, Enum):
    """``--controller`` choices."""

    improved = "improved"
    paper = "paper"


class Plant(str, Enum):
    """``--plant`` choices."""

    morphquad = "morphquad"
    rotorpy = "rotorpy"
    rotorpy_aero = "rotorpy-aero"


class Sensors(str, Enum):
    """``--sensors`` choices."""

    mocap = "mocap"
    onboard = "onboard"
    ideal = "ideal"
