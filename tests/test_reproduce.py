import pytest

from morphquad.report.reproduce import ReproduceOptions, reproduce


def test_reproduce_writes_a_report(tmp_path):
    from morphquad.model import get_preset
    from morphquad.planning import Planner, PlannerOptions
    from morphquad.scenarios import load_scenario

    md = reproduce(tmp_path, ReproduceOptions(two_stage=False, rotorpy=False, bound=False))
    text = md.read_text()
    for needle in ("Fig. 2", "Fig. 3", "Figs. 4-5", "Split-S", "Limits and assumptions", "TOGT two-stage"):
        assert needle in text
    # the report's numbers are this run's: the Fig. 2(a) row holds the laps planned here
    sc, v = load_scenario("paper-fig2-a"), get_preset("morphing")
    m = Planner(PlannerOptions(two_stage=False)).plan(sc, v)
    r = Planner(PlannerOptions(rigid=True, two_stage=False)).plan(sc, v)
    row = next(line for line in text.splitlines() if line.startswith("| paper-fig2-a |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == f"{m.lap_time_s:.3f}" and cells[2] == f"{r.lap_time_s:.3f}"
    assert float(cells[3]) == pytest.approx(100 * (r.lap_time_s - m.lap_time_s) / r.lap_time_s, abs=0.01)
    # the one-shot columns are one-shot plans (they were refined ones when the planner's default
    # became the refined plan): here m and r are one-shot, so the reductions agree
    red_t, red_l = (float(x) for x in cells[9].split("/"))
    assert red_t == pytest.approx(float(cells[3]), abs=0.006) and red_l == pytest.approx(float(cells[7]), abs=0.006)
    ss, cpc = load_scenario("split-s"), get_preset("cpc")
    one = Planner(PlannerOptions(rigid=True, two_stage=False)).plan(ss, cpc)
    two = Planner(PlannerOptions(rigid=True)).plan(ss, cpc)
    peers = {
        line.split("|")[1].strip(): line.split("|")[2].strip() for line in text.splitlines() if "| morphquad " in line
    }
    assert peers["morphquad one-shot"] == f"{one.lap_time_s:.3f}"
    assert peers["morphquad two-stage"] == f"{two.lap_time_s:.3f}"
    assert (tmp_path / "interactive_3d.html").stat().st_size > 1_000_000
    html = (tmp_path / "report.html").read_text()
    assert html.startswith("<!DOCTYPE html>") and "data:image/png;base64," in html
    assert len(list(tmp_path.glob("*.png"))) >= 8


@pytest.mark.slow
def test_reproduce_full(tmp_path):
    md = reproduce(tmp_path)
    text = md.read_text()
    assert "| morphquad | improved |" in text and "| morphquad | paper |" in text
    assert "| rotorpy | improved |" in text or "RotorPy rows: not run" in text
    assert (tmp_path / "report.html").stat().st_size > 100_000  # figures embedded
