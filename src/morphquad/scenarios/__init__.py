"""Scenarios: schema, loading, built-in TOML scenarios (the paper's and the CPC Split-S track)."""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "BoundaryState": "morphquad.scenarios.schema",
        "Limits": "morphquad.scenarios.schema",
        "Scenario": "morphquad.scenarios.schema",
        "Waypoint": "morphquad.scenarios.schema",
        "builtin_names": "morphquad.scenarios.loading",
        "describe_builtins": "morphquad.scenarios.loading",
        "load_scenario": "morphquad.scenarios.loading",
    },
)
