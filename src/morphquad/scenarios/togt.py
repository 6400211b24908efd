"""TOGT-Planner race files (YAML) to morphquad scenarios.

A TOGT race file holds ``initState`` / ``endState`` (``pos``, ``vel``, ``acc`` are imported),
``orders`` (the gate names in flight order) and one table per gate with a ``type``:

=================  ==============================================  ===================================
TOGT type          TOGT fields                                     morphquad waypoint
=================  ==============================================  ===================================
SingleBall         position, radius, margin                        ball, radius = radius - margin / 2
TrianglePrisma     position, rpy, width, height, margin            triangle, width/height - margin
RectanglePrisma    position, rpy, width, height, marginW, marginH  rectangle, width - marginW, height - marginH
PentagonPrisma     position, rpy, radius, margin                   pentagon, radius - margin
HexagonPrisma      position, rpy, side, margin                     hexagon, side - margin
=================  ==============================================  ===================================

TOGT subtracts its margins from the sizes (that is how its shapes compute their vertices), so the
import bakes them in and writes ``margin_m = 0``: the opening is exactly the one TOGT plans
through.  ``length`` and ``midpoints`` become ``length_m`` / ``midpoints`` (a tunnel; TOGT enters at
``+length/2`` along the normal, as morphquad does when the track comes from that side); a
``length`` of at most 1 mm is a flat gate, as in TOGT, and ``midpoints`` on a flat gate are refused.
``rpy`` uses the same convention (:mod:`morphquad.scenarios.geometry`).

Nothing is dropped or cut silently: a field the gate's type does not use, a negative size or
margin, a margin that leaves no opening, a name that is not a text of at most 60 characters, or a
non-zero ``jer`` / ``omg`` / ``bodyrate`` in a state (morphquad imports ``pos``, ``vel``, ``acc``;
``rot``, ``euler``, ``cthrustmass`` and ``thrust`` follow from them) is refused, naming it.

TOGT treats the vehicle as a point: a ball bounds its centre and a gate is passed by the centre.
morphquad reads a ball as the hole the whole frame passes and checks the frame in every gate;
``--point-mass-gates`` plans with TOGT's model for a like-for-like comparison.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from morphquad.errors import InputFileError

TOGT_TYPES = {
    "SingleBall": "ball",
    "TrianglePrisma": "triangle",
    "RectanglePrisma": "rectangle",
    "PentagonPrisma": "pentagon",
    "HexagonPrisma": "hexagon",
}
_STATE_KEYS = {"pos", "vel", "acc", "jer", "rot", "cthrustmass", "euler", "omg", "bodyrate", "thrust"}
_GATE_KEYS = {
    "type",
    "name",
    "position",
    "rpy",
    "width",
    "height",
    "radius",
    "side",
    "margin",
    "marginW",
    "marginH",
    "length",
    "midpoints",
    "stationary",
}
_COMMON_KEYS = {"type", "name", "position", "stationary"}
_PRISM = {"rpy", "length", "midpoints"}
_TYPE_KEYS = {
    "ball": {"radius", "margin"},
    "triangle": {"width", "height", "margin"} | _PRISM,
    "rectangle": {"width", "height", "marginW", "marginH"} | _PRISM,
    "pentagon": {"radius", "margin"} | _PRISM,
    "hexagon": {"side", "margin"} | _PRISM,
}
_AT_REST_KEYS = {"jer", "omg", "bodyrate"}
_TUNNEL_M = 1e-3  # TOGT's own threshold: a shorter length is a flat gate
_NAME_MAX = 60  # the waypoint's name is "ORDER (NAME)", at most 100 characters


def _num(where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise InputFileError(f"{where}: expected a finite number, got {v!r}")
    return float(v)


def _vec(where: str, v: Any) -> list[float]:
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        raise InputFileError(f"{where}: expected 3 numbers, got {v!r}")
    return [_num(f"{where}[{k}]", x) for k, x in enumerate(v)]


def _state(src: str, name: str, d: Any) -> dict:
    if not isinstance(d, dict) or "pos" not in d:
        raise InputFileError(f"{src}: {name} needs a 'pos'")
    unknown = set(d) - _STATE_KEYS
    if unknown:
        raise InputFileError(f"{src}: {name}: unknown keys {', '.join(sorted(unknown))}")
    out = {"position": _vec(f"{src}: {name}.pos", d["pos"])}
    if "vel" in d:
        out["velocity"] = _vec(f"{src}: {name}.vel", d["vel"])
    if "acc" in d:
        out["acceleration"] = _vec(f"{src}: {name}.acc", d["acc"])
    for key in _AT_REST_KEYS.intersection(d):  # not imported: refused unless they say "at rest"
        if any(x != 0.0 for x in _vec(f"{src}: {name}.{key}", d[key])):
            raise InputFileError(
                f"{src}: {name}.{key} = {d[key]!r}: morphquad starts and ends with zero jerk and body rate "
                "(only pos, vel and acc are imported); set it to [0, 0, 0]"
            )
    return out


def _midpoints(where: str, g: dict, length: float) -> int:
    """The gate's ``midpoints``: a whole number in [0, 20], non-zero only in a tunnel."""
    mid = g.get("midpoints", 0)
    if isinstance(mid, bool) or not isinstance(mid, int) or not 0 <= mid <= 20:
        raise InputFileError(f"{where}.midpoints: expected a whole number in [0, 20], got {mid!r}")
    if mid and length <= _TUNNEL_M:
        raise InputFileError(
            f"{where}.midpoints = {mid}: midpoints belong to a tunnel, and this gate has none "
            f"(length = {length:g} m; a tunnel needs length > {_TUNNEL_M:g} m)"
        )
    return mid


