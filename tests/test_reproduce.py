import pytest

from morphquad.report.reproduce import ReproduceOptions, reproduce


def test_reproduce_writes_a_report(tmp_path):
    md = reproduce(tmp_path, ReproduceOptions(two_stage=False, rotorpy=False, bound=False))
    text = md.read_text()
    for needle in ("Fig. 2", "Fig. 3", "Figs. 4-5", "Split-S", "Limits and assumptions", "19.77", "10.0168",
                   "TOGT two-stage", "improved"):
        assert needle in text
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
