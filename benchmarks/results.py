"""Write ``benchmarks/RESULTS.md`` (and the README's headline table) from ``benchmarks/results/*.json``.

Run: ``python benchmarks/results.py`` (render only), ``python benchmarks/results.py --run [NAME ...]``
(run the benchmarks' commands below one after another first, then render), ``--list`` (print the
commands), ``--check`` (exit 1 if RESULTS.md or the README's table differ from what the JSON gives).

Every JSON file comes from :mod:`_results` (one per benchmark); the page has one section per
file, in the order of :data:`BENCHMARKS` and then by name, with the machine, versions and load
of that run above its tables.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

from _results import RESULTS_DIR, cell, columns_of, is_result

HERE = Path(__file__).resolve().parent
PAGE = HERE / "RESULTS.md"
README = HERE.parent / "README.md"
START, END = "<!-- headline-results:start -->", "<!-- headline-results:end -->"

# name: the one command that writes benchmarks/results/<name>.json (run from the repository root)
BENCHMARKS = {
    "startup": "python benchmarks/startup.py --runs 10",
    "cold_start": "python benchmarks/cold_start.py --runs 3 --pairs 5",
    "plan": "python benchmarks/plan.py --runs 5",
    "peers": "python benchmarks/peers.py --pairs 7 --cases "
    "multiprisma-point,multiprisma-frame,multiprisma-point-oneshot,split-s-oneshot,split-s --whole-process",
    "busy_core": "python benchmarks/busy_core.py --runs 5",
    "track": "python benchmarks/track.py --runs 3",
    "robustness": "python benchmarks/robustness.py --seeds 3",
    "full_gap": "python benchmarks/full_gap.py --cases fig2,seven-stage,split-s,random --whole-process",
    "maps": "python benchmarks/maps.py --seeds 20 --scale",
    "map_flights": "python benchmarks/map_flights.py --seeds 1",
    "realtime": "python benchmarks/realtime.py --busy",
    "realtime_attitude": "python benchmarks/realtime.py --busy --setpoint attitude",
    "identify_arm": "python benchmarks/identify_arm.py --runs 3",
    "full_solvers": "python benchmarks/full_solvers.py",
    "full_cpc": "python benchmarks/full_cpc.py",
}


def load_results(directory: Path = RESULTS_DIR) -> list[dict[str, Any]]:
    """Every result document in ``directory``: the registered benchmarks first, then by name."""
    docs = [json.loads(p.read_text()) for p in sorted(directory.glob("*.json")) if is_result(p)]
    order = {name: i for i, name in enumerate(BENCHMARKS)}
    return sorted(docs, key=lambda d: (order.get(d["benchmark"], len(order)), d["benchmark"]))


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _load(xs: list[float]) -> str:
    return " / ".join(f"{x:.2f}" for x in xs)


def machine_line(prov: dict[str, Any]) -> str:
    """The run's machine, versions and load in two lines of markdown."""
    git = prov.get("git") or {}
    commit = (git.get("commit") or "unknown")[:10] + (" (uncommitted changes)" if git.get("dirty") else "")
    when = prov["started_utc"][:16].replace("T", " ")
    return (
        f"{when} UTC, {prov['wall_s']:.0f} s; {prov['cpu']}, {prov['cpus_usable']} of "
        f"{prov['cpu_count']} cores usable, {prov.get('memory_gb')} GB; load average (1/5/15 min) "
        f"{_load(prov['load_start'])} at the start, {_load(prov['load_end'])} at the end.  \n"
        f"morphquad {prov['morphquad']} at `{commit}`, Python {prov['python']}, numpy {prov['numpy']}, "
        f"numba {prov['numba']}, scipy {prov['scipy']}"
        + ("".join(f", `{k}={v}`" for k, v in prov["env"].items()) if prov.get("env") else "")
        + "."
    )


def render_table(table: dict[str, Any]) -> list[str]:
    """One result table as markdown lines."""
    columns = columns_of(table)
    lines = [f"**{table['title']}**", ""]
    lines.append("| " + " | ".join(_md_cell(c.label) for c in columns) + " |")
    lines.append("|" + "|".join("---" if i == 0 else "---:" for i in range(len(columns))) + "|")
    for row in table["rows"]:
        lines.append("| " + " | ".join(_md_cell(cell(row, c)) for c in columns) + " |")
    if table.get("note"):
        lines += ["", table["note"]]
    return [*lines, ""]


