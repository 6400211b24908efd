"""The benchmark results pipeline: ``benchmarks/_results.py`` writes one JSON per benchmark,
``benchmarks/results.py`` turns them into ``benchmarks/RESULTS.md`` and the README's headline
table; the committed pages are what the committed JSON gives."""

import json
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"
sys.path.insert(0, str(BENCH))

import _results  # noqa: E402
import results  # noqa: E402


def _run(tmp_path):
    run = _results.Run("demo-bench", "A benchmark", "What it measures.\n\nDetails not on the page.")
    run.table(
        "Timings",
        [
            _results.col("case"),
            _results.col("ours_s", "ours (ms)", ".1f", 1e3),
            _results.col("peer_s", "peer (ms)", ".1f", 1e3),
            _results.ratio("ratio", "ours / peer", ours="ours_s", peer="peer_s", fmt=".2f"),
            _results.col("nested.mm", "clearance (mm)", ".1f", 1e3),
        ],
        [{"case": "a|b", "ours_s": 0.0842, "peer_s": 0.126, "ratio": 0.0842 / 0.126, "nested": {"mm": None}}],
    )
    run.headline("Case a", "84 ms", peer="peer 126 ms", ratio=0.0842 / 0.126)
    return run, run.write(tmp_path / "demo-bench.json")


def test_a_result_file_carries_its_provenance(tmp_path):
    _, path = _run(tmp_path)
    doc = json.loads(path.read_text())
    prov = doc["provenance"]
    assert doc["schema"] == _results.SCHEMA and doc["benchmark"] == "demo-bench"
    assert doc["description"] == "What it measures."
    for key in ("command", "morphquad", "git", "python", "numpy", "numba", "scipy", "cpu", "cpu_count"):
        assert prov[key], key
    assert len(prov["load_start"]) == 3 and len(prov["load_end"]) == 3
    assert prov["started_utc"] <= prov["finished_utc"]
    assert not list(tmp_path.glob(".*.tmp"))  # staged and renamed


def test_every_ratio_stands_beside_both_figures(tmp_path):
    _, path = _run(tmp_path)
    page = results.render_page([json.loads(path.read_text())])
    assert "| a\\|b | 84.2 | 126.0 | 0.67 | - |" in page
    assert "load average" in page and "numba" in page
    run = _results.Run("x", "x")
    with pytest.raises(ValueError, match="peer_s"):
        run.table("t", [_results.col("ours_s"), _results.ratio("r", "r", ours="ours_s", peer="peer_s")], [])
    with pytest.raises(KeyError):
        run.table("t", [_results.col("missing")], [{"other": 1}])


def test_a_result_never_overwrites_a_file_it_did_not_write(tmp_path):
    other = tmp_path / "notes.json"
    other.write_text('{"mine": true}\n')
    run, _ = _run(tmp_path)
    with pytest.raises(FileExistsError):
        run.write(other)
    assert other.read_text() == '{"mine": true}\n'
    run.write(tmp_path / "demo-bench.json")  # its own file: rewritten


def test_headline_table_replaces_only_the_text_between_its_markers(tmp_path):
    _, path = _run(tmp_path)
    table = results.render_headlines([json.loads(path.read_text())])
    assert "| Case a | 84 ms | peer 126 ms | 0.67 |" in table
    readme = f"intro\n{results.START}\nold\n{results.END}\ntail\n"
    assert results.with_headlines(readme, table) == f"intro\n{results.START}\n{table}{results.END}\ntail\n"
    assert results.with_headlines("no markers\n", table) == "no markers\n"


def test_committed_pages_are_what_the_committed_json_gives():
    docs = results.load_results()
    assert results.PAGE.read_text() == results.render_page(docs), "run: python benchmarks/results.py"
    readme = results.README.read_text()
    assert results.START in readme
    assert readme == results.with_headlines(readme, results.render_headlines(docs)), "run: python benchmarks/results.py"
