"""Run a sweep on Dask distributed: an embedded ``LocalCluster`` (one single-threaded process per
worker, numba's threads pinned to 1 in each so workers do not fight over the cores, kernels
loaded once per worker) or an existing cluster by address.  Each finished case is written as
its part at once; a rerun into the same folder skips finished cases (resume).
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from morphquad.errors import InputError
from morphquad.sweep.spec import SweepSpec

log = logging.getLogger(__name__)


class SweepFolderError(InputError):
    """The output folder holds a different sweep."""


SCRATCH = ".morphquad-dask"
"""The embedded cluster's scratch folder inside the results folder (removed when the sweep ends)."""
SCHEDULER_SCHEMES = ("tcp", "tls")
HANDSHAKE_TIMEOUT_S = 10.0
"""How long an existing scheduler may take to answer a connection before it is refused."""


def scheduler_problem(address: str) -> str | None:
    """Why ``address`` is not a Dask scheduler address ``tcp://HOST:PORT`` / ``tls://HOST:PORT``
    (HOST a name, an IPv4 address or ``[IPv6]``; PORT 1-65535), or None."""
    from urllib.parse import urlsplit

    want = f"--scheduler must be tcp://HOST:PORT or tls://HOST:PORT, got {address!r}"
    try:
        u = urlsplit(address)
        port = u.port
    except ValueError:
        return want
    if u.scheme not in SCHEDULER_SCHEMES or not u.hostname or port is None or not 1 <= port <= 65535:
        return want
    if u.path not in ("", "/") or u.query or u.fragment or u.username or u.password:
        return want
    return None


def probe_scheduler(address: str, timeout_s: float | None = None) -> None:
    """Refuse an address where nothing answers like a Dask scheduler within ``timeout_s``.

    A scheduler sends its handshake as soon as it accepts a connection (TLS: it answers the TLS
    handshake); a listener that accepts and stays silent would otherwise hang the client, whose
    own timeout does not cover the handshake.

    Raises
    ------
    InputError
        Nothing listens, or it does not answer in time (named, with the timeout).
    """
    import socket
    from urllib.parse import urlsplit

    timeout_s = HANDSHAKE_TIMEOUT_S if timeout_s is None else timeout_s
    u = urlsplit(address)
    host, port = u.hostname or "", int(u.port or 0)
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.settimeout(timeout_s)
            if u.scheme == "tls":
                import ssl

                ctx = ssl.create_default_context()
                ctx.check_hostname = False
                ctx.verify_mode = ssl.CERT_NONE
                try:
                    with ctx.wrap_socket(sock, server_hostname=host):
                        pass
                except ssl.SSLError:
                    pass  # it speaks TLS (refusing our certificate-less probe is an answer)
            elif not sock.recv(1):
                raise InputError(f"--scheduler {address}: the connection was closed without a handshake")
    except TimeoutError:
        raise InputError(
            f"--scheduler {address}: accepts connections but sent no Dask handshake within {timeout_s:g} s "
            "(not a Dask scheduler, or it hangs)"
        ) from None
    except OSError as exc:
        raise InputError(f"--scheduler {address}: cannot connect ({exc.strerror or exc})") from None


