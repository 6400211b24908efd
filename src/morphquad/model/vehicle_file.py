"""Vehicle TOML files: parse (pydantic, unknown keys refused), merge onto a preset, validate.

File shape (every key optional when ``base`` names a preset; field names are those of
:class:`~morphquad.model.params.VehicleParams`)::

    base = "morphing"            # start from a preset and override what follows
    name = "heavy-morphing"
    mass_kg = 0.95
    rotor_speed_max_radps = 520.0
    [arm]
    servo_rate_max_radps = 5.0
    [arm.dynamics]
    a_per_s = -27.0
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from morphquad.errors import InputFileError, VehicleParamsError
from morphquad.model.arm import ArmDynamics, ArmGeometry
from morphquad.model.params import ArmMechanism, VehicleParams
from morphquad.model.presets import get_preset, preset_names

Finite = Annotated[float, Field(allow_inf_nan=False)]
Triple = tuple[Finite, Finite, Finite]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


class _GeometryFile(_Strict):
    lx_m: Finite | None = None
    lf_m: Finite | None = None
    ld_m: Finite | None = None
    lp_m: Finite | None = None


class _DynamicsFile(_Strict):
    a_per_s: Finite | None = None
    b_per_s2: Finite | None = None
    c_m_per_rad_s2: Finite | None = None
    d_m_per_s2: Finite | None = None


class _ArmFile(_Strict):
    geometry: _GeometryFile | None = None
    dynamics: _DynamicsFile | None = None
    servo_angle_min_rad: Finite | None = None
    servo_angle_max_rad: Finite | None = None
    servo_rate_max_radps: Finite | None = None


class VehicleFile(_Strict):
    """Pydantic model of a vehicle TOML file (all fields optional; unknown keys refused)."""

    base: str | None = None
    name: str | None = None
    mass_kg: Finite | None = None
    arm_length_min_m: Finite | None = None
    arm_length_max_m: Finite | None = None
    inertia_base_kgm2: Triple | None = None
    inertia_arm_kg: Triple | None = None
    thrust_coeff_n_per_radps2: Finite | None = None
    moment_coeff_nm_per_radps2: Finite | None = None
    rotor_speed_min_radps: Finite | None = None
    rotor_speed_max_radps: Finite | None = None
    motor_time_constant_s: Finite | None = None
    rotor_inertia_kgm2: Finite | None = None
    drag_coeff_per_s: Finite | None = None
    max_body_rate_radps: Triple | None = None
    arm: _ArmFile | None = None


def format_validation_error(source: str, err: ValidationError) -> str:
    """One line per problem: ``source: field 'a.b': message (got value)``."""
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown field (check the spelling)"
        got = f" (got {e['input']!r})" if e["type"] != "extra_forbidden" and "input" in e else ""
        lines.append(f"{source}: field '{loc}': {msg}{got}")
    return "\n".join(lines)


def _merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, val in update.items():
        if isinstance(val, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], val)
        else:
            out[key] = val
    return out


def _params_to_dict(params: VehicleParams) -> dict[str, Any]:
    d = {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
    if params.arm is not None:
        d["arm"] = {
            "geometry": dataclasses.asdict(params.arm.geometry),
            "dynamics": dataclasses.asdict(params.arm.dynamics),
            "servo_angle_min_rad": params.arm.servo_angle_min_rad,
            "servo_angle_max_rad": params.arm.servo_angle_max_rad,
            "servo_rate_max_radps": params.arm.servo_rate_max_radps,
        }
    return d


def _build(d: dict[str, Any], source: str) -> VehicleParams:
    required = [f.name for f in dataclasses.fields(VehicleParams)
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    missing = [k for k in required if d.get(k) is None]
    if missing:
        raise InputFileError(
            f"{source}: missing field(s) {', '.join(missing)} (or set base = one of {preset_names()})"
        )
    arm = d.get("arm")
    if arm is not None:
        try:
            arm = ArmMechanism(
                geometry=ArmGeometry(**arm["geometry"]),
                dynamics=ArmDynamics(**arm["dynamics"]),
                **{k: v for k, v in arm.items() if k not in ("geometry", "dynamics") and v is not None},
            )
        except (TypeError, KeyError) as exc:
            raise InputFileError(f"{source}: incomplete [arm] table: {exc}") from None
    kwargs = {k: v for k, v in d.items() if k != "arm" and v is not None}
    kwargs["arm"] = arm
    try:
        return VehicleParams(**kwargs)
    except VehicleParamsError as exc:
        raise InputFileError(f"{source}: field '{exc.field}': {exc.args[0].split(': ', 1)[1]}") from None


def vehicle_from_mapping(data: dict[str, Any], source: str = "vehicle") -> VehicleParams:
    """Validate a mapping of the file shape and return frozen :class:`VehicleParams`.

    Raises
    ------
    InputFileError
        Naming the field and the constraint for a missing, unknown, non-finite or
        out-of-range field.
    """
    try:
        parsed = VehicleFile.model_validate(data)
    except ValidationError as err:
        raise InputFileError(format_validation_error(source, err)) from None
    update = parsed.model_dump(exclude_unset=True, exclude_none=True)
    base_name = update.pop("base", None)
    if base_name is not None:
        try:
            base = _params_to_dict(get_preset(base_name))
        except KeyError as exc:
            raise InputFileError(f"{source}: field 'base': {exc.args[0]}") from None
        base["assumptions"] = tuple(base["assumptions"]) + (f"{source} overrides: "
                                                            + ", ".join(sorted(update)),)
    else:
        base = {"assumptions": (f"all values from {source}",)}
    update.setdefault("name", Path(source).stem if base_name is None else f"{base_name}+{Path(source).stem}")
    return _build(_merge(base, update), source)


def load_vehicle(name_or_path: str | Path) -> VehicleParams:
    """Load a preset by name or a vehicle TOML file by path.

    Raises
    ------
    InputFileError
        Unknown preset, unreadable/invalid TOML, or invalid parameters.
    """
    text = str(name_or_path)
    if text in preset_names():
        return get_preset(text)
    path = Path(text)
    if not path.is_file():
        raise InputFileError(
            f"vehicle {text!r} is neither a preset ({', '.join(preset_names())}) nor a file"
        )
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputFileError(f"{path}: cannot read TOML: {exc}") from None
    return vehicle_from_mapping(data, source=str(path))
