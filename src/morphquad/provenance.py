"""Provenance: what every output records so that its case can be rerun -- the morphquad version,
the full vehicle, the scenario (source, SHA-256 and text), the options and the seeds."""

from __future__ import annotations

import dataclasses
import hashlib
import platform
import sys
from datetime import UTC, datetime
from typing import Any

from morphquad._version import __version__


def options_mapping(options: Any) -> Any:
    """A frozen options dataclass (nested ones too) as a plain mapping; other values unchanged."""
    if dataclasses.is_dataclass(options) and not isinstance(options, type):
        return {f.name: options_mapping(getattr(options, f.name)) for f in dataclasses.fields(options)}
    if isinstance(options, tuple):
        return [options_mapping(v) for v in options]
    if isinstance(options, dict):
        return {k: options_mapping(v) for k, v in options.items()}
    return options


def scenario_record(scenario: Any) -> dict[str, Any]:
    """Name, source, SHA-256 and text of a :class:`~morphquad.scenarios.schema.Scenario`."""
    text = getattr(scenario, "text", "") or ""
    return {
        "name": scenario.name,
        "source": getattr(scenario, "source", ""),
        "sha256": hashlib.sha256(text.encode("utf-8")).hexdigest() if text else None,
        "vehicle": scenario.vehicle,
        "text": text or None,
    }


def provenance(*, vehicle: Any = None, scenario: Any = None, **options: Any) -> dict[str, Any]:
    """The provenance record of an output.

    Parameters
    ----------
    vehicle : VehicleParams, optional
        Recorded in full (its file mapping: it loads back as the same vehicle).
    scenario : Scenario, optional
    **options
        Named option objects (planner, controller, sensors, flight, seeds ...), recorded as mappings.
    """
    rec: dict[str, Any] = {
        "morphquad_version": __version__,
        "python": platform.python_version(),
        "platform": platform.platform(terse=True),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "argv": list(sys.argv),
    }
    if vehicle is not None:
        from morphquad.model.vehicle_file import vehicle_to_mapping

        rec["vehicle"] = vehicle_to_mapping(vehicle)
    if scenario is not None:
        rec["scenario"] = scenario_record(scenario)
    for k, v in options.items():
        rec[k] = options_mapping(v)
    return rec
