"""Scenarios: schema, loading, built-in TOML scenarios (the paper's and the CPC Split-S track)."""

from morphquad.scenarios.loading import builtin_names, describe_builtins, load_scenario
from morphquad.scenarios.schema import BoundaryState, Limits, Scenario, Waypoint

__all__ = ["BoundaryState", "Limits", "Scenario", "Waypoint", "builtin_names", "describe_builtins", "load_scenario"]
