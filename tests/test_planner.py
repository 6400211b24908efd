import numpy as np
import pytest

from morphquad.errors import InfeasibleProblemError, InputFileError
from morphquad.flatness import flat_state
from morphquad.model import get_preset
from morphquad.planning import Planner, PlannerOptions, PolyTrajectory
from morphquad.planning.problem.constraints import ConstraintSet
from morphquad.planning.problem.gates import gate_set
from morphquad.planning.problem.guess import initial_guess as _initial_guess
from morphquad.planning.problem.trajectory_problem import TrajectoryProblem, boundary_rows
from morphquad.scenarios import builtin_names, load_scenario
from morphquad.scenarios.schema import Limits

# golden lap times measured with the default options (one piece per segment, s = 4, augmented
# Lagrangian)
GOLDEN = {
    ("paper-fig2-a", False): 1.229,
    ("paper-fig2-a", True): 1.452,
    ("paper-fig2-b", False): 1.767,
    ("paper-fig2-b", True): 1.878,
    ("paper-fig2-c", False): 2.082,
    ("paper-fig2-c", True): 2.156,
    ("paper-fig3-seven-stage", False): 14.71,
    ("split-s", True): 20.97,
}


@pytest.fixture(scope="module")
def plans():
    out = {}
    for name, rigid in GOLDEN:
        sc = load_scenario(name)
        out[(name, rigid)] = Planner(PlannerOptions(rigid=rigid, two_stage=False)).plan(sc, get_preset(sc.vehicle))
    return out


@pytest.mark.parametrize("key", list(GOLDEN))
def test_golden_lap_times_and_feasible(plans, key):
    res = plans[key]
    assert res.feasible, [c for c in res.violated]
    assert res.lap_time_s == pytest.approx(GOLDEN[key], rel=0.02)
    # the verdict is strict: re-check densely here, independently of the planner
    traj = res.trajectory
    t = np.linspace(0, traj.duration_s, 20001)
    st = flat_state(res.vehicle, traj.sample(t))
    v = res.vehicle
    assert st.rotor_thrust_n.max() <= v.rotor_thrust_max_n * 1.005
    assert st.rotor_thrust_n.min() >= v.rotor_thrust_min_n - 0.005 * v.rotor_thrust_max_n
    for w in res.waypoints:
        assert w.clearance_m >= 1e-3 - 1e-9  # the clearance margin
        assert w.distance_m <= w.allowed_m


def test_morphing_beats_rigid_and_gain_shrinks(plans):
    gains_t, gains_l = [], []
    for name in ("paper-fig2-a", "paper-fig2-b", "paper-fig2-c"):
        m, r = plans[(name, False)], plans[(name, True)]
        assert m.lap_time_s < r.lap_time_s and m.path_length_m < r.path_length_m
        gains_t.append(1 - m.lap_time_s / r.lap_time_s)
        gains_l.append(1 - m.path_length_m / r.path_length_m)
    assert gains_t[0] > gains_t[1] > gains_t[2] > 0
    assert gains_l[0] > gains_l[1] > gains_l[2] > 0


def test_seven_stage_passes_every_gate_and_ends_contracted(plans):
    res = plans[("paper-fig3-seven-stage", False)]
    assert len(res.waypoints) == 7
    assert all(w.clearance_m > 0 for w in res.waypoints)
    assert all(w.arm_length_m < w.radius_m for w in res.waypoints)
    assert 0.11 - 5e-4 <= res.arm_length_min_m < 0.13  # contracts toward l_min, never below it
    end_arm = res.trajectory.derivatives([res.lap_time_s], 0)[0, 0, 3]
    assert end_arm < 0.18
    # uses most of each ball (escapes the centre trap)
    assert min(w.radius_used_fraction for w in res.waypoints) > 0.65


def test_rigid_seven_stage_is_refused():
    sc = load_scenario("paper-fig3-seven-stage")
    with pytest.raises(InfeasibleProblemError, match=r"waypoint 0 .*impassable.*7 of 7"):
        Planner(PlannerOptions(rigid=True)).plan(sc, get_preset("morphing"))


