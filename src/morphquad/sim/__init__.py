"""Nonlinear simulation: RK4 integrator, simulator, disturbances, logs, feed-forward replay."""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "ActuatorCommand": "morphquad.sim.simulator",
    "ConstantDisturbance": "morphquad.sim.disturbance",
    "FeedForwardController": "morphquad.sim.feedforward",
    "GustDisturbance": "morphquad.sim.disturbance",
    "PlantState": "morphquad.model.dynamics",
    "SimLog": "morphquad.sim.log",
    "SimOptions": "morphquad.sim.simulator",
    "Simulator": "morphquad.sim.simulator",
    "UniformDisturbance": "morphquad.sim.disturbance",
})