def render_page(docs: list[dict[str, Any]]) -> str:
    """RESULTS.md: the commands, then one section per benchmark."""
    lines = [
        "# Benchmark results",
        "",
        "Written by `python benchmarks/results.py` from `benchmarks/results/*.json`; do not edit by hand.",
        "Each section is one run of one benchmark, with the machine, the versions and the load",
        "average of that run. Timings depend on the machine and its load: compare the ratios to the",
        "peer measured in the same run (every ratio stands beside both of its figures).",
        "",
        "Re-run everything (one command per benchmark, run from the repository root; the JSON files",
        "are rewritten and this page regenerated): `python benchmarks/results.py --run`, or one of",
        "",
        "```sh",
        *BENCHMARKS.values(),
        "python benchmarks/results.py   # regenerate this page from the JSON",
        "```",
        "",
    ]
    if docs:
        lines += ["Sections: " + ", ".join(f"[{d['title']}](#{d['benchmark']})" for d in docs) + ".", ""]
    for d in docs:
        prov = d["provenance"]
        lines += [f'<a id="{d["benchmark"]}"></a>', "", f"## {d['title']}", ""]
        if d.get("description"):
            lines += [d["description"], ""]
        lines += [f"Command: `{prov['command']}`  ", machine_line(prov), ""]
        for table in d["tables"]:
            lines += render_table(table)
    return "\n".join(lines).rstrip() + "\n"


def render_headlines(docs: list[dict[str, Any]]) -> str:
    """The README's short headline table (between its markers)."""
    rows = ["| Measure | morphquad | Compared with, same run | Ratio |", "|---|---:|---:|---:|"]
    for d in docs:
        for h in d.get("headlines", []):
            r = "-" if h["ratio"] is None else f"{h['ratio']:.2f}"
            rows.append("| " + " | ".join(_md_cell(x) for x in (h["measure"], h["value"], h["peer"] or "-", r)) + " |")
    return "\n".join(rows) + "\n"


def with_headlines(readme: str, table: str) -> str:
    """``readme`` with the text between the headline markers replaced by ``table``."""
    pattern = re.compile(re.escape(START) + r"\n.*?" + re.escape(END), re.S)
    if not pattern.search(readme):
        return readme
    return pattern.sub(lambda _: f"{START}\n{table}{END}", readme)


def run_benchmarks(names: list[str]) -> int:
    """Run the registered commands of ``names`` in turn; the number that failed."""
    failed = 0
    for name in names:
        cmd = BENCHMARKS[name]
        print(f"$ {cmd}", file=sys.stderr, flush=True)
        argv = shlex.split(cmd)
        argv[0] = sys.executable
        if subprocess.run(argv, cwd=HERE.parent, check=False).returncode != 0:
            print(f"{name}: failed (its previous JSON, if any, is kept)", file=sys.stderr)
            failed += 1
    return failed


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", nargs="*", metavar="NAME", default=None, help=f"run these first (all: {list(BENCHMARKS)})")
    ap.add_argument("--list", action="store_true", help="print the benchmark commands and exit")
    ap.add_argument("--check", action="store_true", help="exit 1 if the pages are not what the JSON gives")
    args = ap.parse_args()
    if args.list:
        print("\n".join(BENCHMARKS.values()))
        return 0
    failed = 0
    if args.run is not None:
        unknown = sorted(set(args.run) - set(BENCHMARKS))
        if unknown:
            ap.error(f"unknown benchmarks {unknown}; known: {list(BENCHMARKS)}")
        failed = run_benchmarks(args.run or list(BENCHMARKS))
    docs = load_results()
    page = render_page(docs)
    readme = README.read_text()
    new_readme = with_headlines(readme, render_headlines(docs))
    if args.check:
        stale = [str(p) for p, new in ((PAGE, page), (README, new_readme)) if not p.exists() or p.read_text() != new]
        if stale:
            print(f"out of date (run python benchmarks/results.py): {', '.join(stale)}", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(page)
    if new_readme != readme:
        README.write_text(new_readme)
    print(f"wrote {PAGE} ({len(docs)} benchmarks)", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
