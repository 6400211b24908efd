"""The one convention every benchmark uses for its machine-readable output.

A benchmark opens a :class:`Run` when it starts (that records the UTC time, the load average and
the exact command line), adds its tables (and optionally a few headline figures for the README),
and writes ``benchmarks/results/<name>.json``::

    from _results import Run, col, ratio

    run = Run("peers", "morphquad beside TOGT-Planner", __doc__)
    run.table(
        "Planner call, interleaved pairs",
        [col("case"), col("ours_ms", "ours (ms)", ".1f"), col("togt_ms", "TOGT (ms)", ".1f"),
         ratio("ratio", "ours / TOGT", ours="ours_ms", peer="togt_ms")],
        rows,                          # list of dicts, raw SI values; extra keys are kept in the JSON
    )
    run.headline("Split-S one-shot planner call", "84 ms", peer="TOGT 126 ms", ratio=0.67)
    run.write()                        # -> benchmarks/results/peers.json; run.print() for the console

``python benchmarks/results.py`` turns every JSON in ``benchmarks/results/`` into
``benchmarks/RESULTS.md`` (and the README's headline table).  A ratio column names the two
columns it divides, and both must be in the same table: every ratio is printed beside the
figures it was computed from, from the same run.

The provenance written beside the tables: morphquad's version and git commit (and whether the
tree had uncommitted changes), Python, numpy/numba/scipy versions, the CPU model and the cores
this process may use, ``os.getloadavg()`` at the start and at the end, the UTC start and end
times, the exact command line, and the thread-related environment variables that were set.
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
RESULTS_DIR = HERE / "results"
SCHEMA = "morphquad-benchmark/1"
ENV_PREFIXES = ("NUMBA_NUM_THREADS", "NUMBA_THREADING_LAYER", "OMP_", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


@dataclass(frozen=True)
class Column:
    """One column of a result table.

    ``key`` is a key of the row dicts (dotted for nested dicts, ``"togt_recheck.body_rate_excess_radps"``),
    ``fmt`` a format spec for numbers, ``scale`` multiplies numbers before formatting (``1e3`` with a
    label in ms for a value in s).  A ratio column has ``ratio_of = (ours_key, peer_key)``.
    """

    key: str
    label: str
    fmt: str = ""
    scale: float = 1.0
    ratio_of: tuple[str, str] | None = None


def col(key: str, label: str | None = None, fmt: str = "", scale: float = 1.0) -> Column:
    """A plain column (label defaults to the key)."""
    return Column(key, label or key, fmt, scale)


def ratio(key: str, label: str, *, ours: str, peer: str, fmt: str = ".3f") -> Column:
    """A ratio column computed by the benchmark as ``ours / peer``; both columns must be in its table."""
    return Column(key, label, fmt, 1.0, (ours, peer))


@dataclass(frozen=True)
class Headline:
    """One row of the README's headline table: the measure, our figure, the peer's (same run)."""

    measure: str
    value: str
    peer: str = ""
    ratio: float | None = None


@dataclass
class Run:
    """One benchmark run: start it first thing, add tables, :meth:`write` at the end."""

    name: str
    title: str
    description: str = ""
    tables: list[dict[str, Any]] = field(default_factory=list)
    headlines: list[Headline] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.name.replace("-", "").replace("_", "").isalnum():
            raise ValueError(f"a result name is a file stem (letters, digits, - and _), got {self.name!r}")
        self.description = _first_paragraph(self.description)
        self._start_utc = _utc_now()
        self._start_load = _load()
        self._t0 = time.perf_counter()

    def table(self, title: str, columns: list[Column], rows: list[dict[str, Any]], note: str = "") -> None:
        """Add a table: ``rows`` are dicts with (at least) every column's key."""
        keys = {c.key for c in columns}
        for c in columns:
            if c.ratio_of is not None:
                missing = [k for k in c.ratio_of if k not in keys]
                if missing:
                    raise ValueError(f"ratio column {c.key!r} needs the columns it divides beside it: {missing}")
        for row in rows:
            for c in columns:
                lookup(row, c.key)  # KeyError now, not when the page is written
        self.tables.append(
            {"title": title, "columns": [asdict(c) for c in columns], "rows": _plain(rows), "note": note}
        )

    def headline(self, measure: str, value: str, *, peer: str = "", ratio: float | None = None) -> None:
        """A figure for the README's short table of headline results."""
        self.headlines.append(Headline(measure, value, peer, ratio))

    def payload(self) -> dict[str, Any]:
        """The JSON document (provenance filled in now, so call it at the end)."""
        return {
            "schema": SCHEMA,
            "benchmark": self.name,
            "title": self.title,
            "description": self.description,
            "provenance": {
                **provenance(),
                "started_utc": self._start_utc,
                "finished_utc": _utc_now(),
                "wall_s": round(time.perf_counter() - self._t0, 3),
                "load_start": self._start_load,
                "load_end": _load(),
            },
            "tables": self.tables,
            "headlines": [asdict(h) for h in self.headlines],
            "data": _plain(self.data),
        }

    def write(self, path: Path | None = None) -> Path:
        """Write the JSON (staged and renamed) to ``path`` or ``benchmarks/results/<name>.json``.

        Refuses to overwrite a file that is not a benchmark result."""
        path = Path(path) if path is not None else RESULTS_DIR / f"{self.name}.json"
        if path.exists() and not is_result(path):
            raise FileExistsError(f"{path} exists and is not a benchmark result: not overwriting it")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(self.payload(), indent=1, allow_nan=True) + "\n")
        os.replace(tmp, path)
        print(f"wrote {path}", file=sys.stderr)
        return path

    def print(self) -> None:
        """The tables on the console (rich), formatted as in RESULTS.md."""
        from rich.console import Console
        from rich.table import Table

        con = Console(width=220)
        for t in self.tables:
            columns = columns_of(t)
            table = Table(title=t["title"])
            for c in columns:
                table.add_column(c.label, justify="right")
            for row in t["rows"]:
                table.add_row(*(cell(row, c) for c in columns))
            con.print(table)
            if t["note"]:
                con.print(t["note"])


