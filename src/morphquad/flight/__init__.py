"""Closed-loop flights and their metrics: trackable plans, the flight loop, the metrics."""

from morphquad.flight.metrics import FlightMetrics, GateFlyby, flight_metrics
from morphquad.flight.run import PLANTS, FlightOptions, FlightResult, fly_plan
from morphquad.flight.trackable import TRACKING_ROTOR_MARGIN, plan_for_tracking, tracking_limits

__all__ = ["PLANTS", "TRACKING_ROTOR_MARGIN", "FlightMetrics", "FlightOptions", "FlightResult", "GateFlyby",
           "flight_metrics", "fly_plan", "plan_for_tracking", "tracking_limits"]
