"""A plan file is input like any other: a tampered ``plan.npz`` is refused by name (exit 2), never
a traceback or an allocation sized by the file; a plan flown with a vehicle that cannot have its
arm lengths is refused."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from typer.testing import CliRunner

from morphquad.cli.main import app
from morphquad.errors import InputFileError
from morphquad.planning.plan_file import read_npz
from morphquad.report.plan_report import load_plan

runner = CliRunner()


@pytest.fixture(scope="module")
def plan_arrays(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "p"
    res = runner.invoke(app, ["plan", "paper-fig2-a", "--fast", "--json", "--out", str(out)])
    assert res.exit_code == 0, res.output
    return read_npz(out / "plan.npz")


def _save(path, arrays):
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("status", np.array("maybe"), "not one of feasible, infeasible"),
        ("status", np.array(3), "must be one text"),
        ("mode", np.array("flying"), "not one of morphing, rigid"),
        ("waypoint_times_s", np.zeros(7), "shape (1,)"),
        ("waypoint_centers_m", np.full((1, 3), np.nan), "finite"),
        ("durations_s", None, "longer than the 3600 s"),
        ("coefficients", np.zeros((2, 8, 4), dtype=np.int32), "inconsistent plan arrays"),
        ("limits", np.array('{"max_speed_mps": "fast"}'), "finite number or null"),
        ("limits", np.array("[" * 100 + "]" * 100), "nested more than"),
        ("point_gates", np.array([True, False]), "one boolean"),
        ("vehicle_json", np.array('{"mass_kg": 0.1, "mass_kg": 0.2}'), "appears twice"),
    ],
)
def test_a_tampered_plan_is_refused_naming_the_array(tmp_path, plan_arrays, key, value, message):
    arrays = dict(plan_arrays)
    arrays[key] = arrays["durations_s"] * 1e6 if value is None else value
    f = _save(tmp_path / "plan.npz", arrays)
    with pytest.raises(InputFileError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_plan(f)
    res = runner.invoke(app, ["track", str(f), "--sensors", "ideal"])
    assert res.exit_code == 2 and "Traceback" not in res.output, res.output


def test_array_sizes_are_checked_before_anything_is_allocated(tmp_path, plan_arrays):
    # a member whose header claims 10^12 float64 (8 TB) but holds a few bytes
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)})
    f = tmp_path / "plan.npz"
    _save(f, plan_arrays)
    with zipfile.ZipFile(f, "a") as z:
        z.writestr("huge.npy", buf.getvalue() + b"\0" * 64)
    with pytest.raises(InputFileError, match="larger than allowed"):
        load_plan(f)
    _save(f, {**plan_arrays, "objects": np.array([object()], dtype=object)})
    with pytest.raises(InputFileError, match=r"Python objects|pickle"):
        load_plan(f)


junk = st.one_of(
    hnp.arrays(hnp.scalar_dtypes(), hnp.array_shapes(min_dims=0, max_dims=3, max_side=5), elements={"allow_nan": True}),
    st.text(max_size=20).map(np.array),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_property_any_array_replaced_by_junk_is_refused_or_loads(tmp_path, plan_arrays, data):
    key = data.draw(st.sampled_from(sorted(plan_arrays)))
    value = data.draw(junk)
    f = _save(tmp_path / "plan.npz", {**plan_arrays, key: value})
    try:
        plan = load_plan(f)
    except InputFileError:
        return
    assert np.isfinite(plan.lap_time_s) and plan.lap_time_s <= 3600


def test_a_plan_flown_with_a_vehicle_that_cannot_have_its_arm_is_refused(tmp_path, plan_arrays):
    f = _save(tmp_path / "plan.npz", plan_arrays)
    res = runner.invoke(app, ["track", str(f), "--vehicle", "cpc", "--sensors", "ideal"])
    assert res.exit_code == 2 and "'cpc' (rigid, arm 0.150..0.150 m) cannot" in res.output, res.output
