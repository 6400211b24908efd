import math

import numpy as np
import pytest

from morphquad.errors import InputFileError, VehicleParamsError
from morphquad.model import load_vehicle, vehicle_from_mapping
from morphquad.model.presets import RPM_TO_RADPS


def test_hover_rotor_thrust(morphing):
    """m |a + g e3 - push| / 4: the weight over four; an updraft of g/2 halves it; a push of
    (3, 4, 0) m/s^2 against a vehicle holding still leaves |(-3, -4, g)| to the rotors."""
    from morphquad.constants import GRAVITY_MPS2

    m, g = morphing.mass_kg, GRAVITY_MPS2
    assert morphing.hover_rotor_thrust_n() == pytest.approx(morphing.weight_n / 4)
    assert morphing.hover_rotor_thrust_n((0.0, 0.0, g / 2)) == pytest.approx(m * g / 8)
    assert morphing.hover_rotor_thrust_n(np.array([3.0, 4.0, 0.0])) == pytest.approx(m * math.sqrt(25 + g * g) / 4)
    assert morphing.hover_rotor_thrust_n((0.0, 0.0, 1.0), (0.0, 0.0, 1.0)) == pytest.approx(morphing.weight_n / 4)


def test_morphing_preset_matches_spec(morphing):
    assert morphing.mass_kg == 0.85
    assert (morphing.arm_length_min_m, morphing.arm_length_max_m) == (0.11, 0.20)
    assert morphing.rotor_speed_min_radps == pytest.approx(3093 * RPM_TO_RADPS)
    assert morphing.rotor_speed_max_radps == pytest.approx(4720 * RPM_TO_RADPS)
    # k_T chosen so that 4 rotors at 4720 rpm give 2 m g
    assert morphing.thrust_to_weight == pytest.approx(2.0, abs=1e-3)
    assert morphing.hover_rotor_speed_radps / RPM_TO_RADPS == pytest.approx(3338, abs=1)
    assert 4 * morphing.rotor_thrust_min_n / morphing.weight_n == pytest.approx(0.86, abs=0.005)
    assert morphing.moment_to_thrust_m == pytest.approx(0.016)
    j_min, j_max = morphing.inertia_diag_kgm2(0.11), morphing.inertia_diag_kgm2(0.20)
    assert j_min == pytest.approx([2.5e-3 + 0.1 * 0.11**2] * 2 + [4e-3 + 0.2 * 0.11**2])
    assert j_max == pytest.approx([2.5e-3 + 0.1 * 0.04] * 2 + [4e-3 + 0.2 * 0.04])
    dyn = morphing.arm.dynamics
    assert dyn.natural_frequency_radps == pytest.approx(15.0)
    assert dyn.damping_ratio == pytest.approx(0.9)
    assert dyn.static_arm_length_m(0.0) == pytest.approx(0.20)
    assert dyn.static_arm_length_m(math.pi) == pytest.approx(0.11)
    assert morphing.arm.servo_rate_max_radps == 6.0
    assert any("assumed" in a for a in morphing.assumptions)


def test_cpc_preset_is_rigid(cpc):
    assert cpc.is_rigid and cpc.arm is None
    assert cpc.arm_length_min_m == cpc.arm_length_max_m == 0.15
    assert cpc.rotor_thrust_max_n == pytest.approx(6.879)
    assert cpc.thrust_to_weight == pytest.approx(3.3, abs=0.01)
    assert cpc.max_body_rate_radps == (15.0, 15.0, 3.0)
    assert cpc.moment_to_thrust_m == pytest.approx(0.05)
    assert cpc.inertia_diag_kgm2(0.15) == pytest.approx([0.001, 0.001, 0.0017])


def test_vehicle_file_overrides_preset(tmp_path):
    f = tmp_path / "heavy.toml"
    f.write_text('base = "morphing"\nmass_kg = 0.9\n[arm]\nservo_rate_max_radps = 5.0\n')
    v = load_vehicle(f)
    assert v.mass_kg == 0.9 and v.arm.servo_rate_max_radps == 5.0
    assert v.arm_length_max_m == 0.20
    assert v.name == "morphing+heavy"


@pytest.mark.parametrize(
    "text, needle",
    [
        ('base = "morphing"\nmas_kg = 0.9\n', "mas_kg"),
        ('base = "morphing"\nmass_kg = -1.0\n', "mass_kg"),
        ('base = "morphing"\narm_length_min_m = 0.25\n', "arm_length_min_m"),
        ('base = "morphing"\nrotor_speed_max_radps = 340.0\n', "cannot hover"),
        ('base = "morphing"\nmass_kg = nan\n', "mass_kg"),
        ('base = "morphing"\n[arm.geometry]\nlx_m = inf\n', "arm.geometry.lx_m"),
        ('base = "nope"\n', "base"),
        ("mass_kg = 0.9\n", "missing field"),
        ('base = "morphing"\nmass_kg = "heavy"\n', "mass_kg"),
        ('base = "morphing"\n[arm.dynamics]\na_per_s = 3.0\n', "a_per_s"),
    ],
)
def test_bad_vehicle_files_name_the_field(tmp_path, text, needle):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(InputFileError) as exc:
        load_vehicle(f)
    assert needle in str(exc.value)
    assert str(f) in str(exc.value)


