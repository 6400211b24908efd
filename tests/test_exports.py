"""MCAP recordings (read back with the mcap reader) and the interactive 3-D page."""

import contextlib
import json
import resource
from pathlib import Path

import numpy as np
import pytest

from morphquad.errors import OutputError
from morphquad.flight import FlightOptions, fly_plan, plan_for_tracking
from morphquad.model import get_preset
from morphquad.planning import Planner, PlannerOptions
from morphquad.report.interactive import interactive_html
from morphquad.report.mcap_export import RATE_HZ, write_flight_mcap, write_plan_mcap
from morphquad.scenarios import load_scenario


def _read(path: Path):
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        counts = {c.topic: summary.statistics.channel_message_counts[cid] for cid, c in summary.channels.items()}
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        times: dict[str, list[int]] = {}
        for _schema, channel, message in reader.iter_messages():
            times.setdefault(channel.topic, []).append(message.log_time)
        fh.seek(0)
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    return counts, schemas, times, meta


@pytest.fixture(scope="module")
def flight():
    sc, v = load_scenario("slot"), get_preset("morphing")
    return fly_plan(
        plan_for_tracking(sc, v, planner_options=PlannerOptions(two_stage=False)),
        FlightOptions(seed=0, sensors="mocap"),
    )


def test_plan_mcap_reads_back(tmp_path):
    plan = Planner(PlannerOptions(two_stage=False)).plan(load_scenario("togt-7g-multiprisma"), get_preset("cpc"))
    path = write_plan_mcap(plan, tmp_path / "plan.mcap", {"morphquad_version": "x", "vehicle": {"name": "cpc"}})
    counts, schemas, times, meta = _read(path)
    n = int(np.floor(plan.lap_time_s * RATE_HZ + 1e-9)) + 1
    assert counts["/scene"] == 1 and counts["/tf"] == counts["/frame"] == counts["/state"] == n
    assert schemas["/scene"] == "foxglove.SceneUpdate" and schemas["/tf"] == "foxglove.FrameTransform"
    t = np.array(times["/tf"])
    assert t[0] == 0 and np.all(np.diff(t) > 0) and abs(t[-1] / 1e9 - (n - 1) / RATE_HZ) < 1e-6
    assert meta["morphquad"]["morphquad_version"] == "x" and json.loads(meta["morphquad"]["vehicle"])["name"] == "cpc"


def test_flight_mcap_reads_back(flight, tmp_path):
    path = write_flight_mcap(flight, tmp_path / "flight.mcap", {"seed": 0})
    counts, schemas, times, meta = _read(path)
    assert {"/scene", "/tf", "/tf_plan", "/frame", "/state", "/controller"} <= set(counts)
    assert counts["/controller"] > 10 and schemas["/state"] != "foxglove.SceneUpdate"
    t_end = flight.log.time_s[-1]
    assert abs(max(times["/state"]) / 1e9 - np.floor(t_end * RATE_HZ) / RATE_HZ) < 1e-6
    assert meta["morphquad"]["seed"] == "0"


def test_interactive_page_is_self_contained(flight):
    html = interactive_html(flight.plan, flight)
    import re

    assert "<script" in html and len(html) > 1_000_000  # plotly.js embedded
    assert not re.findall(r"<script[^>]*\bsrc=", html) and not re.findall(r"<link[^>]*\bhref=\"?https?:", html)
    assert "morphquad-3d" in html and "flown" in html


@pytest.mark.slow
def test_interactive_page_draws_offline_in_chromium(flight, offline_page):
    """Debian's chromium, driven by playwright: the page loads from a file with no network and
    plotly draws its WebGL scene with every trace."""
    (traces,), errors, requests, shot = offline_page(
        interactive_html(flight.plan, flight), "document.getElementById('morphquad-3d').data.length"
    )
    assert traces == 5 and not errors
    assert all(u.startswith("file:") for u in requests), requests
    assert len(shot) > 20_000  # a drawn scene, not a blank page


def test_trajectory_csv_writes_every_value_at_9_digits_and_non_finite_cells_empty(tmp_path):
    """The row-format writer gives exactly the per-value text (``%.9g``, empty where not finite:
    a rigid vehicle's servo column), and reads back by name."""
    from morphquad.report.trajectory_csv import COLUMNS, read_trajectory_csv, write_trajectory_csv

    rng = np.random.default_rng(3)
    a = rng.normal(size=(200, len(COLUMNS))) * 10.0 ** rng.uniform(-12, 12, (200, len(COLUMNS)))
    a[:, -1] = np.nan
    a[5, 2], a[9, 0], a[11] = np.inf, -0.0, 0.0
    path = write_trajectory_csv(tmp_path / "t.csv", a)
    expected = ",".join(COLUMNS) + "\n"
    expected += "".join(",".join(f"{v:.9g}" if np.isfinite(v) else "" for v in row) + "\n" for row in a)
    assert path.read_text() == expected
    back = read_trajectory_csv(path)
    np.testing.assert_allclose(back["p_x"], a[:, 1], rtol=1e-8)
    assert np.isnan(np.delete(back["servo_angle"], 11)).all()  # (row 11 is all zeros)


@contextlib.contextmanager
def _file_size_limit(n_bytes: int):
    """A full disk for this process: writes past ``n_bytes`` fail with EFBIG (Python ignores SIGXFSZ)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (n_bytes, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def test_a_full_disk_in_the_mcap_writer_is_an_output_error_naming_the_file(flight, tmp_path):
    """The writer's failed write and its failing close are one OutputError naming the file."""
    plan = Planner(PlannerOptions(two_stage=False)).plan(load_scenario("paper-fig2-a"), get_preset("morphing"))
    for name, write in (
        ("plan.mcap", lambda p: write_plan_mcap(plan, p)),
        ("flight.mcap", lambda p: write_flight_mcap(flight, p)),
    ):
        with _file_size_limit(20_000), pytest.raises(OutputError, match=f"cannot write .*{name}.*disk full"):
            write(tmp_path / name)


def test_plan_onto_a_full_disk_exits_2_and_leaves_nothing(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from morphquad.cli.main import app
    from morphquad.report import mcap_export

    def full(*args, **kwargs):
        raise RuntimeError("FoxgloveError: MCAP error: I/O error from writing, or reading a compression stream")

    monkeypatch.setattr(mcap_export, "_record", full)
    out = tmp_path / "FM"
    r = CliRunner().invoke(app, ["-q", "plan", "paper-fig2-a", "--fast", "--out", str(out)])
    assert r.exit_code == 2 and "plan.mcap" in r.output and "Traceback" not in r.output
    assert not out.exists()