def test_morphing_gate_too_small_is_refused(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(
        'name = "tiny"\n[start]\nposition = [0, 0, 1]\n[end]\nposition = [2, 0, 1]\n'
        "[[waypoints]]\ncenter = [1, 0, 1]\nradius = 0.115\n"
    )
    with pytest.raises(InfeasibleProblemError, match="waypoint 0"):
        Planner().plan(load_scenario(f), get_preset("morphing"))


def test_plan_with_extra_limits_honours_them():
    sc = load_scenario("paper-fig2-b")
    lim = Limits(max_speed_mps=1.5, max_tilt_deg=20.0, max_body_rate_radps=2.0, min_height_m=1.1)
    res = Planner(PlannerOptions(two_stage=False)).plan(sc, get_preset("morphing"), limits=lim)
    assert res.feasible
    names = set(res.max_excess)
    assert {"speed", "tilt", "body_rate_x", "min_height"} <= names
    t = np.linspace(0, res.lap_time_s, 5001)
    flat = res.trajectory.sample(t)
    assert np.linalg.norm(flat.velocity_mps, axis=1).max() <= 1.5 * 1.005
    assert np.degrees(flat_state(res.vehicle, flat).tilt_rad).max() <= 20.0 * 1.005
    assert flat.position_m[:, 2].min() >= 1.1 - 1e-3
    assert res.lap_time_s > 1.744  # slower than without limits


def test_two_stage_refines(plans):
    sc = load_scenario("paper-fig2-a")
    res = Planner(PlannerOptions(two_stage=True)).plan(sc, get_preset("morphing"))
    assert res.feasible and len({s.pieces_per_segment for s in res.stages}) == 2
    assert res.lap_time_s <= plans[("paper-fig2-a", False)].lap_time_s + 1e-3


@pytest.mark.parametrize(
    "name, vehicle, morphing, k, limits, yaw",
    [
        (
            "paper-fig2-b",
            "morphing",
            True,
            2,
            Limits(
                max_speed_mps=1.0, max_tilt_deg=10, max_body_rate_radps=1.0, min_height_m=1.19, max_total_thrust_n=9.0
            ),
            False,
        ),
        ("paper-fig3-seven-stage", "morphing", True, 1, Limits(), False),
        ("paper-fig2-a", "cpc", False, 2, Limits(), False),
        ("paper-fig2-a", "cpc", False, 2, Limits(max_body_rate_radps=2.0), True),
        ("paper-fig2-c", "morphing", True, 2, Limits(max_body_rate_radps=1.0), True),
    ],
)
def test_whole_cost_gradient_matches_finite_differences(name, vehicle, morphing, k, limits, yaw):
    sc, v = load_scenario(name), get_preset(vehicle)
    opts = PlannerOptions()
    arm = v.arm_length_max_m
    g = gate_set(sc, v, clearance_margin_m=1e-3, r_floor_m=opts.margins.r_floor_m, morphing=morphing, fixed_arm=arm)
    cs = ConstraintSet(v, limits, morphing=morphing, margin=0.01)
    pr = TrajectoryProblem(
        v,
        cs,
        boundary_rows(sc.start, arm, 4),
        boundary_rows(sc.end, arm, 4),
        g,
        pieces_per_segment=k,
        morphing=morphing,
        fixed_arm_m=arm,
        s=4,
        samples_per_piece=8,
        smoothing=0.01,
        energy_weight=1e-3,
        free_end_arm=morphing,
        plan_yaw=yaw,
    )
    pr.set_weights({n: 1e3 for n in cs.names})
    rng = np.random.default_rng(11)
    x = _initial_guess(pr, sc, g, opts.guess, v) + 0.2 * rng.normal(size=pr.layout.size)
    f, grad, ev = pr.evaluate(x)
    h = 1e-6
    fd = np.array(
        [
            (pr.evaluate(x + h * e, need_grad=False)[0] - pr.evaluate(x - h * e, need_grad=False)[0]) / (2 * h)
            for e in np.eye(x.size)
        ]
    )
    np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-6 * (1 + np.abs(fd).max()))


def test_builtins_listed():
    assert set(builtin_names()) == {
        "paper-fig2-a",
        "paper-fig2-b",
        "paper-fig2-c",
        "paper-fig3-seven-stage",
        "split-s",
        "togt-7g-multiprisma",
        "narrow-multigate",
        "slot",
    }
    sc = load_scenario("split-s")
    assert len(sc.waypoints) == 19 and sc.vehicle == "cpc"


@pytest.mark.parametrize(
    "text, needle",
    [
        (
            'name = "x"\n[start]\nposition = [0, 0, 1]\n[end]\nposition = [1, 0, 1]\n[[waypoints]]\ncentre = [1, 1, 1]\nradius = 0.3\n',
            "centre",
        ),
        ('name = "x"\n[end]\nposition = [1, 0, 1]\n[[waypoints]]\ncenter = [1, 1, 1]\nradius = 0.3\n', "start"),
        (
            'name = "x"\n[start]\nposition = [0, 0, 1]\n[end]\nposition = [1, 0, 1]\n[[waypoints]]\ncenter = [1, 1, 1]\nradius = -0.3\n',
            "radius",
        ),
        (
            'name = "x"\n[start]\nposition = [0, nan, 1]\n[end]\nposition = [1, 0, 1]\n[[waypoints]]\ncenter = [1, 1, 1]\nradius = 0.3\n',
            "start.position",
        ),
        (
            'name = "x"\n[start]\nposition = [0, 0]\n[end]\nposition = [1, 0, 1]\n[[waypoints]]\ncenter = [1, 1, 1]\nradius = 0.3\n',
            "start.position",
        ),
        ('name = "x"\n[start]\nposition = [0, 0, 1]\n[end]\nposition = [1, 0, 1]\nwaypoints = []\n', "waypoints"),
        (
            'name = "x"\n[start]\nposition = [0, 0, 1]\n[end]\nposition = [1, 0, 1]\n[[waypoints]]\ncenter = [1, 1, 1]\nradius = 0.3\n[limits]\nmax_tilt = 30\n',
            "max_tilt",
        ),
        ('name = "x"\n[start\n', "invalid TOML"),
    ],
)
def test_bad_scenario_files(tmp_path, text, needle):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(InputFileError) as exc:
        load_scenario(f)
    assert needle in str(exc.value)


def test_plan_npz_round_trip(tmp_path, plans):
    from morphquad.report.plan_report import load_plan_npz, save_plan_npz

    res = plans[("paper-fig2-a", False)]
    p = save_plan_npz(res, tmp_path / "plan.npz")
    back = load_plan_npz(p)
    t = np.linspace(0, res.lap_time_s, 33)
    np.testing.assert_allclose(back.derivatives(t, 4), res.trajectory.derivatives(t, 4), rtol=1e-12, atol=1e-12)
    assert isinstance(back, PolyTrajectory)
