"""Sweep results on disk: one Parquet part per finished case (``parts/<case_id>.parquet``, written
atomically, so a crash or Ctrl-C never leaves a torn file and a rerun skips what is there), and the
consolidated ``results.parquet`` (one row per case of the sweep, its provenance in the file's
metadata under the key ``morphquad``), a summary and figures beside it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from morphquad.io_utils import atomic_write, atomic_write_text, to_json

METADATA_KEY = b"morphquad"
PASS_STATUSES = ("feasible", "passed")


def _normalise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One type per column across rows: text wins over numbers, floats over ints, so that every
    part and the consolidated file share a schema."""
    keys: list[str] = []
    seen = set()
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                keys.append(k)
    kinds: dict[str, str] = {}
    for k in keys:
        vals = [r.get(k) for r in rows if r.get(k) is not None]
        if any(isinstance(v, str) for v in vals):
            kinds[k] = "str"
        elif any(isinstance(v, float) for v in vals):
            kinds[k] = "float"
        elif vals and all(isinstance(v, bool) for v in vals):
            kinds[k] = "bool"
        else:
            kinds[k] = "int" if vals else "null"
    out = []
    for r in rows:
        row = {}
        for k in keys:
            v = r.get(k)
            if v is not None:
                kind = kinds[k]
                if kind == "str":
                    v = v if isinstance(v, str) else json.dumps(v)
                elif kind == "float":
                    v = float(v)
            row[k] = v
        out.append(row)
    return out


def write_table(path: Path, rows: list[dict[str, Any]], metadata: dict[str, Any] | None = None) -> Path:
    """Rows as a Parquet file, atomically (``metadata`` as JSON under ``morphquad``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(_normalise(rows))
    if metadata is not None:
        table = table.replace_schema_metadata({METADATA_KEY: to_json(metadata).encode()})
    return atomic_write(path, lambda fh: pq.write_table(table, fh))


def write_part(parts_dir: Path, row: dict[str, Any]) -> Path:
    """The part of one finished case."""
    return write_table(parts_dir / f"{row['case_id']}.parquet", [row])


def finished_ids(parts_dir: Path, recorded: Callable[[str], bool] | None = None) -> set[str]:
    """Case ids with a readable part (a damaged part is ignored, so its case runs again); with
    ``recorded`` (``parts/NAME`` -> bool: in the folder's manifest, unchanged), only the parts
    morphquad wrote count."""
    import pyarrow.parquet as pq

    out = set()
    for p in parts_dir.glob("*.parquet"):
        if recorded is not None and not recorded(f"{parts_dir.name}/{p.name}"):
            continue
        try:
            pq.read_metadata(p)
        except Exception:
            continue
        out.add(p.stem)
    return out


def read_parts(parts_dir: Path, ids: Iterable[str]) -> list[dict[str, Any]]:
    """The rows of the given cases, in that order (missing parts skipped)."""
    import pyarrow.parquet as pq

    rows = []
    for cid in ids:
        p = parts_dir / f"{cid}.parquet"
        if p.is_file():
            rows += pq.read_table(p).to_pylist()
    return rows


def read_results(path: str | Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The rows and the provenance of a ``results.parquet``."""
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    meta = table.schema.metadata or {}
    return table.to_pylist(), json.loads(meta.get(METADATA_KEY, b"{}"))


def _median(xs: list[float]) -> float:
    xs = sorted(x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x)))
    if not xs:
        return float("nan")
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


KEY_METRICS = (
    "plan.lap_time_s",
    "flight.position_rmse_settled_m",
    "flight.min_clearance_m",
    "flight.rotor_saturation_fraction",
    "plan.map.clearance.distance_m",
    "plan.map.stages_s.total_s",
    "wall_time_s",
)