def columns_of(table: dict[str, Any]) -> list[Column]:
    """The :class:`Column` list of a table as stored in the JSON."""
    return [Column(**{**c, "ratio_of": tuple(c["ratio_of"]) if c["ratio_of"] else None}) for c in table["columns"]]


def lookup(row: dict[str, Any], key: str) -> Any:
    """``row[key]``, following dots into nested dicts."""
    value: Any = row
    for part in key.split("."):
        value = value[part]
    return value


def cell(row: dict[str, Any], c: Column) -> str:
    """One formatted cell: numbers scaled and formatted, None as ``-``, lists space-separated."""
    value = lookup(row, c.key)
    if value is None:
        return "-"
    if isinstance(value, bool) or not isinstance(value, int | float | list):
        return str(value)
    if isinstance(value, list):
        return " ".join(cell({"v": v}, Column("v", "", c.fmt, c.scale)) for v in value)
    return format(value * c.scale if c.scale != 1.0 else value, c.fmt)


def is_result(path: Path) -> bool:
    """Whether ``path`` is a JSON file this module wrote."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("schema") == SCHEMA


def provenance() -> dict[str, Any]:
    """Versions, commit, machine and command line of this process."""
    return {
        "command": shlex.join(getattr(sys, "orig_argv", [sys.executable, *sys.argv])),
        "cwd": os.getcwd(),
        "morphquad": _version("morphquad"),
        "git": _git(),
        "python": platform.python_version(),
        "numpy": _version("numpy"),
        "numba": _version("numba"),
        "scipy": _version("scipy"),
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "memory_gb": _memory_gb(),
        "env": {k: v for k, v in sorted(os.environ.items()) if k.startswith(ENV_PREFIXES)},
    }


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _git() -> dict[str, Any]:
    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", *args], cwd=HERE.parent, capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git(
        "status",
        "--porcelain",
        "--untracked-files=no",
        "--",
        "src",
        "benchmarks",
        "pyproject.toml",
        ":(exclude)benchmarks/results",
        ":(exclude)benchmarks/RESULTS.md",
    )
    return {"commit": commit, "dirty": bool(status) if status is not None else None}


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _memory_gb() -> float | None:
    try:
        return round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1)
    except (ValueError, OSError, AttributeError):
        return None


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _utc_now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _first_paragraph(doc: str) -> str:
    return " ".join((doc or "").strip().split("\n\n")[0].split())


def _plain(x: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays as Python numbers and lists, tuples as lists."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if hasattr(x, "tolist"):
        return x.tolist()
    return x
