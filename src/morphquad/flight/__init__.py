"""Closed-loop flights and their metrics: trackable plans, the flight loop, the metrics."""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "FlightMetrics": "morphquad.flight.metrics",
        "FlightOptions": "morphquad.flight.run",
        "FlightResult": "morphquad.flight.run",
        "FlightStatus": "morphquad.flight.run",
        "GateFlyby": "morphquad.flight.metrics",
        "PLANTS": "morphquad.flight.run",
        "TRACKING_ROTOR_MARGIN": "morphquad.flight.trackable",
        "TrackingMargins": "morphquad.flight.trackable",
        "CONDITIONS": "morphquad.flight.conditions",
        "Condition": "morphquad.flight.conditions",
        "flight_metrics": "morphquad.flight.metrics",
        "fly_plan": "morphquad.flight.run",
        "plan_for_tracking": "morphquad.flight.trackable",
        "tracking_limits": "morphquad.flight.trackable",
    },
)
