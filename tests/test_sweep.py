"""``morphquad sweep``: expansion and ids, validation before work, Dask runs, Parquet rows,
resume, failed cases as rows, the summary and figures."""

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from morphquad.cli.main import app
from morphquad.errors import InputFileError
from morphquad.sweep.loading import builtin_sweeps, load_sweep
from morphquad.sweep.results import finished_ids, read_results
from morphquad.sweep.spec import parse_sweep

TINY = """
name = "tiny"
task = "plan"
[base]
scenario = "paper-fig2-a"
"planner.two_stage" = false
[[axes]]
field = "vehicle.arm_length_min_m"
values = [0.11, 0.15]
[[axes]]
field = "planner.rigid"
values = [false, true]
"""


def test_cases_are_the_grid_with_stable_ids():
    spec = parse_sweep(TINY, "t")
    cases = spec.cases()
    assert len(cases) == 4 and len({c.case_id for c in cases}) == 4
    assert [c.case_id for c in cases] == [c.case_id for c in parse_sweep(TINY, "other").cases()]
    m = cases[0].mapping
    assert m["scenario"] == "paper-fig2-a" and m["task"] == "plan" and m["seed"] == 0
    assert spec.varied == ("vehicle.arm_length_min_m", "planner.rigid")


def test_random_axes_are_seeded():
    text = (
        TINY + '[random]\nsamples = 3\nseed = 4\n[[random.axes]]\nfield = "plant.mass_scale"\nlow = 0.9\nhigh = 1.1\n'
    )
    a, b = parse_sweep(text, "a").cases(), parse_sweep(text, "b").cases()
    assert len(a) == 12 and [c.case_id for c in a] == [c.case_id for c in b]
    masses = {c.mapping["plant.mass_scale"] for c in a}
    assert len(masses) == 3 and all(0.9 <= x <= 1.1 for x in masses)


@pytest.mark.parametrize(
    "bad, needle",
    [
        ('name = "x"\n[base]\nscenario = "paper-fig2-a"\n[[axes]]\nfield = "vehicle.wings"\nvalues = [1]', "wings"),
        ('name = "x"\n[base]\nscenario = "paper-fig2-a"\n[[axes]]\nfield = "planner.fastest"\nvalues = [1]', "fastest"),
        ('name = "x"\n[base]\nscenario = "paper-fig2-a"\ncolour = 3', "colour"),
        ('name = "x"\ntask = "fly"\n[base]\nscenario = "paper-fig2-a"', "task"),
        ('name = "x"\n[[axes]]\nfield = "seed"\nvalues = [1]', "scenario"),
    ],
)
def test_bad_sweep_files_name_the_field(bad, needle):
    with pytest.raises(InputFileError, match=needle):
        parse_sweep(bad, "bad.toml")


