"""Sweep files: a base case and the axes to vary, expanded into cases with deterministic ids.

File shape (TOML)::

    name = "arm-range"
    description = "lap time against the shortest arm"
    task = "plan"                       # plan | plan-map | track | plan+track
    seeds = [0]                         # flight seeds (default [0])
    [base]                              # fields of every case (below)
    scenario = "paper-fig3-seven-stage"
    vehicle = "morphing"
    "planner.two_stage" = true
    [[axes]]                            # a grid axis: every value, crossed with the other axes
    field = "vehicle.arm_length_min_m"
    values = [0.11, 0.13, 0.15]
    [random]                            # optional: seeded random samples, crossed with the grid
    samples = 10
    seed = 0
    [[random.axes]]
    field = "plant.mass_scale"
    low = 0.9
    high = 1.1                          # uniform in [low, high]; or choices = [...]

Fields:

=================================  ===============================================================
``scenario``                       built-in name, scenario TOML, TOGT YAML, or ``random-N`` (the
                                   seeded random track N of :mod:`morphquad.scenarios.random`)
``vehicle``                        preset or vehicle TOML (default: the scenario's)
``vehicle.<field>``                a :class:`~morphquad.model.params.VehicleParams` field of the
                                   model (plan, controller and plant alike)
``plant.<scale>``                  plant mismatch: ``mass_scale``, ``inertia_scale``,
                                   ``motor_time_constant_scale``, ``thrust_coeff_scale``
``condition``                      a robustness condition by name (:mod:`morphquad.flight.conditions`)
``sensors`` / ``plant``            ``ideal|mocap|onboard`` / ``morphquad|rotorpy|rotorpy-aero``
``disturbance_mps2``               uniform disturbance amplitude per axis
``controller``                     ``improved`` or ``paper``
``controller.tilt_max_deg``        the controller's tilt bound
``planner.<key>``                  a planner option by its flat key
                                   (:data:`~morphquad.planning.options.FLAT_KEYS`)
``seed``                           the flight seed (usually from ``seeds``)
``map.kind`` / ``map.seed``        instead of ``scenario``: the generated map ``map-<kind>-<seed>``
                                   (:mod:`morphquad.maps.kinds`; ``map.seed`` default 0)
=================================  ===============================================================

Task ``plan-map`` plans a map scenario (any other is an error row) and keeps the map's rows:
``plan.map.stages_s.*`` (each stage's wall time), ``plan.map.clearance.*`` (the frame's distance
to the raw points), the corridor's size; no passage for the smallest frame is status
``no_passage`` with ``map.stopped_at_m``.

Explicit ``sensors``/``plant``/``disturbance_mps2``/``plant.*`` override a ``condition``'s.

Every value has the type of its field, strictly (:func:`value_problem`): ``"false"`` is not a
boolean, ``1`` is not a string, ``0.5`` is not a whole number; a random axis with ``low``/``high``
needs a number field (``choices`` for the others).  The number of cases (grid x samples x seeds) is
counted before any case is built and may be at most :data:`MAX_CASES`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass
from functools import lru_cache
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictFloat, StrictInt, StrictStr, model_validator

PLANT_SCALES = ("mass_scale", "inertia_scale", "motor_time_constant_scale", "thrust_coeff_scale")
TOP_FIELDS = (
    "scenario",
    "vehicle",
    "condition",
    "sensors",
    "plant",
    "disturbance_mps2",
    "controller",
    "controller.tilt_max_deg",
    "seed",
    "map.kind",
    "map.seed",
)
MAX_CASES = 100_000
"""Most cases a sweep may have (counted before any is built)."""
Scalar = StrictBool | StrictInt | StrictFloat | StrictStr | list[StrictInt | StrictFloat]
"""A value as written in the file (no coercion: :func:`value_problem` checks it against its field)."""
_TEXT_FIELDS = ("scenario", "vehicle", "condition", "sensors", "plant", "controller", "map.kind")


def vehicle_fields() -> tuple[str, ...]:
    """The :class:`~morphquad.model.params.VehicleParams` fields a sweep may set (numbers and tuples)."""
    import dataclasses

    from morphquad.model.params import VehicleParams

    return tuple(f.name for f in dataclasses.fields(VehicleParams) if f.name not in ("name", "arm", "assumptions"))


def field_problem(name: str) -> str | None:
    """Why ``name`` is not a sweep field, or None."""
    if name in TOP_FIELDS:
        return None
    head, _, tail = name.partition(".")
    if head == "plant" and tail in PLANT_SCALES:
        return None
    if head == "vehicle" and tail:
        return (
            None
            if tail in vehicle_fields()
            else f"'{tail}' is not a vehicle field (one of {', '.join(vehicle_fields())})"
        )
    if head == "planner" and tail:
        from morphquad.planning.options import FLAT_KEYS

        return None if tail in FLAT_KEYS else f"'{tail}' is not a planner option"
    return (
        f"unknown field {name!r} (known: {', '.join(TOP_FIELDS)}, vehicle.<field>, plant.<"
        f"{'|'.join(PLANT_SCALES)}>, planner.<option>)"
    )


@lru_cache(maxsize=1)
def _planner_types() -> dict[str, str]:
    """The value kind of every flat planner key (:data:`~morphquad.planning.options.FLAT_KEYS`),
    from the type of the grouped field it sets."""
    import typing

    from morphquad.planning import options as o

    groups = {
        "": o.PlannerOptions,
        "stages": o.StageOptions,
        "sampling": o.SamplingOptions,
        "margins": o.MarginOptions,
        "guess": o.GuessOptions,
    }
    solvers = {"alm": o.AlmOptions, "smoothed-l1": o.SmoothedL1Options}
    out = {}
    for key, (group, name) in o.FLAT_KEYS.items():
        if key == "penalty":
            out[key] = "str"
            continue
        cls = groups.get(group)
        if group == "solver":
            kind, _, name = name.partition(".")
            cls = solvers.get(kind)
        hints = typing.get_type_hints(cls) if cls is not None else {}
        out[key] = _kind(hints[name]) if name in hints else "other"
    return out


@lru_cache(maxsize=1)
def _vehicle_types() -> dict[str, str]:
    import dataclasses
    import typing

    from morphquad.model.params import VehicleParams

    hints = typing.get_type_hints(VehicleParams)
    return {f.name: _kind(hints[f.name]) for f in dataclasses.fields(VehicleParams)}


def _kind(tp: Any) -> str:
    """``bool``, ``int``, ``float``, ``str``, ``floats`` (a tuple of numbers) or ``other`` (an
    optional type counts as its non-None part)."""
    import typing

    args = [a for a in typing.get_args(tp) if a is not type(None)]
    if typing.get_origin(tp) is not None and type(None) in typing.get_args(tp) and len(args) == 1:
        tp = args[0]
    if tp is bool or tp is int or tp is float or tp is str:
        return tp.__name__
    if typing.get_origin(tp) is Literal and all(isinstance(a, str) for a in typing.get_args(tp)):
        return "str"
    if typing.get_origin(tp) is tuple and all(a in (float, Ellipsis) for a in typing.get_args(tp)):
        return "floats"
    return "other"


def field_kind(name: str) -> str:
    """The type a sweep field's values must have (:func:`_kind`'s names; ``name`` a known field)."""
    if name in _TEXT_FIELDS:
        return "str"
    if name in ("seed", "map.seed"):
        return "int"
    if name in ("disturbance_mps2", "controller.tilt_max_deg") or name.startswith("plant."):
        return "float"
    head, _, tail = name.partition(".")
    return (_vehicle_types() if head == "vehicle" else _planner_types()).get(tail, "other")


def value_problem(name: str, value: Any) -> str | None:
    """Why ``value`` cannot be a value of the sweep field ``name`` (strict types), or None."""
    import math

    kind = field_kind(name)
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    ok = {
        "bool": isinstance(value, bool),
        "int": isinstance(value, int) and not isinstance(value, bool),
        "float": number and math.isfinite(value),
        "str": isinstance(value, str),
        "floats": isinstance(value, list)
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value),
    }.get(kind, False)
    if ok:
        return None
    want = {
        "bool": "true or false (not a string)",
        "int": "a whole number",
        "float": "a finite number",
        "str": "a string",
        "floats": "a list of numbers",
    }.get(kind, "a value a sweep can set (this field cannot be swept)")
    return f"{name} must be {want}, got {value!r}"


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class AxisFile(_Model):
    """A grid axis."""

    field: str
    values: list[Scalar] = Field(min_length=1, max_length=10_000)

    @model_validator(mode="after")
    def _known(self) -> AxisFile:
        why = field_problem(self.field) or next(
            (p for p in (value_problem(self.field, v) for v in self.values) if p), None
        )
        if why:
            raise ValueError(why)
        return self


class RandomAxisFile(_Model):
    """A random axis: uniform in ``[low, high]`` or one of ``choices``."""

    field: str
    low: Annotated[float, Field(strict=True, allow_inf_nan=False)] | None = None
    high: Annotated[float, Field(strict=True, allow_inf_nan=False)] | None = None
    choices: list[Scalar] | None = Field(default=None, min_length=1, max_length=10_000)

    @model_validator(mode="after")
    def _shape(self) -> RandomAxisFile:
        why = field_problem(self.field)
        if why:
            raise ValueError(why)
        if (self.choices is None) == (self.low is None or self.high is None):
            raise ValueError("give 'low' and 'high', or 'choices'")
        if self.low is not None and self.high is not None and not self.low <= self.high:
            raise ValueError(f"low {self.low} > high {self.high}")
        if self.choices is not None:
            why = next((p for p in (value_problem(self.field, v) for v in self.choices) if p), None)
        elif field_kind(self.field) != "float":
            why = f"{self.field} takes {field_kind(self.field)} values: give 'choices', not low/high"
        else:
            why = None
        if why:
            raise ValueError(why)
        return self


class RandomFile(_Model):
    """``[random]``: seeded samples."""

    samples: Annotated[int, Field(strict=True, ge=1, le=MAX_CASES)]
    seed: Annotated[int, Field(strict=True, ge=0)] = 0
    axes: list[RandomAxisFile] = Field(min_length=1)


class SweepFile(_Model):
    """The sweep TOML file (module docstring)."""

    name: str = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.+-]+$")
    description: str = Field(default="", max_length=500)
    task: Literal["plan", "plan-map", "track", "plan+track"] = "plan+track"
    seeds: list[Annotated[int, Field(strict=True, ge=0)]] = Field(default=[0], min_length=1, max_length=1000)
    base: dict[str, Scalar] = Field(default_factory=dict)
    axes: list[AxisFile] = Field(default_factory=list)
    random: RandomFile | None = None

    @model_validator(mode="after")
    def _fields(self) -> SweepFile:
        for k, v in self.base.items():
            why = field_problem(k) or value_problem(k, v)
            if why:
                raise ValueError(f"base: {why}")
        names = [a.field for a in self.axes] + ([a.field for a in self.random.axes] if self.random else [])
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"axes vary {', '.join(sorted(dup))} more than once")
        given = {n for n in (*self.base, *names) if n in ("scenario", "map.kind")}
        if not given:
            raise ValueError("no scenario: set base.scenario or vary 'scenario' (or 'map.kind')")
        if len(given) > 1:
            raise ValueError("give 'scenario' or 'map.kind', not both")
        n = self.count()
        if n > MAX_CASES:
            sizes = " x ".join(
                [*(str(len(a.values)) for a in self.axes)]
                + ([f"{self.random.samples} samples"] if self.random else [])
                + [f"{len(self.seeds)} seed(s)"]
            )
            raise ValueError(f"the sweep has {n} cases ({sizes}), more than the {MAX_CASES} a sweep may have")
        return self

    def count(self) -> int:
        """The number of cases, computed without building them (grid x samples x seeds)."""
        n = len(self.seeds) * (self.random.samples if self.random else 1)
        for a in self.axes:
            n *= len(a.values)
        return n


@dataclass(frozen=True)
class Case:
    """One case: its parameters (field -> value, the task included) and its id."""

    params: tuple[tuple[str, Any], ...]

    @property
    def mapping(self) -> dict[str, Any]:
        """The parameters as a dict."""
        return dict(self.params)

    @property
    def case_id(self) -> str:
        """16 hex digits of the SHA-256 of the canonical parameters: the same case, the same id."""
        text = json.dumps(self.mapping, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the file model, its text and where it came from."""

    file: SweepFile
    text: str
    source: str

    @property
    def name(self) -> str:
        """The sweep's name."""
        return self.file.name

    @property
    def varied(self) -> tuple[str, ...]:
        """The fields the axes vary (grid, then random), without the seed."""
        f = self.file
        return tuple(a.field for a in f.axes) + (tuple(a.field for a in f.random.axes) if f.random else ())

    def cases(self) -> list[Case]:
        """Every case: grid x random samples x seeds, in a fixed order."""
        import numpy as np

        f = self.file
        if f.count() > MAX_CASES:  # counted (and refused) by the file model; kept for a model built by hand
            from morphquad.errors import InputFileError

            raise InputFileError(f"{self.source}: the sweep has {f.count()} cases, more than {MAX_CASES}")
        grid = list(itertools.product(*[[(a.field, v) for v in a.values] for a in f.axes])) or [()]
        draws: list[tuple[tuple[str, Any], ...]] = [()]
        if f.random is not None:
            rng = np.random.default_rng(f.random.seed)
            draws = []
            for _ in range(f.random.samples):
                one = []
                for a in f.random.axes:
                    if a.choices is not None:
                        one.append((a.field, a.choices[int(rng.integers(len(a.choices)))]))
                    else:
                        lo, hi = float(a.low or 0.0), float(a.high or 0.0)  # both set (validated)
                        one.append((a.field, float(rng.uniform(lo, hi))))
                draws.append(tuple(one))
        out = []
        for g in grid:
            for d in draws:
                for s in f.seeds:
                    params = {**f.base, **dict(g), **dict(d), "task": f.task}
                    params.setdefault("seed", s)
                    out.append(Case(tuple(sorted(params.items()))))
        return out


def parse_sweep(text: str, source: str) -> SweepSpec:
    """Validate a sweep file's text.

    Raises
    ------
    InputFileError
        Invalid TOML or a field that fails validation (named).
    """
    from pydantic import ValidationError

    from morphquad.errors import InputFileError
    from morphquad.input_files import parse_toml
    from morphquad.model.vehicle_file import format_validation_error

    data = parse_toml(text, source)
    try:
        return SweepSpec(SweepFile.model_validate(data), text, source)
    except ValidationError as err:
        raise InputFileError(format_validation_error(source, err)) from None
