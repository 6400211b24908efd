"""Differential flatness: flat outputs (p, yaw, arm length) -> states and inputs, with gradients."""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "FigureEight": "morphquad.flatness.analytic",
        "FlatOutputs": "morphquad.flatness.outputs",
        "FlatOutputsGrad": "morphquad.flatness.outputs",
        "FlatState": "morphquad.flatness.map",
        "FlatStateGrad": "morphquad.flatness.map",
        "FlatnessOptions": "morphquad.flatness.map",
        "flat_state": "morphquad.flatness.map",
        "flat_state_vjp": "morphquad.flatness.map",
    },
)
