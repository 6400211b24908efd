"""TOGT-Planner race files (YAML) to morphquad scenarios.

A TOGT race file holds ``initState`` / ``endState`` (``pos``, ``vel``, ``acc``; the rest is
ignored), ``orders`` (the gate names in flight order) and one table per gate with a ``type``:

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
``+length/2`` along the normal, as morphquad does when the track comes from that side).  ``rpy``
uses the same convention (:mod:`morphquad.scenarios.geometry`).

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
    return out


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

    def f(key: str, default: float | None = None) -> float:
        if key not in g:
            if default is None:
                raise InputFileError(f"{where}: a {kind} needs '{key}'")
            return default
        return _num(f"{where}.{key}", g[key])

    pos = _vec(f"{where}.position", g.get("position"))
    name = str(g.get("name", ""))[:60]
    label = f"{order} ({name})" if name else order
    if shape == "ball":
        return {"name": label, "center": pos, "radius": f("radius") - 0.5 * f("margin", 0.0)}
    w: dict[str, Any] = {"name": label, "shape": shape, "position": pos, "rpy_deg": _vec(f"{where}.rpy", g.get("rpy"))}
    if shape == "rectangle":
        w["width_m"], w["height_m"] = f("width") - f("marginW", 0.0), f("height") - f("marginH", 0.0)
    elif shape == "triangle":
        w["width_m"], w["height_m"] = f("width") - f("margin", 0.0), f("height") - f("margin", 0.0)
    elif shape == "pentagon":
        w["radius_m"] = f("radius") - f("margin", 0.0)
    else:
        w["side_m"] = f("side") - f("margin", 0.0)
    length = f("length", 0.0)
    if length > 1e-3:  # TOGT's own threshold for a tunnel
        w["length_m"] = length
        mid = g.get("midpoints", 0)
        if isinstance(mid, bool) or not isinstance(mid, int) or not 0 <= mid <= 20:
            raise InputFileError(f"{where}.midpoints: expected a whole number in [0, 20], got {mid!r}")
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
