"""The planner's options: grouped by concern, one default each, flat keys through one mapping."""

import dataclasses

import pytest

from morphquad.errors import OptionsError
from morphquad.planning.options import (
    FLAT_KEYS,
    AlmOptions,
    MarginOptions,
    PlannerOptions,
    SmoothedL1Options,
    StageOptions,
)

# the flat keys scenario and sweep files have used (``planner.<key>``), each with a valid value
OLD_FLAT_KEYS = {
    "rigid": True,
    "plan_yaw": False,
    "arm_length_m": 0.15,
    "minco_order": 3,
    "pieces_per_segment": 2,
    "two_stage": False,
    "coarse_pieces": 1,
    "refine_pieces": 4,
    "refine_allocation": "uniform",
    "refine_rotation_per_piece_rad": 0.3,
    "refine_max_pieces": 6,
    "samples_per_piece": 8,
    "check_samples_per_piece": 128,
    "resolve_rounds": 1,
    "resolve_gap_factor": 2.0,
    "r_floor_m": 0.02,
    "clearance_margin_m": 0.002,
    "constraint_margin": 0.005,
    "rotor_floor_margin": 0.04,
    "rotor_ceiling_margin": 0.03,
    "clip_clearance_margin": True,
    "point_gates": True,
    "external_acceleration_mps2": (0.0, 0.0, 0.5),
    "energy_weight": 1e-3,
    "corner_cut_fraction": 0.5,
    "initial_accel_mps2": 4.0,
}
ALM_KEYS = {
    "alm_rho": 10.0,
    "alm_rho_growth": 5.0,
    "alm_progress": 0.5,
    "alm_rho_max": 1e5,
    "alm_rounds": 8,
    "alm_tolerance": 2e-3,
    "alm_tighten_factor": 2.0,
    "refine_relative_decrease": 1e-6,
    "alm_decrease_factor": 0.2,
}
L1_KEYS = {"initial_weight": 100.0, "weight_growth": 5.0, "max_weight_rounds": 3, "smoothing": 0.05}


def test_every_old_flat_key_maps_to_one_grouped_field():
    opts = PlannerOptions.from_mapping({**OLD_FLAT_KEYS, **ALM_KEYS})
    assert opts.flat()["refine_pieces"] == 4 and opts.stages.refine_pieces == 4
    assert opts.sampling.check_samples_per_piece == 128 and opts.margins.rotor_floor_margin == 0.04
    assert opts.solver == AlmOptions(
        rho=10.0,
        rho_growth=5.0,
        progress=0.5,
        rho_max=1e5,
        rounds=8,
        tolerance=2e-3,
        tighten_factor=2.0,
        refine_relative_decrease=1e-6,
        decrease_factor=0.2,
    )
    for key, value in {**OLD_FLAT_KEYS, **ALM_KEYS}.items():
        assert opts.flat()[key] == value, key
    l1 = PlannerOptions.from_mapping({"penalty": "smoothed-l1", **L1_KEYS})
    assert l1.solver == SmoothedL1Options(initial_weight=100.0, weight_growth=5.0, max_weight_rounds=3, smoothing=0.05)
    assert l1.penalty == "smoothed-l1" and l1.margin == 0.01


def test_flat_round_trip_and_the_defaults_are_the_groups_defaults():
    for opts in (
        PlannerOptions(),
        PlannerOptions(solver=SmoothedL1Options()),
        PlannerOptions.from_mapping(OLD_FLAT_KEYS),
    ):
        assert PlannerOptions.from_mapping(opts.flat()) == opts
    d = PlannerOptions()
    assert d.stages == StageOptions() and d.margins == MarginOptions() and d.solver == AlmOptions()
    assert d.margin == AlmOptions().constraint_margin == 0.003
    # the flat keys name every field of every group once (the solvers' default margins aside)
    grouped = {(g, n.split(".")[-1]) for g, n in FLAT_KEYS.values()}
    for name in ("stages", "sampling", "margins", "guess"):
        group = getattr(d, name)
        assert {(name, f.name) for f in dataclasses.fields(group)} <= grouped


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"refine_piece": 3}, "unknown planner option"),
        ({"alm_rho": 5.0, "penalty": "smoothed-l1"}, "applies to penalty='alm'"),
        ({"smoothing": 0.2}, "applies to penalty='smoothed-l1'"),
        ({"penalty": "l2"}, "penalty must be one of"),
        ({"samples_per_piece": 1}, "samples_per_piece"),
        ({"energy_weight": -1.0}, "energy_weight"),
    ],
)
def test_unknown_or_misplaced_options_raise(bad, match):
    with pytest.raises(OptionsError, match=match):
        PlannerOptions.from_mapping(bad)


def test_updated_switches_the_solver_and_keeps_the_rest():
    base = PlannerOptions(rigid=True, stages=StageOptions(refine_pieces=5))
    l1 = base.updated(penalty="smoothed-l1", smoothing=0.2)
    assert l1.rigid and l1.stages.refine_pieces == 5 and l1.solver == SmoothedL1Options(smoothing=0.2)
    assert base.updated(alm_rounds=4).solver.rounds == 4  # type: ignore[union-attr]
    with pytest.raises(TypeError):
        PlannerOptions(refine_pieces=3)  # type: ignore[call-arg]  # grouped fields only
    with pytest.raises(OptionsError, match="solver"):
        PlannerOptions(solver=StageOptions())  # type: ignore[arg-type]