def test_unknown_vehicle_name():
    with pytest.raises(InputFileError, match="neither a preset"):
        load_vehicle("does-not-exist")


def test_params_validation_direct(morphing):
    import dataclasses

    with pytest.raises(VehicleParamsError, match="mass_kg"):
        dataclasses.replace(morphing, mass_kg=float("nan"))
    with pytest.raises(VehicleParamsError, match="arm"):
        dataclasses.replace(morphing, arm_length_min_m=0.2)  # rigid but with an arm


def test_full_vehicle_file_without_base(cpc):
    data = {
        "name": "mine",
        "mass_kg": 1.0,
        "arm_length_min_m": 0.2,
        "arm_length_max_m": 0.2,
        "inertia_base_kgm2": [0.01, 0.01, 0.02],
        "inertia_arm_kg": [0, 0, 0],
        "thrust_coeff_n_per_radps2": 1e-5,
        "moment_coeff_nm_per_radps2": 1e-7,
        "rotor_speed_min_radps": 100.0,
        "rotor_speed_max_radps": 1000.0,
    }
    v = vehicle_from_mapping(data, "mine.toml")
    assert v.is_rigid and v.hover_rotor_speed_radps == pytest.approx(np.sqrt(9.81 / 4e-5))


@pytest.mark.parametrize(
    "line, field, words",
    [
        ("thrust_coeff_n_per_radps2 = 1e300", "thrust_coeff_n_per_radps2", "less than or equal to 1"),
        ("inertia_base_kgm2 = [1e-300, 0.0025, 0.004]", "inertia_base_kgm2.0", "greater than or equal to"),
        ("mass_kg = 1e300", "mass_kg", "less than or equal to 10000"),
        ("mass_kg = 5.0", "rotor_speed_max_radps", "cannot hover: the four rotors give"),
        ("thrust_coeff_n_per_radps2 = 1e-2", "rotor_speed_min_radps", "more than the weight"),
        ("drag_coeff_per_s = 1e300", "drag_coeff_per_s", "less than or equal to 10 (got 1e+300)"),
        ("drag_quadratic_per_m = 10.5", "drag_quadratic_per_m", "less than or equal to 10 (got 10.5)"),
        ("rotor_inertia_kgm2 = 1e300", "rotor_inertia_kgm2", "less than or equal to 1 (got 1e+300)"),
        ("motor_time_constant_s = 3.0", "motor_time_constant_s", "less than or equal to 0.5 (got 3.0)"),
        ("translational_lift_n_per_mps2 = 1e300", "translational_lift_n_per_mps2", "at most 8.338 N/(m/s)^2"),
        ("translational_lift_n_per_mps2 = 9.0", "translational_lift_n_per_mps2", "exceed the weight"),
        ("frame_margin_m = 1e300", "frame_margin_m", "less than or equal to 10 (got 1e+300)"),
        ("max_body_rate_radps = [1e300, 5.0, 5.0]", "max_body_rate_radps.0", "less than or equal to 1000"),
        ("[arm]\nservo_rate_max_radps = 1e300", "arm.servo_rate_max_radps", "less than or equal to 1000"),
        ("[arm]\nservo_angle_max_rad = 1e300", "arm.servo_angle_max_rad", "less than or equal to 6.28"),
        ("[arm.dynamics]\nb_per_s2 = -1e300", "arm.dynamics.b_per_s2", "greater than or equal to -1000000"),
        ("[arm.dynamics]\nc_m_per_rad_s2 = 1e300", "arm.dynamics.c_m_per_rad_s2", "less than or equal to 1000000"),
        ("[arm.geometry]\nlx_m = 1e300", "arm.geometry.lx_m", "less than or equal to 100"),
    ],
)
def test_overflowing_or_degenerate_parameters_name_the_cause(tmp_path, line, field, words):
    from morphquad.errors import InputFileError
    from morphquad.model.vehicle_file import load_vehicle

    f = tmp_path / "v.toml"
    f.write_text(f'base = "morphing"\n{line}\n')
    with pytest.raises(InputFileError) as err:
        load_vehicle(f)
    assert field in str(err.value) and words in str(err.value)


def test_aero_and_motor_parameters_at_their_limits_load(tmp_path):
    """The bounds are physical and generous: a vehicle at every one of them is still a vehicle."""
    from morphquad.model.vehicle_file import load_vehicle

    f = tmp_path / "v.toml"
    limits = "drag_coeff_per_s = 10.0\ndrag_quadratic_per_m = 10.0\nrotor_inertia_kgm2 = 1.0\n"
    f.write_text(f'base = "morphing"\n{limits}motor_time_constant_s = 0.5\ntranslational_lift_n_per_mps2 = 8.3\n')
    v = load_vehicle(f)
    assert v.drag_coeff_per_s == 10.0 and v.translational_lift_n_per_mps2 == 8.3