def _gate(src: str, order: str, g: Any) -> dict:
    where = f"{src}: gate {order!r}"
    if not isinstance(g, dict):
        raise InputFileError(f"{where}: is not a table")
    unknown = set(g) - _GATE_KEYS
    if unknown:
        raise InputFileError(f"{where}: unknown keys {', '.join(sorted(unknown))}")
    kind = g.get("type")
    if kind not in TOGT_TYPES:
        raise InputFileError(f"{where}: type {kind!r} is not one of {', '.join(TOGT_TYPES)}")
    shape = TOGT_TYPES[kind]
    unused = set(g) - _COMMON_KEYS - _TYPE_KEYS[shape]
    if unused:  # TOGT itself ignores them: a value that would be dropped is refused, not lost
        raise InputFileError(
            f"{where}: {', '.join(sorted(unused))} {'is' if len(unused) == 1 else 'are'} not a {kind} field "
            f"(a {kind} has {', '.join(sorted(_TYPE_KEYS[shape]))})"
        )
    if not isinstance(g.get("stationary", True), bool):
        raise InputFileError(f"{where}.stationary: expected true or false, got {g['stationary']!r}")

    def f(key: str, default: float | None = None) -> float:
        if key not in g:
            if default is None:
                raise InputFileError(f"{where}: a {kind} needs '{key}'")
            return default
        v = _num(f"{where}.{key}", g[key])
        if v < 0:
            raise InputFileError(f"{where}.{key} = {v:g}: must be >= 0")
        return v

    def opening(key: str, margin: str) -> float:
        size = f(key) - f(margin, 0.0)
        if size <= 0:
            raise InputFileError(f"{where}: {key} - {margin} = {size:g} m leaves no opening")
        return size

    pos = _vec(f"{where}.position", g.get("position"))
    name = g.get("name", "")
    if not isinstance(name, str) or len(name) > _NAME_MAX:
        raise InputFileError(f"{where}.name: expected a text of at most {_NAME_MAX} characters, got {name!r:.80}")
    label = f"{order} ({name})" if name else order
    if shape == "ball":
        radius = f("radius") - 0.5 * f("margin", 0.0)
        if radius <= 0:
            raise InputFileError(f"{where}: radius - margin / 2 = {radius:g} m leaves no opening")
        return {"name": label, "center": pos, "radius": radius}
    w: dict[str, Any] = {"name": label, "shape": shape, "position": pos, "rpy_deg": _vec(f"{where}.rpy", g.get("rpy"))}
    if shape == "rectangle":
        w["width_m"], w["height_m"] = opening("width", "marginW"), opening("height", "marginH")
    elif shape == "triangle":
        w["width_m"], w["height_m"] = opening("width", "margin"), opening("height", "margin")
    elif shape == "pentagon":
        w["radius_m"] = opening("radius", "margin")
    else:
        w["side_m"] = opening("side", "margin")
    length = f("length", 0.0)
    mid = _midpoints(where, g, length)
    if length > _TUNNEL_M:
        w["length_m"] = length
        w["midpoints"] = mid
    return w


def togt_to_mapping(
    text: str, *, source: str, name: str | None = None, vehicle: str = "cpc", min_height_m: float | None = 0.3
) -> dict:
    """The scenario mapping (the TOML file's content) of a TOGT race file's text.

    Parameters
    ----------
    name : str, optional
        Scenario name (default: the file's stem).
    vehicle : str
        Vehicle preset or file (default ``cpc``, TOGT's quadrotor).
    min_height_m : float or None
        ``[limits] min_height_m``; 0.3 m is TOGT's ``boundZ`` in its shipped parameter sets.

    Raises
    ------
    InputFileError
        Not YAML, no ``orders``, a gate missing, an unknown type or field (named).
    """
    from morphquad.input_files import parse_yaml

    data = parse_yaml(text, source)
    if not isinstance(data, dict):
        raise InputFileError(f"{source}: not a TOGT race file (expected a mapping at the top)")
    for key in ("initState", "endState", "orders"):
        if key not in data:
            raise InputFileError(f"{source}: not a TOGT race file: '{key}' is missing")
    orders = data["orders"]
    if isinstance(orders, str):
        orders = [orders]
    if not isinstance(orders, list) or not orders or not all(isinstance(o, str) for o in orders):
        raise InputFileError(f"{source}: 'orders' must list the gate names in flight order")
    missing = [o for o in orders if o not in data]
    if missing:
        raise InputFileError(f"{source}: 'orders' names {', '.join(missing)}, not defined in the file")
    stem = name or Path(source).stem or "togt-track"
    out: dict[str, Any] = {
        "name": stem[:100],
        "description": f"imported from the TOGT-Planner race file {Path(source).name} ({len(orders)} gates)"[:500],
        "vehicle": vehicle,
        "start": _state(source, "initState", data["initState"]),
        "end": _state(source, "endState", data["endState"]),
        "waypoints": [_gate(source, o, data[o]) for o in orders],
    }
    if min_height_m is not None:
        out["limits"] = {"min_height_m": float(min_height_m)}
    return out