def summarise(rows: list[dict[str, Any]], varied: tuple[str, ...]) -> list[dict[str, Any]]:
    """One line per combination of the varied fields (seeds pooled): cases, statuses, pass rate and
    the medians of the key metrics present."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        key = tuple(r.get(f"param.{f}") for f in varied)
        groups.setdefault(key, []).append(r)
    out = []
    for key, rs in groups.items():
        line: dict[str, Any] = {f: v for f, v in zip(varied, key, strict=True)}
        statuses: dict[str, int] = {}
        for r in rs:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        line["cases"] = len(rs)
        line["statuses"] = statuses
        line["pass_rate"] = sum(statuses.get(s, 0) for s in PASS_STATUSES) / len(rs)
        for m in KEY_METRICS:
            vals = [float(r[m]) for r in rs if isinstance(r.get(m), (int, float))]
            if vals:
                line[f"median {m}"] = _median(vals)
        out.append(line)
    return out


def summary_markdown(name: str, lines: list[dict[str, Any]], varied: tuple[str, ...]) -> str:
    """The summary as a Markdown table."""
    metrics = [m for m in KEY_METRICS if any(f"median {m}" in x for x in lines)]
    head = [*varied, "cases", "pass rate", *[f"median {m}" for m in metrics], "statuses"]
    out = [f"# sweep '{name}'", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for x in lines:
        cells = [str(x.get(f)) for f in varied] + [str(x["cases"]), f"{100 * x['pass_rate']:.0f} %"]
        cells += [f"{x.get(f'median {m}', float('nan')):.4g}" for m in metrics]
        cells.append(", ".join(f"{k} {v}" for k, v in sorted(x["statuses"].items())))
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def write_summary(out_dir: Path, name: str, rows: list[dict[str, Any]], varied: tuple[str, ...]) -> list[Path]:
    """``summary.md``, ``summary.json`` and the figures (one per varied field)."""
    lines = summarise(rows, varied)
    paths = [
        atomic_write_text(out_dir / "summary.md", summary_markdown(name, lines, varied)),
        atomic_write_text(
            out_dir / "summary.json", to_json({"sweep": name, "varied": list(varied), "groups": lines}) + "\n"
        ),
    ]
    paths += plot_sweep(out_dir, name, rows, varied)
    return paths


def plot_sweep(out_dir: Path, name: str, rows: list[dict[str, Any]], varied: tuple[str, ...]) -> list[Path]:
    """Per varied field: pass rate and the key metrics against it, one line per combination of the
    other varied fields when there are at most 8 (else their median and range); numbers on a line,
    categories as points."""
    import numpy as np

    from morphquad.report.figures import new_figure, save_figure

    paths = []
    metrics = [
        m
        for m in ("plan.lap_time_s", "flight.position_rmse_settled_m", "flight.min_clearance_m")
        if any(isinstance(r.get(m), (int, float)) for r in rows)
    ]
    for f in varied:
        uniq = sorted(
            {r.get(f"param.{f}") for r in rows if r.get(f"param.{f}") is not None},
            key=lambda v: (isinstance(v, str), v),
        )
        if len(uniq) < 2:
            continue
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in uniq)
        xs = np.array(uniq, dtype=float) if numeric else np.arange(len(uniq))
        others = [g for g in varied if g != f]
        combos = sorted({tuple(str(r.get(f"param.{g}")) for g in others) for r in rows})
        series = combos if others and len(combos) <= 8 else [None]
        fig, ax = new_figure(1 + len(metrics), 1, width_in=7, height_in=2.4 * (1 + len(metrics)), sharex=True)
        for combo in series:
            sub = (
                rows if combo is None else [r for r in rows if tuple(str(r.get(f"param.{g}")) for g in others) == combo]
            )
            label = "all" if combo is None else ", ".join(f"{g}={v}" for g, v in zip(others, combo, strict=True))
            at = [[r for r in sub if r.get(f"param.{f}") == u] for u in uniq]
            rate = np.array([np.mean([r["status"] in PASS_STATUSES for r in a]) if a else np.nan for a in at])
            ax[0, 0].plot(xs, 100 * rate, "o-", label=label)
            for k, m in enumerate(metrics, start=1):
                vals = [[r[m] for r in a if isinstance(r.get(m), (int, float))] for a in at]
                med = np.array([_median(v) for v in vals], dtype=float)
                line = ax[k, 0].plot(xs, med, "o-", label=label)[0]
                if combo is None:
                    lo = np.array([min(v) if v else np.nan for v in vals], dtype=float)
                    hi = np.array([max(v) if v else np.nan for v in vals], dtype=float)
                    ax[k, 0].fill_between(xs, lo, hi, color=line.get_color(), alpha=0.2)
        ax[0, 0].set_ylabel("pass rate [%]"), ax[0, 0].set_ylim(-5, 105)
        ax[0, 0].set_title(f"sweep '{name}': against {f} (median over seeds)")
        ax[0, 0].legend(fontsize=7)
        for k, m in enumerate(metrics, start=1):
            ax[k, 0].set_ylabel(m.split(".", 1)[1])
        ax[-1, 0].set_xlabel(f)
        if not numeric:
            ax[-1, 0].set_xticks(xs, [str(u) for u in uniq], rotation=30, ha="right", fontsize=7)
        safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in f)
        paths.append(save_figure(fig, out_dir / f"sweep_{safe}.png"))
    return paths
