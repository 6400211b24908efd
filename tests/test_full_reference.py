"""The full-dynamics reference's own pieces: an analytic minimum time it must match, the named
stage layout, the guesses, progress reports (optional extra; skipped with a reason when absent)."""

import dataclasses
import itertools
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from morphquad.cli.main import app
from morphquad.constants import GRAVITY_MPS2
from morphquad.model import get_preset
from morphquad.planning.reference import FullBoundOptions, full_dynamics_optimum, reference_available
from morphquad.scenarios.schema import BoundaryState, Limits, Scenario, Waypoint

pytestmark = pytest.mark.skipif(not reference_available(), reason="optional extra 'reference' (casadi) not installed")


def _symmetric_cpc():
    """The cpc frame with rotor thrusts in [0.5, 1.5] x hover: it climbs and brakes at g / 2."""
    v = get_preset("cpc")
    hover = v.mass_kg * GRAVITY_MPS2 / 4
    k = v.thrust_coeff_n_per_radps2
    return dataclasses.replace(
        v, rotor_speed_min_radps=math.sqrt(0.5 * hover / k), rotor_speed_max_radps=math.sqrt(1.5 * hover / k)
    )


def _hop(rise_m: float, waypoints=()) -> Scenario:
    def rest(z):
        return BoundaryState(np.array([0.0, 0.0, z]), np.zeros(3), np.zeros(3))

    return Scenario("hop", "vertical hop", "cpc", rest(1.0), rest(1.0 + rise_m), tuple(waypoints), Limits())


def test_a_vertical_hop_matches_the_bang_bang_minimum_time():
    """Rest to rest 2 m straight up with the acceleration in [-g/2, g/2]: full thrust for half the
    time, least thrust for the other half: d / 2 = (g / 2) (T / 2)^2 / 2, T = 2 sqrt(d / (g / 2)).  The switch falls on a node
    (even K) and RK4 integrates constant accelerations exactly, so the NLP's optimum is T itself;
    the middle waypoint is passed at T / 2."""
    d = 2.0
    expected = 2.0 * math.sqrt(d / (0.5 * GRAVITY_MPS2))
    mid = Waypoint(np.array([0.0, 0.0, 1.0 + d / 2]), 0.2)
    full = full_dynamics_optimum(
        _hop(d, [mid]), _symmetric_cpc(), options=FullBoundOptions(intervals_per_segment=4, tolerance=1e-9)
    )
    assert full.success, full.status
    assert full.lap_time_s == pytest.approx(expected, rel=1e-6)
    assert full.segment_times_s == pytest.approx([expected / 2, expected / 2], rel=1e-4)
    v = _symmetric_cpc()
    np.testing.assert_allclose(full.rotor_thrust_n[:4], v.rotor_thrust_max_n, rtol=1e-5)
    np.testing.assert_allclose(full.rotor_thrust_n[4:], v.rotor_thrust_min_n, rtol=1e-5)
    np.testing.assert_allclose(full.positions_m[:, :2], 0.0, atol=1e-6)


def test_the_lap_is_the_vehicles_not_the_guess():
    """Halving the climb's thrust margin (rotor range [0.75, 1.25] x hover: g / 4 each way)
    makes the same hop sqrt(2) slower -- the answer follows the limits, not the straight-line guess."""
    v = _symmetric_cpc()
    hover = v.mass_kg * GRAVITY_MPS2 / 4
    k = v.thrust_coeff_n_per_radps2
    slow = dataclasses.replace(
        v, rotor_speed_min_radps=math.sqrt(0.75 * hover / k), rotor_speed_max_radps=math.sqrt(1.25 * hover / k)
    )
    opts = FullBoundOptions(intervals_per_segment=4, tolerance=1e-9)
    fast = full_dynamics_optimum(_hop(1.0), v, options=opts)
    slower = full_dynamics_optimum(_hop(1.0), slow, options=opts)
    assert fast.success and slower.success
    assert slower.lap_time_s / fast.lap_time_s == pytest.approx(math.sqrt(2.0), rel=1e-6)


def test_progress_is_reported_every_iteration():
    seen = []
    full = full_dynamics_optimum(
        _hop(1.0), _symmetric_cpc(), options=FullBoundOptions(intervals_per_segment=4), on_progress=seen.append
    )
    assert full.success
    assert [p.iteration for p in seen] == list(range(len(seen))) and len(seen) == full.iterations + 1
    assert all(b.elapsed_s >= a.elapsed_s for a, b in itertools.pairwise(seen))
    assert seen[-1].lap_time_s == pytest.approx(full.lap_time_s, rel=1e-9)
    assert seen[0].constraint_violation > 1e-3 > seen[-1].constraint_violation  # the guess hovers along a line
    assert "4 intervals/segment" in seen[0].phase