@dataclass(frozen=True)
class SweepRun:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    cases : int            cases in the sweep
    skipped : int          finished before (resumed)
    ran : int              run now
    statuses : dict        case count per status, over the whole sweep
    results_path : Path    ``results.parquet``
    paths : list of Path   everything written (summary, figures)
    wall_time_s : float
    workers : int
    """

    cases: int
    skipped: int
    ran: int
    statuses: dict[str, int]
    results_path: Path
    paths: list[Path] = field(default_factory=list)
    wall_time_s: float = 0.0
    workers: int = 0


SWEEP_FILES = ("sweep.toml", "results.parquet", "summary.md", "summary.json")
"""The files a sweep writes at the top of its folder (beside ``parts/`` and one figure per varied field)."""


def _figure_name(field: str) -> str:
    return "sweep_" + "".join(c if c.isalnum() or c in "._-" else "_" for c in field) + ".png"


def prepare_folder(out: Path, spec: SweepSpec, option: str = "--out") -> Path:
    """Check a sweep's results folder before any work (the rule of :mod:`morphquad.outputs`);
    the folder to write (a symbolic link resolved).

    Accepted: a new or empty folder, or this sweep's own folder: it holds morphquad's manifest
    and a ``sweep.toml`` with the same text as ``spec`` (a rerun resumes).  There, the files the
    sweep rewrites must be the ones it wrote (each in the manifest, unchanged; a ``sweep.toml``
    of the same text loses nothing); every other file is left alone.  A non-empty folder without
    a manifest is refused, whatever it holds: nothing in it can be proven to be morphquad's.

    Raises
    ------
    InputError
        Naming the folder and the file: not a folder, a non-empty folder without a manifest, a
        folder that is not a sweep's, another sweep's folder, a rewritten file that is not
        morphquad's.
    """
    from morphquad.outputs import survey_output_dir

    survey = survey_output_dir(out, option=option)  # refuses a non-empty folder without a manifest
    target = survey.target
    if not survey.exists or not (survey.ours or survey.foreign):
        return target
    marker = target / "sweep.toml"
    try:
        if marker.is_symlink() or not marker.is_file():
            why = "its sweep.toml is not a file" if os.path.lexists(marker) else "no sweep.toml"
            raise SweepFolderError(
                f"{option} {out}: the folder holds morphquad's files but is not a sweep's ({why}): choose a new "
                "or empty folder"
            )
        if marker.read_text(encoding="utf-8", errors="replace") != spec.text:
            raise SweepFolderError(
                f"{out} holds a different sweep ({marker} differs from {spec.source}): choose another "
                "--out, or delete the folder to start over"
            )
    except OSError as exc:
        raise InputError(f"{option} {out}: {exc.strerror or exc}") from None
    rewritten = [*SWEEP_FILES[1:], *(_figure_name(f) for f in spec.varied)]
    foreign = set(survey.foreign)
    theirs = [n for n in rewritten if n in foreign or any(f.startswith(n + "/") for f in foreign)]
    if theirs:
        raise SweepFolderError(
            f"{option} {out}: would overwrite {', '.join(theirs)}, which morphquad did not write (or which "
            "was edited since); move it away or choose another folder"
        )
    return target


def _refuse_foreign_parts(shown: Path, parts: Path, cases: list, ledger) -> None:
    """Refuse (before any work) a sweep whose case would overwrite a part morphquad cannot
    prove it wrote: not in the folder's manifest, or changed since."""
    theirs = []
    for c in cases:
        rel = f"{parts.name}/{c.case_id}.parquet"
        if os.path.lexists(parts / f"{c.case_id}.parquet") and not ledger.ours(rel):
            theirs.append(rel)
    if theirs:
        raise SweepFolderError(
            f"--out {shown}: would overwrite {', '.join(theirs[:3])}{', ...' if len(theirs) > 3 else ''}, which "
            "morphquad did not write (a sweep's parts are in the folder's manifest; this one is not, or it was "
            "edited since): move it away or choose another folder"
        )


def validate_cases(spec: SweepSpec, on_progress: Callable[[int, int], None] | None = None) -> list:
    """Every case of ``spec``, each checked before any work starts so that a bad value is refused,
    named.  A case is built from its parts (scenario, vehicle, planner options, flight), each part
    once per distinct set of the parameters it depends on; ``on_progress(done, total)`` is called
    every few thousand cases."""
    from morphquad.sweep.cases import SCENARIO_KEYS, build_flight, build_model, build_planner, build_scenario

    cases = spec.cases()
    memo: dict[tuple, Any] = {}

    def part(key: tuple, make: Callable[..., Any], *args: Any) -> Any:
        if key not in memo:
            memo[key] = make(*args)
        return memo[key]

    for i, c in enumerate(cases):
        m = c.mapping
        items = tuple(sorted((k, _hashable(v)) for k, v in m.items()))
        scen = tuple(x for x in items if x[0] in SCENARIO_KEYS)
        veh = tuple(x for x in items if x[0].startswith("vehicle."))
        plan = tuple(x for x in items if x[0].startswith("planner."))
        flight = tuple(x for x in items if not x[0].startswith(("vehicle", "planner.", "scenario", "task", "map.")))
        try:
            _, base = part(("scenario", *scen), build_scenario, m)
            part(("model", *scen, *veh), build_model, base, m)
            part(("planner", *plan), build_planner, m)
            part(("flight", *flight), build_flight, m)
        except InputError as exc:
            raise type(exc)(f"case {c.case_id} ({', '.join(f'{k}={v}' for k, v in m.items())}): {exc}") from None
        if on_progress is not None and (i + 1) % 5000 == 0:
            on_progress(i + 1, len(cases))
    return cases


