"""One declaration per parameter: the frozen dataclasses of :mod:`morphquad.model` declare each
field once with :func:`param` (unit, description, bounds), and everything else is derived from
that declaration -- the field validation, the pydantic model of a vehicle file (strict types,
unknown keys refused), the mapping a vehicle file or ``vehicle show --json`` holds, and the rows
of the CLI table.

Supported field types: ``float``, ``str``, ``tuple[float, ...]`` (fixed length), their
``| None`` forms, and nested parameter dataclasses (``| None`` allowed).
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Iterator
from dataclasses import MISSING, dataclass
from functools import cache
from typing import Any

from morphquad.errors import VehicleParamsError


@dataclass(frozen=True)
class ParamInfo:
    """Metadata of one declared parameter.

    Attributes
    ----------
    unit : str            SI unit ("" when dimensionless or not numeric)
    doc : str             one-line description
    gt, ge, lt, le : float or None   bounds on the value (each element of a tuple)
    label : str           short label for tables (default: the field name)
    in_file : bool        whether a vehicle file may set it
    """

    unit: str
    doc: str
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    label: str = ""
    in_file: bool = True


def param(
    unit: str,
    doc: str,
    *,
    default: Any = MISSING,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    label: str = "",
    in_file: bool = True,
    compare: bool = True,
) -> Any:
    """A dataclass field carrying its :class:`ParamInfo` (use as ``x: float = param(...)``)."""
    info = ParamInfo(unit, doc, gt, ge, lt, le, label, in_file)
    if default is MISSING:
        return dataclasses.field(metadata={"param": info}, compare=compare)
    return dataclasses.field(default=default, metadata={"param": info}, compare=compare)


def info(f: dataclasses.Field) -> ParamInfo:
    """The :class:`ParamInfo` of a declared field."""
    return f.metadata["param"]


def _strip_optional(tp: Any) -> tuple[Any, bool]:
    args = typing.get_args(tp)
    if type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return rest[0], True
    return tp, False


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def declared_fields(cls: type) -> Iterator[tuple[dataclasses.Field, Any, bool]]:
    """``(field, type without None, optional)`` of every declared parameter of ``cls``."""
    for f, tp, optional, _, _ in _declared(cls):
        yield f, tp, optional


@cache
def _declared(cls: Any) -> tuple[tuple[dataclasses.Field, Any, bool, str, int | None], ...]:
    """:func:`declared_fields` with each field's kind (``nested``, ``text``, ``tuple``, ``float``,
    ``str``, ``other``) and tuple length, computed once per class (validation runs per instance)."""
    hints = _hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if "param" not in f.metadata:
            continue
        tp, optional = _strip_optional(hints[f.name])
        n = _tuple_len(tp)
        if _is_nested(tp):
            kind = "nested"
        elif _is_text_tuple(tp):
            kind = "text"
        elif n is not None:
            kind = "tuple"
        elif tp is float:
            kind = "float"
        elif tp is str:
            kind = "str"
        else:
            kind = "other"
        out.append((f, tp, optional, kind, n))
    return tuple(out)


def _is_nested(tp: Any) -> bool:
    return dataclasses.is_dataclass(tp)


def _tuple_len(tp: Any) -> int | None:
    """Fixed length of a ``tuple[float, ...]`` type, -1 for a variable-length one, None otherwise."""
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if args and args[-1] is not Ellipsis:
            return len(args)
        return -1
    return None


def _is_text_tuple(tp: Any) -> bool:
    return typing.get_origin(tp) is tuple and typing.get_args(tp)[:1] == (str,)


def _check_number(name: str, v: Any, pi: ParamInfo) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise VehicleParamsError(name, f"must be a number, got {v!r}")
    if not math.isfinite(v):
        raise VehicleParamsError(name, f"must be finite, got {v!r}")
    if pi.gt is not None and not v > pi.gt:
        _out_of_bounds(name, v, ">", pi.gt, pi)
    if pi.ge is not None and not v >= pi.ge:
        _out_of_bounds(name, v, ">=", pi.ge, pi)
    if pi.lt is not None and not v < pi.lt:
        _out_of_bounds(name, v, "<", pi.lt, pi)
    if pi.le is not None and not v <= pi.le:
        _out_of_bounds(name, v, "<=", pi.le, pi)


def _out_of_bounds(name: str, v: Any, word: str, bound: float, pi: ParamInfo) -> None:
    raise VehicleParamsError(name, f"must be {word} {bound:g}{(' ' + pi.unit) if pi.unit else ''}, got {v!r}")


def validate_declared(obj: Any, prefix: str = "") -> None:
    """Check every declared field of ``obj`` against its type and bounds (nested too).

    Raises
    ------
    VehicleParamsError
        Naming the dotted field, the value and the bound.
    """
    for f, _, optional, kind, n in _declared(obj.__class__):
        name = f"{prefix}{f.name}"
        v = getattr(obj, f.name)
        if v is None:
            if not optional:
                raise VehicleParamsError(name, "is required")
            continue
        pi = info(f)
        if kind == "nested":
            validate_declared(v, f"{name}.")
        elif kind == "text":
            if not all(isinstance(x, str) for x in v):
                raise VehicleParamsError(name, f"must be a list of strings, got {v!r}")
        elif kind == "tuple":
            if n is not None and n >= 0 and len(v) != n:
                raise VehicleParamsError(name, f"must have {n} entries, got {len(v)}")
            for k, x in enumerate(v):
                _check_number(f"{name}[{k}]", x, pi)
        elif kind == "float":
            _check_number(name, v, pi)
        elif kind == "str" and not isinstance(v, str):
            raise VehicleParamsError(name, f"must be a string, got {v!r}")


def normalise(obj: Any) -> None:
    """Coerce declared numeric fields of a frozen dataclass in place: ints to float, sequences
    to tuples of float (call from ``__post_init__``)."""
    for f, _, _, kind, _ in _declared(obj.__class__):
        v = getattr(obj, f.name)
        if v is None or kind == "nested":
            continue
        if kind == "text":
            v = tuple(v)
        elif kind == "tuple" and not isinstance(v, (str, bytes)):
            try:
                v = tuple(float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else x for x in v)
            except TypeError:
                raise VehicleParamsError(f.name, f"must be a sequence of numbers, got {v!r}") from None
        elif kind == "float" and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        else:
            continue
        object.__setattr__(obj, f.name, v)


def to_mapping(obj: Any) -> dict[str, Any]:
    """The file mapping of ``obj``: declared file fields by name, tuples as lists, nested
    dataclasses as sub-tables, ``None`` omitted."""
    out: dict[str, Any] = {}
    for f, tp, _ in declared_fields(type(obj)):
        if not info(f).in_file:
            continue
        v = getattr(obj, f.name)
        if v is None:
            continue
        if _is_nested(tp):
            out[f.name] = to_mapping(v)
        elif isinstance(v, tuple):
            out[f.name] = list(v)
        else:
            out[f.name] = v
    return out


def from_mapping(cls: type, data: dict[str, Any]) -> Any:
    """Build ``cls`` (nested dataclasses too) from a complete mapping of declared fields."""
    kwargs: dict[str, Any] = {}
    for f, tp, _ in declared_fields(cls):
        if f.name not in data:
            continue
        v = data[f.name]
        kwargs[f.name] = from_mapping(tp, v) if _is_nested(tp) and isinstance(v, dict) else v
    return cls(**kwargs)


def required_names(cls: type) -> list[str]:
    """Declared fields without a default."""
    return [f.name for f, _, _ in declared_fields(cls) if f.default is MISSING and f.default_factory is MISSING]


def rows(obj: Any, prefix: str = "") -> list[tuple[str, Any, str, str]]:
    """``(dotted name, value, unit, description)`` of every declared field (nested flattened)."""
    out: list[tuple[str, Any, str, str]] = []
    for f, tp, _ in declared_fields(type(obj)):
        v = getattr(obj, f.name)
        pi = info(f)
        if _is_nested(tp) and v is not None:
            out += rows(v, f"{prefix}{f.name}.")
        else:
            out.append((f"{prefix}{f.name}", v, pi.unit, pi.doc))
    return out


@cache
def file_model(cls: type) -> Any:
    """A pydantic model of the file shape of ``cls``: every field optional (a file may override
    a base), numbers strict (no strings or booleans), finite, within bounds; unknown keys
    refused; nested dataclasses as nested models."""
    from typing import Annotated

    from pydantic import BaseModel, ConfigDict, Field, create_model

    class _Strict(BaseModel):
        model_config = ConfigDict(extra="forbid", frozen=True)

    fields: dict[str, Any] = {}
    for f, tp, _ in declared_fields(cls):
        pi = info(f)
        if not pi.in_file:
            continue
        number = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=pi.gt, ge=pi.ge, lt=pi.lt, le=pi.le)]
        n = _tuple_len(tp)
        ann: Any
        if _is_nested(tp):
            ann = file_model(tp)
        elif _is_text_tuple(tp):
            ann = list[Annotated[str, Field(strict=True, max_length=500)]]
        elif n is not None:
            ann = tuple[(number,) * n] if n >= 0 else list[number]  # type: ignore[misc]
        elif tp is float:
            ann = number
        elif tp is str:
            ann = Annotated[str, Field(strict=True, min_length=1, max_length=200)]
        else:  # pragma: no cover - a new field type must be handled above
            raise TypeError(f"unsupported field type {tp!r} for {cls.__name__}.{f.name}")
        fields[f.name] = (ann | None, Field(default=None, description=f"{pi.doc} [{pi.unit}]" if pi.unit else pi.doc))
    return create_model(f"{cls.__name__}File", __base__=_Strict, **fields)