def test_stage_layout_names_every_component_once():
    from morphquad.planning.reference.full_model import (
        BODY_RATE,
        POSITION,
        QUATERNION,
        QUATERNION_TILT,
        ROTOR_THRUST,
        VELOCITY,
        StageLayout,
    )

    for morphing in (False, True):
        lay = StageLayout.for_vehicle(morphing)
        states = [POSITION, VELOCITY, QUATERNION, BODY_RATE]
        index = [i for s in states for i in range(s.start, s.stop)]
        extra = [lay.arm_length, lay.arm_rate, lay.servo_angle] if morphing else []
        index += [*extra, lay.segment_time]
        assert sorted(index) == list(range(lay.nx)) and lay.physical == slice(0, lay.nx - 1)
        controls = list(range(ROTOR_THRUST.start, ROTOR_THRUST.stop))
        controls += ([lay.servo_rate] if morphing else []) + [lay.segment_step]
        assert sorted(controls) == list(range(lay.nu))
        assert set(range(QUATERNION_TILT.start, QUATERNION_TILT.stop)) < set(range(QUATERNION.start, QUATERNION.stop))


def test_pack_unpack_and_refine_keep_the_stages():
    import casadi as ca

    from morphquad.planning.reference.full_problem import ProblemSpec, build_nlp
    from morphquad.planning.reference.full_warm import guess_straight, refine_guess

    v = get_preset("cpc")
    sc = _hop(1.0, [Waypoint(np.array([0.0, 0.0, 1.5]), 0.5)])
    spec = ProblemSpec(
        scenario=sc, vehicle=v, limits=sc.limits, intervals_per_segment=3, morphing=False, fixed_arm_m=0.15
    )
    nlp = build_nlp(ca, spec)
    x, u = guess_straight(spec, nlp.layout)
    x[:, nlp.layout.segment_time] = np.r_[np.full(3, 0.7), np.full(4, 1.1)]
    rng = np.random.default_rng(3)
    u[:, :4] = rng.uniform(1.0, 3.0, (6, 4))
    x2, u2 = nlp.unpack(nlp.pack(x, u))
    np.testing.assert_array_equal(x2, x)
    np.testing.assert_array_equal(u2, u)
    xf, uf = refine_guess(x, u, nlp.layout, 3, 6)
    assert xf.shape == (13, x.shape[1]) and uf.shape == (12, u.shape[1])
    np.testing.assert_array_equal(xf[::2], x)  # every other fine node is a coarse node
    np.testing.assert_array_equal(uf[::2], u)  # and holds that interval's thrusts
    assert xf[0, nlp.layout.segment_time] == 0.7 and xf[6, nlp.layout.segment_time] == 1.1
    assert nlp.lbx.shape == nlp.ubx.shape == nlp.pack(x, u).shape


def test_bound_full_shows_its_progress_off_a_terminal(tmp_path):
    """``bound --full`` logs IPOPT's iterations (lap, violation, elapsed) to stderr even when it
    is not a terminal, and prints the optimum."""
    scenario = tmp_path / "hop.toml"
    scenario.write_text(
        'name = "hop"\nvehicle = "cpc"\n[start]\nposition = [0.0, 0.0, 1.0]\n[end]\nposition = [1.0, 0.0, 1.0]\n'
        "[[waypoints]]\ncenter = [0.5, 0.0, 1.3]\nradius = 0.5\n"
    )
    res = CliRunner().invoke(app, ["bound", str(scenario), "--full"])
    assert res.exit_code == 0, res.output + res.stderr
    assert "iteration 0, lap" in res.stderr and "constraint violation" in res.stderr
    assert "full-dynamics optimum for 'hop'" in res.stdout


@pytest.mark.parametrize(
    "args, message",
    [(["--intervals", "8"], "--intervals applies to --full"), (["--full", "--intervals", "1"], "must be in [2, 200]")],
)
def test_bound_intervals_is_checked_before_any_work(args, message):
    res = CliRunner().invoke(app, ["bound", "paper-fig2-b", *args])
    assert res.exit_code == 2 and message in res.stderr, res.output + res.stderr
