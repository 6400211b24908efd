"""``morphquad sweep SWEEP --out DIR [--workers N] [--scheduler ADDRESS]``: a study over many
cases on Dask (file format: :mod:`morphquad.sweep.spec`); ``--list`` names the built-ins."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import typer

from morphquad.cli.common import EXIT_FAILED, Progress, Settings, check, console, fail, handle_errors, print_json


@handle_errors
def sweep(
    target: str = typer.Argument(None, metavar="SWEEP", help="built-in sweep name or sweep TOML"),
    out: Path = typer.Option(None, "--out", help="results folder (a rerun into it resumes)"),
    workers: int = typer.Option(
        None, "--workers", help="worker processes of the embedded Dask cluster (default: one per core)"
    ),
    scheduler: str = typer.Option(None, "--scheduler", help="use an existing Dask scheduler, tcp://HOST:PORT"),
    list_: bool = typer.Option(False, "--list", help="list the built-in sweeps and exit"),
    dry_run: bool = typer.Option(False, "--dry-run", help="validate and count the cases, run nothing"),
    json_out: bool = typer.Option(False, "--json", help="print exactly one JSON object"),
) -> None:
    """Run a sweep (or resume it): one Parquet row per case, a summary and figures. Exit 0 when every
    case has a row (a failed case is a row with its status), 3 when a case raised an error, 2 bad input."""
    from morphquad.sweep.loading import builtin_sweeps, load_sweep

    if list_:
        items = builtin_sweeps()
        if json_out:
            print_json([{"name": n, "description": d} for n, d in items])
            return
        from rich.table import Table

        t = Table(title="built-in sweeps")
        t.add_column("name")
        t.add_column("description")
        for n, d in items:
            t.add_row(n, d)
        with console() as c:
            c.print(t)
        return
    check(target is not None, "name a sweep (a built-in, see --list, or a sweep TOML)")
    check(workers is None or 1 <= workers <= 512, f"--workers must be in [1, 512], got {workers}")
    check(workers is None or scheduler is None, "--workers is for the embedded cluster; not with --scheduler")
    if scheduler is not None:
        from morphquad.sweep.runner import scheduler_problem

        problem = scheduler_problem(scheduler)
        check(problem is None, str(problem))
    spec = load_sweep(target)
    counted = spec.file.count()
    validating = Progress(enabled=not json_out and counted > 5000)
    validating(f"{counted} cases: checking each before any work")

    def on_validate(done: int, total: int) -> None:
        validating(f"checked {done}/{total} cases", done / total)

    if dry_run:
        from morphquad.sweep.runner import validate_cases

        with validating:
            cases = validate_cases(spec, on_validate)
        data = {"sweep": spec.name, "task": spec.file.task, "cases": len(cases), "varied": list(spec.varied)}
        if json_out:
            print_json(data)
        else:
            with console() as c:
                c.print(
                    f"sweep '{spec.name}' ({spec.file.task}): {len(cases)} cases, varying "
                    f"{', '.join(spec.varied) or 'nothing'}; all valid"
                )
        return
    check(out is not None, "--out DIR is required (the results folder; a rerun into it resumes)")
    from morphquad.sweep.runner import run_sweep

    progress = _SweepProgress(enabled=not json_out and not Settings.quiet)
    try:
        with validating:
            run = run_sweep(
                spec,
                out,
                workers=workers,
                scheduler=scheduler,
                on_start=lambda total, todo: _started(validating, progress, total, todo),
                on_case=progress.case,
                on_validate=on_validate,
            )
    except KeyboardInterrupt:
        progress.close()
        sys.stderr.write(f"interrupted: the finished cases are kept in {out}/parts; rerun the same command to resume\n")
        raise typer.Exit(130) from None
    finally:
        progress.close()
    data = {
        "sweep": spec.name,
        "out": str(out),
        "cases": run.cases,
        "ran": run.ran,
        "skipped": run.skipped,
        "statuses": run.statuses,
        "workers": run.workers,
        "wall_time_s": run.wall_time_s,
        "results": str(run.results_path),
        "files": [str(p) for p in run.paths],
    }
    if json_out:
        print_json(data)
    else:
        _print_summary(out)
        with console() as c:
            c.print(
                f"{run.cases} cases ({run.ran} run now on {run.workers} workers, {run.skipped} resumed) in "
                f"{run.wall_time_s:.1f} s: " + ", ".join(f"{k} {v}" for k, v in sorted(run.statuses.items()))
            )
            c.print(f"results: {run.results_path}; summary.md, summary.json and figures in {out}/")
    if run.statuses.get("error"):
        fail(f"{run.statuses['error']} case(s) raised an error (their rows hold the message)", EXIT_FAILED)


def _started(validating: Progress, progress: _SweepProgress, total: int, todo: int) -> None:
    validating.close()
    progress.start(total, todo)


def _print_summary(out: Path) -> None:
    text = (out / "summary.md").read_text(encoding="utf-8")
    with console() as c:
        from rich.markdown import Markdown

        c.print(Markdown(text))


class _SweepProgress:
    """A rich bar with ETA on a terminal; otherwise a line per finished case (stderr)."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.bar: Any = None
        self.task: Any = None
        self.done = 0
        self.total = 0
        self.t0 = time.perf_counter()

    def start(self, total: int, to_run: int) -> None:
        self.total = to_run
        if not self.enabled:
            return
        sys.stderr.write(f"{total} cases, {total - to_run} already finished, {to_run} to run\n")
        if self.tty and to_run:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.bar = Progress(
                TextColumn("sweep"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                console=Console(stderr=True, emoji=False),
                transient=True,
            )
            self.bar.start()
            self.task = self.bar.add_task("sweep", total=to_run)

    def case(self, row: dict) -> None:
        self.done += 1
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(self.task, advance=1)
        else:
            sys.stderr.write(
                f"[{time.perf_counter() - self.t0:7.1f} s] {self.done}/{self.total} {row['case_id']} {row['status']}\n"
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None
