"""Load scenarios: built-in names (package data) or TOML paths, validated with clear messages."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from morphquad.errors import InputFileError

if TYPE_CHECKING:  # pragma: no cover
    from morphquad.scenarios.file import ScenarioFile
    from morphquad.scenarios.schema import Scenario

_BUILTIN = resources.files("morphquad.scenarios") / "builtin"


def is_togt_file(path: str | Path) -> bool:
    """True for a ``.yaml`` / ``.yml`` path (a TOGT race file)."""
    return Path(path).suffix.lower() in (".yaml", ".yml")


def builtin_names() -> tuple[str, ...]:
    """Names of the built-in scenarios, sorted."""
    return tuple(sorted(p.name[:-5] for p in _BUILTIN.iterdir() if p.name.endswith(".toml")))


def _parse(text: str, source: str) -> ScenarioFile:
    from morphquad.input_files import parse_toml

    return validate_mapping(parse_toml(text, source), source)


def validate_mapping(data: dict, source: str) -> ScenarioFile:
    """The validated file model of a scenario mapping (a parsed TOML file, or an imported track).

    Raises
    ------
    InputFileError
        A field fails validation (the waypoint and field named).
    """
    # the schema (pydantic, numpy) loads only once there is a file to validate
    from pydantic import ValidationError

    from morphquad.input_files import check_depth
    from morphquad.model.vehicle_file import format_validation_error
    from morphquad.scenarios.file import ScenarioFile

    if not isinstance(data, dict):
        raise InputFileError(f"{source}: a scenario file holds a table of fields, got {type(data).__name__}")
    check_depth(data, source)
    try:
        return ScenarioFile.model_validate(data)
    except ValidationError as err:
        raise InputFileError(format_validation_error(source, err)) from None


def load_scenario(name_or_path: str | Path, vehicle: str | None = None) -> Scenario:
    """A built-in scenario by name, a scenario TOML or a TOGT race file (``.yaml``) by path.

    A TOGT file is converted as :mod:`morphquad.scenarios.togt` documents (vehicle ``cpc``
    unless ``vehicle`` is given).  A relative vehicle path inside a file is resolved against the file's folder.

    ``map-<kind>-<seed>`` (:mod:`morphquad.maps.kinds`) is the generated map of that kind and seed.

    Raises
    ------
    InputFileError
        Unknown name, unreadable file, or a field that fails validation (named in the message).
    """
    text = str(name_or_path)
    from morphquad.maps.kinds import map_scenario_mapping, parse_map_name

    generated = parse_map_name(text)
    if generated is not None:
        import tomli_w

        mapping = map_scenario_mapping(*generated)
        sf = validate_mapping(mapping, f"built-in:{text}")
        return sf.to_scenario(vehicle, source=f"builtin:{text}", text=tomli_w.dumps(mapping))
    if text in builtin_names():
        raw = (_BUILTIN / f"{text}.toml").read_text(encoding="utf-8")
        return _parse(raw, f"built-in:{text}").to_scenario(vehicle, source=f"builtin:{text}", text=raw)
    from morphquad.input_files import is_file, read_text

    path = Path(text)
    if not is_file(path):
        raise InputFileError(f"scenario {text!r} is neither built in ({', '.join(builtin_names())}) nor a file")
    raw = read_text(path)
    if is_togt_file(path):
        from morphquad.scenarios.togt import togt_to_mapping

        sf = validate_mapping(togt_to_mapping(raw, source=str(path)), str(path))
    else:
        sf = _parse(raw, str(path))
    v = sf.vehicle
    if vehicle is None and (v.endswith(".toml") and not Path(v).is_absolute()):
        v = str(path.parent / v)
    return sf.to_scenario(vehicle or v, source=str(path.resolve()), text=raw, base_dir=str(path.parent))


def describe_builtins() -> list[tuple[str, str]]:
    """(name, one-line description) of every built-in scenario (read without validating), then
    the generated maps ``map-<kind>-<seed>`` (any seed)."""
    from morphquad.maps.kinds import KINDS

    out = []
    for n in builtin_names():
        data = tomllib.loads((_BUILTIN / f"{n}.toml").read_text(encoding="utf-8"))
        out.append((n, str(data.get("description", ""))))
    out += [(f"map-{kind}-<seed>", f"generated map, any seed: {desc}") for kind, desc in KINDS.items()]
    return out