def test_bad_values_are_refused_before_any_work(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(TINY.replace("[0.11, 0.15]", "[0.11, -0.15]"))
    r = CliRunner().invoke(app, ["sweep", str(f), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "arm_length_min_m" in r.output, r.output
    assert not (tmp_path / "o" / "parts").exists() or not list((tmp_path / "o" / "parts").iterdir())


def test_builtin_sweeps_are_valid():
    names = [n for n, _ in builtin_sweeps()]
    assert {"robustness", "arm-range"} <= set(names)
    assert len(load_sweep("robustness").cases()) == 10 * 11 * 3
    r = CliRunner().invoke(app, ["sweep", "arm-range", "--dry-run", "--json"])
    assert r.exit_code == 0 and json.loads(r.output)["cases"] == 14


def test_sweep_runs_on_dask_resumes_and_keeps_failures_as_rows(tmp_path):
    f = tmp_path / "s.toml"
    # the second scenario cannot be passed by the rigid 0.2 m frame: a 'refused' row, not a lost sweep
    f.write_text(
        TINY.replace('scenario = "paper-fig2-a"\n', "")
        .replace(
            '[[axes]]\nfield = "vehicle',
            '[[axes]]\nfield = "scenario"\nvalues = ["paper-fig2-a", '
            '"paper-fig3-seven-stage"]\n[[axes]]\nfield = "vehicle',
        )
        .replace("[0.11, 0.15]", "[0.11]")
    )
    out = tmp_path / "o"
    r = CliRunner().invoke(app, ["sweep", str(f), "--out", str(out), "--workers", "2", "--json"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    assert data["cases"] == 4 and data["ran"] == 4 and data["workers"] == 2
    rows, meta = read_results(out / "results.parquet")
    assert len(rows) == 4 and meta["sweep"] == "tiny" and "morphquad_version" in meta["provenance"]
    by = {(x["param.scenario"], x["param.planner.rigid"]): x for x in rows}
    assert by[("paper-fig2-a", False)]["status"] == "feasible"
    assert by[("paper-fig2-a", False)]["plan.lap_time_s"] < by[("paper-fig2-a", True)]["plan.lap_time_s"]
    refused = by[("paper-fig3-seven-stage", True)]
    assert refused["status"] == "refused" and "impassable" in refused["error"]
    assert json.loads(rows[0]["vehicle_json"])["mass_kg"] == pytest.approx(0.85)
    assert (out / "summary.md").is_file() and list(out.glob("sweep_*.png"))
    # a rerun resumes: nothing runs again, the results are the same rows
    r = CliRunner().invoke(app, ["sweep", str(f), "--out", str(out), "--json"])
    assert r.exit_code == 0 and json.loads(r.output)["ran"] == 0 and json.loads(r.output)["skipped"] == 4
    # every part is in the folder's manifest: the sweep can prove it wrote them
    from morphquad.outputs import read_manifest

    manifest = read_manifest(out)
    assert manifest is not None
    assert sorted(p.name for p in (out / "parts").glob("*.parquet")) == sorted(
        rel.split("/")[1] for rel in manifest if rel.startswith("parts/")
    )
    # a part changed since (torn, edited, replaced) is not morphquad's any more: refused before
    # any work, named, kept; moved away, its case runs again, nothing duplicated
    part = next((out / "parts").glob("*.parquet"))
    part.write_bytes(b"PAR1 torn")
    assert part.stem not in finished_ids(out / "parts")
    r = CliRunner().invoke(app, ["sweep", str(f), "--out", str(out), "--workers", "1", "--json"])
    assert r.exit_code == 2 and f"parts/{part.name}" in r.output and "did not write" in r.output, r.output
    assert part.read_bytes() == b"PAR1 torn"
    part.rename(tmp_path / "torn.parquet")
    # a file of the user's in parts/ (even a Parquet one) is neither read as a result nor touched
    mine = out / "parts" / "mine.parquet"
    mine.write_bytes((tmp_path / "torn.parquet").read_bytes())
    r = CliRunner().invoke(app, ["sweep", str(f), "--out", str(out), "--workers", "1", "--json"])
    assert r.exit_code == 0 and json.loads(r.output)["ran"] == 1
    assert len(read_results(out / "results.parquet")[0]) == 4 and mine.read_bytes() == b"PAR1 torn"
    assert "parts/mine.parquet" not in (read_manifest(out) or {}) and f"parts/{part.name}" in (read_manifest(out) or {})
    # another sweep into the same folder is refused
    f2 = tmp_path / "s2.toml"
    f2.write_text(TINY.replace("tiny", "other"))
    r = CliRunner().invoke(app, ["sweep", str(f2), "--out", str(out)])
    assert r.exit_code == 2 and "different sweep" in r.output
    # the sweep's own summary, edited by the user, is theirs now: a rerun refuses, naming it
    (out / "summary.md").write_text("my analysis")
    r = CliRunner().invoke(app, ["sweep", str(f), "--out", str(out), "--json"])
    assert r.exit_code == 2 and "summary.md" in r.output and (out / "summary.md").read_text() == "my analysis"


def test_a_sweep_into_a_folder_that_is_not_a_sweeps_is_refused_before_any_work(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(TINY)
    out = tmp_path / "mine"
    out.mkdir()
    (out / "summary.md").write_text("my own summary")
    r = CliRunner().invoke(app, ["sweep", str(f), "--out", str(out)])
    assert r.exit_code == 2 and "did not write" in r.output and str(out) in r.output
    assert sorted(p.name for p in out.iterdir()) == ["summary.md"]
    assert (out / "summary.md").read_text() == "my own summary"


@pytest.mark.parametrize("extra", [{}, {"summary.md": "mine", "results.parquet": "x", "summary.json": "{}"}])
def test_a_folder_without_a_manifest_is_refused_even_with_the_sweeps_own_toml(tmp_path, extra):
    """The sweep file copied into the folder proves nothing: only a manifest says which files
    morphquad wrote, so the user's results beside it are never overwritten (exit 2, named)."""
    out = tmp_path / "F"
    out.mkdir()
    (out / "sweep.toml").write_text(TINY)
    for name, text in extra.items():
        (out / name).write_text(text)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    r = CliRunner().invoke(app, ["sweep", str(out / "sweep.toml"), "--out", str(out), "--workers", "1"])
    assert r.exit_code == 2 and "did not write" in r.output and "no manifest" not in r.output
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_morphquad_folder_that_is_not_a_sweeps_is_refused(tmp_path):
    from morphquad.outputs import record_files

    out = tmp_path / "plan"
    out.mkdir()
    (out / "summary.md").write_text("a plan's summary")
    record_files(out, [out / "summary.md"])
    f = tmp_path / "s.toml"
    f.write_text(TINY)
    r = CliRunner().invoke(app, ["sweep", str(f), "--out", str(out)])
    assert r.exit_code == 2 and "not a sweep's" in r.output and "no sweep.toml" in r.output
    assert (out / "summary.md").read_text() == "a plan's summary"


def test_cost_estimate_orders_long_flights_first():
    """Longest-first scheduling: a flight costs more than its plan, a long track more than a hop,
    RotorPy with aerodynamics (an identification lap too) more than our plant; a bad name is 0."""
    from morphquad.sweep.cases import cost_estimate

    hop_plan = cost_estimate({"scenario": "paper-fig2-a", "task": "plan"})
    hop_flight = cost_estimate({"scenario": "paper-fig2-a", "task": "plan+track"})
    track_flight = cost_estimate({"scenario": "paper-fig3-seven-stage", "task": "plan+track"})
    aero = cost_estimate({"scenario": "paper-fig3-seven-stage", "task": "track", "condition": "rotorpy-aero"})
    assert 0 < hop_plan < hop_flight < track_flight < aero
    assert hop_flight == pytest.approx(4 * hop_plan)
    assert cost_estimate({"scenario": "no-such-scenario"}) == 0.0


def test_random_track_names_resolve_to_the_seeded_track():
    from morphquad.errors import InputFileError
    from morphquad.scenarios.random import random_track, scenario_or_random_track

    assert scenario_or_random_track("random-3").text == random_track(3).text
    assert scenario_or_random_track("random-3", "cpc").vehicle == "cpc"
    assert scenario_or_random_track("slot").name == "slot"
    with pytest.raises(InputFileError, match="random-x"):
        scenario_or_random_track("random-x")


def test_values_have_the_type_of_their_field():
    with pytest.raises(InputFileError, match=r"planner\.two_stage must be true or false \(not a string\)"):
        parse_sweep(TINY.replace('"planner.two_stage" = false', '"planner.two_stage" = "false"'), "s.toml")
    for line, needle in (
        ('"planner.refine_pieces" = 2.5', "whole number"),
        ('seed = "1"', "whole number"),
        ("sensors = 3", "must be a string"),
        ('"vehicle.mass_kg" = "0.9"', "finite number"),
    ):
        with pytest.raises(InputFileError, match=needle):
            parse_sweep(TINY.replace("[base]\n", f"[base]\n{line}\n"), "s.toml")
    bad_axis = TINY.replace("values = [false, true]", 'values = [false, "true"]')
    with pytest.raises(InputFileError, match=r"planner\.rigid must be true or false"):
        parse_sweep(bad_axis, "s.toml")
    uniform_bool = TINY + '[random]\nsamples = 2\n[[random.axes]]\nfield = "planner.two_stage"\nlow = 0\nhigh = 1\n'
    with pytest.raises(InputFileError, match="give 'choices'"):
        parse_sweep(uniform_bool, "s.toml")


def _grid(sizes):
    axes = ""
    for k, n in enumerate(sizes):
        axes += f'[[axes]]\nfield = "{("seed", "vehicle.mass_kg", "disturbance_mps2")[k]}"\n'
        axes += "values = [" + ", ".join(str(0.8 + 1e-4 * i if k else i) for i in range(n)) + "]\n"
    return 'name = "big"\ntask = "plan"\n[base]\nscenario = "slot"\n' + axes


def test_too_many_cases_are_counted_not_built(monkeypatch):
    from morphquad.sweep.spec import SweepSpec

    def never(self):
        raise AssertionError("cases were built")

    monkeypatch.setattr(SweepSpec, "cases", never)
    with pytest.raises(InputFileError, match=r"160000 cases \(400 x 400 x 1 seed"):
        parse_sweep(_grid([400, 400]), "big.toml")
    with pytest.raises(InputFileError, match="1000000000 cases"):
        parse_sweep(_grid([1000, 1000, 1000]), "huge.toml")


def test_a_large_random_sweep_dry_run_reports_progress(tmp_path):
    f = tmp_path / "r.toml"
    f.write_text(
        'name = "r"\ntask = "plan"\n[base]\nscenario = "paper-fig2-a"\n[random]\nsamples = 12000\n'
        '[[random.axes]]\nfield = "vehicle.mass_kg"\nlow = 0.8\nhigh = 0.9\n'
    )
    r = CliRunner().invoke(app, ["sweep", str(f), "--dry-run"])
    assert r.exit_code == 0, r.output
    assert "12000 cases: checking each" in r.stderr and "checked 10000/12000" in r.stderr
    assert "12000 cases" in r.stdout


@pytest.mark.parametrize("address", ["file:///etc/passwd", "tcp://host", "tcp://host:0", "http://h:1", "tcp://:80"])
def test_scheduler_addresses_are_tcp_or_tls_host_port(address):
    r = CliRunner().invoke(app, ["sweep", "arm-range", "--out", "x", "--scheduler", address])
    assert r.exit_code == 2 and "tcp://HOST:PORT or tls://HOST:PORT" in r.output


def test_a_scheduler_that_never_answers_is_refused_after_a_timeout(tmp_path, monkeypatch):
    import socket
    import threading

    from morphquad.sweep import runner

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    held = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])  # accepts, never answers
            except OSError:
                pass

    threading.Thread(target=accept, daemon=True).start()
    monkeypatch.setattr(runner, "HANDSHAKE_TIMEOUT_S", 1.0)
    f = tmp_path / "s.toml"
    f.write_text(TINY)
    try:
        address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
        r = CliRunner().invoke(app, ["sweep", str(f), "--out", str(tmp_path / "o"), "--scheduler", address])
    finally:
        stop.set()
        server.close()
    assert r.exit_code == 2 and "no Dask handshake within 1 s" in r.output, r.output


@settings(max_examples=40, deadline=None)
@given(
    sizes=st.lists(st.integers(1, 3000), min_size=1, max_size=3),
    samples=st.none() | st.integers(1, 200),
    seeds=st.integers(1, 40),
)
def test_property_the_count_is_the_number_of_cases_and_caps_before_building(sizes, samples, seeds):
    from morphquad.sweep.spec import MAX_CASES

    text = _grid(sizes).replace('task = "plan"', f'task = "plan"\nseeds = {list(range(seeds))}')
    if len(sizes) > 0:
        text = text.replace('field = "seed"', 'field = "planner.refine_pieces"').replace(
            "values = [" + ", ".join(str(i) for i in range(sizes[0])) + "]",
            "values = [" + ", ".join(str(1 + i % 16) for i in range(sizes[0])) + "]",
        )
    if samples:
        text += f'[random]\nsamples = {samples}\n[[random.axes]]\nfield = "plant.mass_scale"\nlow = 0.9\nhigh = 1.1\n'
    n = seeds * (samples or 1)
    for s in sizes:
        n *= s
    if n > MAX_CASES:
        with pytest.raises(InputFileError, match=f"{n} cases"):
            parse_sweep(text, "s.toml")
    elif n <= 20_000:
        spec = parse_sweep(text, "s.toml")
        assert spec.file.count() == n == len(spec.cases())


def test_parts_without_a_manifest_entry_are_the_users(tmp_path):
    """A part a user copied in (or one from a sweep that did not record it) is not taken as a
    finished case and not overwritten: the sweep refuses before any work, naming it."""
    from morphquad.outputs import record_files
    from morphquad.sweep.runner import validate_cases

    f = tmp_path / "s.toml"
    f.write_text(TINY)
    out = tmp_path / "o"
    out.mkdir()
    (out / "sweep.toml").write_text(TINY)
    record_files(out, [out / "sweep.toml"])  # this sweep's folder, as a run that stopped early leaves it
    case = validate_cases(load_sweep(str(f)))[0]
    theirs = out / "parts" / f"{case.case_id}.parquet"
    theirs.parent.mkdir()
    theirs.write_bytes(b"the user's own results")
    r = CliRunner().invoke(app, ["sweep", str(f), "--out", str(out), "--workers", "1"])
    assert r.exit_code == 2 and f"parts/{theirs.name}" in r.output, r.output
    assert theirs.read_bytes() == b"the user's own results" and not (out / "results.parquet").exists()
