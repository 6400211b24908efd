"""benchmarks/_maps_record.py: the targets' arithmetic on hand-made rows (no planner, no driver)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from _maps_record import front_s, kind_summary


def ours(ok=True, total=1.0, lap=5.0, disc=0.05, stages=None):
    stages = stages or {"index": 0.1, "grid": 0.2, "route": 0.3, "corridor": 0.4, "optimise": 0.5}
    return {
        "ok": ok,
        "failed": "" if ok else "NoPassageError",
        "total_s": total,
        "stages_s": stages,
        "lap_s": lap,
        "disc_m": disc,
    }


def gcopter(ok=True, total=2.0, lap=6.0, ball=0.01, disc=0.2, failed=None):
    stages = {"voxel": 0.1, "dilate": 0.2, "route": 0.5, "corridor": 0.2, "optimise": 0.3}
    return {
        "ok": ok,
        "failed": "" if ok else (failed or "route"),
        "total_s": total,
        "stages_s": stages,
        "lap_s": lap,
        "ball_m": ball,
        "disc_m": disc,
        "max_tilt_rad": 0.64,
    }


def row(kind, **who):
    return {"kind": kind, "map": kind, "points": 1, "margin_m": 0.03, "gcopter_config": {"tilt_rad": 0.63}, **who}


def test_lap_share_counts_maps_only_one_planner_plans():
    rows = [
        row("a", gcopter=gcopter(lap=6.0), rigid=ours(lap=5.0), morphing=ours(lap=4.0)),  # ours faster
        row("a", gcopter=gcopter(lap=4.0), rigid=ours(lap=5.0), morphing=ours(lap=4.0)),  # GCOPTER faster
        row("a", gcopter=gcopter(ok=False), rigid=ours(lap=5.0), morphing=ours()),  # only ours: ours counts
        row("a", gcopter=gcopter(), rigid=ours(ok=False), morphing=ours(lap=3.0)),  # only GCOPTER: it counts
        row("a", gcopter=gcopter(ok=False), rigid=ours(ok=False), morphing=ours()),  # neither: left out
    ]
    s = kind_summary(rows, "a")
    assert s["maps"] == 5 and s["both_ok"] == 2
    assert s["lap_le_share"] == pytest.approx(2 / 4)
    assert s["rigid_s"] == 1.0 and s["gcopter_s"] == 2.0 and s["time_ratio"] == 0.5
    assert s["morph_only"] == 2
    assert s["morph_rigid_lap"] == pytest.approx(0.8)  # median of 4/5, 4/5, 5/5
    assert s["gcopter_tilt_over_deg"] == pytest.approx((0.64 - 0.63) * 180 / 3.141592653589793)


def test_collisions_and_margins_count_only_successful_plans():
    rows = [
        row("b", gcopter=gcopter(ball=-0.01, disc=-0.002), rigid=ours(disc=-0.001), morphing=ours(disc=0.02)),
        row("b", gcopter=gcopter(ball=0.02), rigid=ours(ok=False, disc=-0.5), morphing=ours(disc=0.04)),
    ]
    s = kind_summary(rows, "b")
    assert s["rigid_collisions"] == 1 and s["morphing_collisions"] == 0
    assert s["ours_in_margin"] == 2  # -0.001 (rigid) and 0.02 (morphing) are below 0.03
    assert s["gcopter_inside_radius"] == 1 and s["gcopter_frame_collisions"] == 1
    assert s["ours_collide_where_gcopter_fails_check"] == 1
    assert s["rigid_min_m"] == -0.001  # the refused plan's trajectory is not counted


def test_front_half_sums_the_four_stages_and_needs_a_corridor():
    r = row("c", gcopter=gcopter(ok=False, failed="optimise"), rigid=ours())
    assert front_s(r, "rigid") == pytest.approx(1.0)
    assert front_s(r, "gcopter") == pytest.approx(1.0)  # its corridor was built, the optimiser failed
    assert front_s(row("c", gcopter=gcopter(ok=False, failed="route")), "gcopter") is None
    s = kind_summary([r], "c", mode="front")
    assert s["front_ratio"] == pytest.approx(1.0) and s["time_ratio"] is None
    assert s["rigid_s"] is None and s["lap_le_share"] is None  # no trajectory: no time, lap or share


def test_gcopter_faster_but_outside_our_limits_is_counted():
    g_in = {**gcopter(lap=4.0), "outside_limits_s": 0.0}
    g_out = {**gcopter(lap=4.0), "outside_limits_s": 0.3}
    rows = [
        row("d", gcopter=g_out, rigid=ours(lap=5.0), morphing=ours()),  # faster, outside our limits
        row("d", gcopter={**g_out, "lap_s": 6.0}, rigid=ours(lap=5.0), morphing=ours()),  # outside, slower
        row("d", gcopter=g_in, rigid=ours(lap=5.0), morphing=ours()),  # faster within them
    ]
    s = kind_summary(rows, "d")
    assert s["gcopter_outside_limits"] == 2 and s["gcopter_faster_outside_limits"] == 1
    assert kind_summary([row("d", gcopter=gcopter(), rigid=ours())], "d")["gcopter_outside_limits"] is None


def test_gcopter_rotor_thrusts_from_its_thrust_and_body_rates():
    """Hover thrust and a steady roll acceleration: the four rotors share the thrust, the roll pair
    differs by the torque / l (eq. 2: each takes torque / (2 l)), with our inertia at the arm."""
    import numpy as np
    from _gcopter import GcopterRun

    from morphquad.model import get_preset

    v = get_preset("morphing")
    t = np.linspace(0.0, 1.0, 101)
    rate = np.column_stack([2.0 * t, np.zeros_like(t), np.zeros_like(t)])  # w_x' = 2 rad/s^2
    run = GcopterRun(True, "", 0.0, {}, 1.0, t, np.zeros((101, 3)), np.tile([1.0, 0, 0, 0], (101, 1)), {},
                     thrust_n=np.full(101, 10.0), body_rate_radps=rate)  # fmt: skip
    ell = v.arm_length_max_m
    f = run.rotor_thrusts_n(v, ell)
    jx = v.inertia_base_kgm2[0] + v.inertia_arm_kg[0] * ell**2
    assert f.sum(axis=1) == pytest.approx(np.full(101, 10.0))
    spread = f.max(axis=1) - f.min(axis=1)
    assert spread == pytest.approx(np.full(101, 2.0 * jx / ell), rel=1e-9)
