"""Differential flatness: flat outputs (p, yaw, arm length) -> states and inputs, with gradients."""

from morphquad.flatness.analytic import FigureEight
from morphquad.flatness.map import FlatnessOptions, FlatState, FlatStateGrad, flat_state, flat_state_vjp
from morphquad.flatness.outputs import FlatOutputs, FlatOutputsGrad

__all__ = ["FigureEight", "FlatOutputs", "FlatOutputsGrad", "FlatState", "FlatStateGrad",
           "FlatnessOptions", "flat_state", "flat_state_vjp"]