def _hashable(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    on_start: Callable[[int, int], None] | None = None,
    on_case: Callable[[dict[str, Any]], None] | None = None,
    on_validate: Callable[[int, int], None] | None = None,
) -> SweepRun:
    """Run (or resume) ``spec`` into ``out_dir``.

    Parameters
    ----------
    workers : int, optional
        Worker processes of the embedded cluster (default: the CPU count).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``); its workers are used unchanged
        (they need morphquad installed).
    on_start : callable(total, to_run), optional
    on_case : callable(row), optional
        Called with each finished case's row, as it finishes.
    on_validate : callable(done, total), optional
        Progress of the validation of every case before the work (:func:`validate_cases`).

    Raises
    ------
    InputError
        A bad case (before any work), or ``out_dir`` holds another sweep.
    """
    from morphquad.io_utils import atomic_write_text
    from morphquad.outputs import Ledger
    from morphquad.provenance import provenance
    from morphquad.sweep.results import finished_ids, read_parts, write_part, write_summary, write_table

    t0 = time.perf_counter()
    if scheduler:  # before anything is written: an address that does not answer changes nothing
        probe_scheduler(scheduler)
    out = prepare_folder(Path(out_dir), spec)
    cases = validate_cases(spec, on_validate)
    ledger = Ledger(out)  # every part goes into the manifest as it is written
    parts = out / "parts"
    _refuse_foreign_parts(Path(out_dir), parts, cases, ledger)
    parts.mkdir(parents=True, exist_ok=True)
    ledger.add([atomic_write_text(out / "sweep.toml", spec.text)])
    done = finished_ids(parts, ledger.ours)
    todo = [c for c in cases if c.case_id not in done]
    if on_start is not None:
        on_start(len(cases), len(todo))
    n_workers = 0
    try:
        if todo:
            n_workers = _run_on_dask(
                todo, parts, workers, scheduler, on_case, lambda d, row: ledger.add([write_part(d, row)])
            )
    finally:  # interrupted too: the parts written so far are recorded, so a rerun resumes from them
        ledger.flush()
    rows = read_parts(parts, [c.case_id for c in cases])
    statuses: dict[str, int] = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    meta = {
        "sweep": spec.name,
        "source": spec.source,
        "sweep_toml": spec.text,
        "cases": len(cases),
        "provenance": provenance(),
    }
    results = write_table(out / "results.parquet", rows, meta)
    paths = write_summary(out, spec.name, rows, spec.varied)
    ledger.add([results, *paths])
    ledger.flush()
    return SweepRun(
        cases=len(cases),
        skipped=len(cases) - len(todo),
        ran=len(todo),
        statuses=statuses,
        results_path=results,
        paths=[results, *paths],
        wall_time_s=time.perf_counter() - t0,
        workers=n_workers,
    )


@contextlib.contextmanager
def _workers_ignore_sigint():
    """Start worker processes with SIGINT ignored (the disposition is inherited through spawn):
    Ctrl-C reaches the whole process group, and only this process should answer it -- by closing
    the cluster and keeping the finished cases -- not every worker with a traceback."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _run_on_dask(todo, parts: Path, workers, scheduler, on_case, write_part) -> int:
    from dask.distributed import Client, LocalCluster, as_completed

    from morphquad.sweep.cases import cost_estimate, run_case, warm_worker

    cluster = None
    if scheduler:
        probe_scheduler(scheduler)
        try:
            client = Client(scheduler, timeout=f"{HANDSHAKE_TIMEOUT_S:g}s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            client.wait_for_workers(1, timeout=HANDSHAKE_TIMEOUT_S)
        except (OSError, TimeoutError):
            client.close()
            raise InputError(
                f"--scheduler {scheduler}: the scheduler has no workers (none joined within {HANDSHAKE_TIMEOUT_S:g} s)"
            ) from None
    else:
        n = max(1, int(workers or os.cpu_count() or 1))
        with _workers_ignore_sigint():
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
                env={"NUMBA_NUM_THREADS": "1"},
                # the workers' scratch space inside the results folder (removed at the end), not in /tmp
                local_directory=str(parts.parent / SCRATCH),
            )
        client = Client(cluster)
    try:
        n_workers = len(client.scheduler_info().get("workers", {}))
        client.run(warm_worker)
        # longest first (by a rough estimate): the last case to start is a short one
        ranked = sorted(todo, key=lambda c: -cost_estimate(c.mapping))
        futures = {
            client.submit(
                run_case, c.mapping, key=f"morphquad-case-{c.case_id}", pure=False, priority=len(ranked) - i
            ): c
            for i, c in enumerate(ranked)
        }
        for fut in as_completed(futures):
            case = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:
                row = {
                    "case_id": case.case_id,
                    "status": "error",
                    "error": f"{type(exc).__name__}: {exc}",
                    **{f"param.{k}": v for k, v in case.mapping.items()},
                }
            write_part(parts, row)
            if on_case is not None:
                on_case(row)
    finally:
        # shutting down (also after Ctrl-C): the scheduler's complaints about workers already gone
        # are noise, not errors of the sweep
        quiet = logging.getLogger("distributed")
        level = quiet.level
        quiet.setLevel(logging.CRITICAL)
        try:
            client.close()
            if cluster is not None:
                cluster.close()
        finally:
            quiet.setLevel(level)
            if cluster is not None:
                import shutil

                shutil.rmtree(parts.parent / SCRATCH, ignore_errors=True)
    return n_workers
