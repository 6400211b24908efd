"""Vehicle files (TOML or JSON): parse, merge onto a preset, validate; and write them back.

The file shape is derived from the declarations of :class:`~morphquad.model.params.VehicleParams`
(:func:`morphquad.model.schema.file_model`): field names are those of ``VehicleParams``, numbers
must be numbers (a quoted ``"0.3"`` is refused), unknown keys are refused with the field named.
Every key is optional when ``base`` names a preset::

    base = "morphing"            # start from a preset and override what follows
    name = "heavy-morphing"
    mass_kg = 0.95
    rotor_speed_max_radps = 520.0
    [arm]
    servo_rate_max_radps = 5.0
    [arm.dynamics]
    a_per_s = -27.0

``morphquad vehicle show NAME --json`` prints a complete file of this shape (it loads back as
the same vehicle), ``--toml`` the same as TOML.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from morphquad.errors import InputFileError, UnknownNameError, VehicleParamsError
from morphquad.model.arm import ArmDynamics, ArmGeometry
from morphquad.model.params import ArmMechanism, VehicleParams
from morphquad.model.presets import get_preset, preset_names
from morphquad.model.schema import file_model, from_mapping, required_names, to_mapping


def format_validation_error(source: str, err: Any) -> str:
    """One line per problem of a pydantic ``ValidationError``: ``source: field 'a.b': message (got value)``."""
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown field (check the spelling)"
        shown = e["type"] != "extra_forbidden" and "input" in e and bool(e["loc"])  # not the whole file
        got = f" (got {e['input']!r})" if shown else ""
        if len(got) > 120:
            got = got[:117] + "...)"
        lines.append(f"{source}: field '{loc}': {msg}{got}" if loc else f"{source}: {msg}")
    return "\n".join(lines)


def _merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, val in update.items():
        if isinstance(val, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], val)
        else:
            out[key] = val
    return out


def vehicle_to_mapping(params: VehicleParams) -> dict[str, Any]:
    """The complete file mapping of ``params`` (loads back with :func:`vehicle_from_mapping`)."""
    return to_mapping(params)


def _file_model_with_base():
    from pydantic import Field, create_model

    model = file_model(VehicleParams)
    return create_model("VehicleFile", __base__=model, base=(str | None, Field(default=None, strict=True)))


def vehicle_from_mapping(data: dict[str, Any], source: str = "vehicle") -> VehicleParams:
    """Validate a mapping of the file shape and return frozen :class:`VehicleParams`.

    Raises
    ------
    InputFileError
        Naming the field and the constraint for a missing, unknown, non-finite, mistyped or
        out-of-range field.
    """
    from pydantic import ValidationError

    from morphquad.input_files import check_depth

    if not isinstance(data, dict):
        raise InputFileError(f"{source}: a vehicle file holds a table of fields, got {type(data).__name__}")
    check_depth(data, source)
    try:
        parsed = _file_model_with_base().model_validate(data)
    except ValidationError as err:
        raise InputFileError(format_validation_error(source, err)) from None
    update = parsed.model_dump(exclude_unset=True, exclude_none=True)
    base_name = update.pop("base", None)
    if base_name is not None:
        try:
            base = vehicle_to_mapping(get_preset(base_name))
        except UnknownNameError as exc:
            raise InputFileError(f"{source}: field 'base': {exc}") from None
        if "assumptions" not in update:
            base["assumptions"] = list(base.get("assumptions", [])) + [
                f"{source} overrides: " + ", ".join(sorted(update))
            ]
    else:
        base = {"assumptions": [f"all values from {source}"]}
    update.setdefault("name", Path(source).stem if base_name is None else f"{base_name}+{Path(source).stem}")
    merged = _merge(base, update)
    missing = [k for k in required_names(VehicleParams) if k not in merged]
    if missing:
        raise InputFileError(
            f"{source}: missing field(s) {', '.join(missing)} (or set base = one of {', '.join(preset_names())})"
        )
    arm = merged.get("arm")
    if isinstance(arm, dict):
        need = [f"arm.{k}" for k in required_names(ArmMechanism) if k not in arm]
        need += [
            f"arm.{sub}.{k}"
            for sub, cls in (("geometry", ArmGeometry), ("dynamics", ArmDynamics))
            if isinstance(arm.get(sub), dict)
            for k in required_names(cls)
            if k not in arm[sub]
        ]
        if need:
            raise InputFileError(f"{source}: incomplete [arm] table: missing {', '.join(need)}")
    try:
        return from_mapping(VehicleParams, merged)
    except VehicleParamsError as exc:
        raise InputFileError(f"{source}: field '{exc.field}': {exc.detail}") from None


def load_vehicle(name_or_path: str | Path) -> VehicleParams:
    """Load a preset by name or a vehicle file (``.toml`` or ``.json``) by path.

    Raises
    ------
    InputFileError
        Unknown preset, unreadable/invalid file, or invalid parameters.
    """
    text = str(name_or_path)
    if text in preset_names():
        return get_preset(text)
    from morphquad.input_files import is_file, parse_json, parse_toml, read_text

    path = Path(text)
    if not is_file(path):
        raise InputFileError(f"vehicle {text!r} is neither a preset ({', '.join(preset_names())}) nor a file")
    raw = read_text(path)
    data = parse_json(raw, str(path)) if path.suffix.lower() == ".json" else parse_toml(raw, str(path))
    return vehicle_from_mapping(data, source=str(path))


def vehicle_toml(params: VehicleParams) -> str:
    """A complete vehicle TOML file for ``params``."""
    import tomli_w

    from morphquad.io_utils import compact_toml

    return compact_toml(tomli_w.dumps(vehicle_to_mapping(params)))
