"""The bad-input and fault sweep: every kind of hostile or broken input issue 22 lists, several
variants each, run through the command users run (``morphquad ...``), each case in its own
process with a timeout and a memory cap (``RLIMIT_AS``), in its own folder.

Each outcome is classified:

* ``ok``, ``exit 2``, ``exit 3``, ``stopped 129/143`` (SIGHUP/SIGTERM answered): the expected kinds
  of answer (the case says which it expects);
* ``traceback`` (a Python traceback on stderr), ``signal`` (killed by a signal), ``hang`` (the
  timeout), ``data loss`` (a file the user had, snapshotted before the run, changed or vanished,
  or a file appeared outside the case's folder and cache), ``silent wrong answer`` (exit 0 where a
  refusal was due, or a case's own check failed: a vehicle written from a failed fit, a link
  replaced by a folder, ...), ``unexpected`` (another exit code than the expected one).

    python benchmarks/bad_input.py [--kinds data-loss,nesting,...] [--list] [--keep DIR]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from _results import Run, col

MEMORY_CAP_BYTES = 6 * 1024**3
FAIL = ("traceback", "signal", "hang", "data loss", "silent wrong answer", "unexpected")
PKG = Path(__import__("morphquad").__file__).resolve().parent


@dataclass
class Case:
    """One case: files to create, the command, what it must answer and what must survive."""

    kind: str
    name: str
    argv: list[str]
    expect: str = "2"  # "ok", "2", "3", or alternatives joined by "|"
    files: dict[str, bytes | str] = field(default_factory=dict)
    protect: tuple[str, ...] = ()  # relative paths whose bytes must survive
    env: dict[str, str | None] = field(default_factory=dict)
    timeout: float = 180.0
    setup: Callable[[Path], None] | None = None
    check: Callable[[Path, subprocess.CompletedProcess], str | None] | None = None
    signal_when: str | None = None  # send SIGTERM/SIGHUP once this relative glob appears
    signum: int = signal.SIGTERM
    stdout_to: str | None = None  # e.g. "/dev/full"
    fsize: int | None = None  # RLIMIT_FSIZE in bytes: a full disk while writing


def _limits(fsize: int | None) -> Callable[[], None]:
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP_BYTES, MEMORY_CAP_BYTES))
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return apply


def _snapshot(root: Path, names: tuple[str, ...]) -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for n in names:
        p = root / n
        out[n] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() and not p.is_symlink() else None
    return out


def _stray(before: set[Path]) -> set[Path]:
    return {p for p in PKG.rglob("*") if p.suffix in (".nbi", ".nbc")} - before


def run_case(case: Case, work: Path, cache: str) -> dict:
    """Run one case in ``work`` (fresh folder) and classify the outcome."""
    work.mkdir(parents=True)
    for rel, content in case.files.items():
        p = work / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(content.encode() if isinstance(content, str) else content)
    if case.setup is not None:
        case.setup(work)
    before = _snapshot(work, case.protect)
    pkg_before = {p for p in PKG.rglob("*") if p.suffix in (".nbi", ".nbc")}
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "COLUMNS": "120"}
    for k, v in case.env.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v.replace("{work}", str(work))
    argv = [a.replace("{work}", str(work)) for a in case.argv]
    stdout = open(case.stdout_to, "w") if case.stdout_to else subprocess.PIPE
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "morphquad.cli.main", *argv],
        cwd=work,
        env=env,
        stdout=stdout,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_limits(case.fsize),
    )
    outcome = None
    if case.signal_when:
        deadline = time.monotonic() + case.timeout
        while time.monotonic() < deadline and proc.poll() is None and not list(work.glob(case.signal_when)):
            time.sleep(0.02)
        if proc.poll() is None:
            proc.send_signal(case.signum)
    try:
        out, err = proc.communicate(timeout=case.timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        outcome = "hang"
    if case.stdout_to:
        stdout.close()  # type: ignore[union-attr]
    wall = time.perf_counter() - t0
    res = subprocess.CompletedProcess(proc.args, proc.returncode, out or "", err or "")
    code = proc.returncode
    why = ""
    if outcome is None:
        after = _snapshot(work, case.protect)
        lost = [n for n in case.protect if after[n] != before[n]]
        stray = _stray(pkg_before)
        wanted = case.expect.split("|")
        if "Traceback (most recent call last)" in res.stderr:
            outcome, why = "traceback", res.stderr.strip().splitlines()[-1][:200]
        elif code < 0:
            outcome, why = "signal", signal.Signals(-code).name
        elif lost or stray:
            outcome, why = "data loss", ", ".join(lost) + ", ".join(str(p) for p in stray)
        elif case.check is not None and (problem := case.check(work, res)):
            outcome, why = "silent wrong answer", problem
        elif str(code) in wanted or ("ok" in wanted and code == 0):
            outcome = {0: "ok", 2: "exit 2", 3: "exit 3", 129: "stopped 129/143", 143: "stopped 129/143"}.get(
                code, f"exit {code}"
            )
        elif code == 0:
            outcome, why = "silent wrong answer", f"exit 0 where {case.expect} was due"
        else:
            outcome, why = "unexpected", f"exit {code} (expected {case.expect}): {res.stderr.strip()[-200:]}"
    return {
        "kind": case.kind,
        "case": case.name,
        "outcome": outcome,
        "exit": code,
        "wall_s": wall,
        "why": why,
        "stderr_tail": (res.stderr or "").strip()[-300:],
    }


def _silent_listener() -> tuple[int, Callable[[], None]]:
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held: list = []
    stop = threading.Event()

    def loop() -> None:
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except OSError:
                pass

    threading.Thread(target=loop, daemon=True).start()

    def close() -> None:
        stop.set()
        server.close()

    return server.getsockname()[1], close


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kinds", default="", help="comma-separated kinds (default: all)")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    ap.add_argument("--keep", default="", help="keep the case folders here")
    args = ap.parse_args()
    run = Run("bad_input", "bad-input and fault sweep (issue 22)", __doc__)
    root = Path(args.keep or tempfile.mkdtemp(prefix="morphquad-bad-input-"))
    root.mkdir(parents=True, exist_ok=True)
    cache = os.environ.get("NUMBA_CACHE_DIR") or str(Path.home() / ".cache" / "morphquad-bad-input")
    fixture = root / "fixture"
    if not args.list and not (fixture / "plan.npz").is_file():
        subprocess.run(
            [
                sys.executable,
                "-m",
                "morphquad.cli.main",
                "-q",
                "plan",
                "paper-fig2-a",
                "--fast",
                "--json",
                "--out",
                str(fixture),
            ],
            check=True,
            stdout=subprocess.DEVNULL,
            env={**os.environ, "NUMBA_CACHE_DIR": cache},
        )
    from bad_input_cases import catalogue

    cases = catalogue({"plan": fixture})
    kinds = [k for k in args.kinds.split(",") if k]
    if kinds:
        cases = [c for c in cases if c.kind in kinds]
    if args.list:
        for c in cases:
            print(f"{c.kind:16s} {c.name}")
        print(f"{len(cases)} cases")
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
        return
    port, close = _silent_listener()
    rows = []
    try:
        for i, c in enumerate(cases):
            c.argv = [a.replace("{port}", str(port)) for a in c.argv]
            row = run_case(c, root / f"case-{i:03d}", cache)
            rows.append(row)
            flag = "  " if row["outcome"] not in FAIL else "!!"
            print(
                f"{flag} [{i + 1:3d}/{len(cases)}] {row['kind']:16s} {row['outcome']:20s} {row['wall_s']:6.1f} s "
                + c.name
                + (f"  -- {row['why']}" if row["why"] else ""),
                flush=True,
            )
    finally:
        close()
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    outcomes = ["ok", "exit 2", "exit 3", "stopped 129/143", *FAIL]
    by_kind = []
    for kind in dict.fromkeys(r["kind"] for r in rows):
        counts = Counter(r["outcome"] for r in rows if r["kind"] == kind)
        by_kind.append({"kind": kind, "cases": sum(counts.values()), **{o: counts.get(o, 0) for o in outcomes}})
    total = Counter(r["outcome"] for r in rows)
    by_kind.append({"kind": "all", "cases": len(rows), **{o: total.get(o, 0) for o in outcomes}})
    run.table(
        "outcomes per kind (each case its own process, timeout and memory cap)",
        [col("kind"), col("cases"), *(col(o) for o in outcomes)],
        by_kind,
    )
    failures = [r for r in rows if r["outcome"] in FAIL]
    run.data["cases"] = rows
    bad = sum(total.get(o, 0) for o in FAIL)
    run.headline("Bad-input and fault sweep", f"{len(rows)} cases, {bad} failures")
    run.print()
    for r in failures:
        print(f"FAIL {r['kind']}: {r['case']}: {r['outcome']} {r['why']}")
    run.write()


if __name__ == "__main__":
    main()
