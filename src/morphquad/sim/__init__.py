"""Nonlinear simulation: RK4 integrator, simulator, sensors, disturbances, logs, feed-forward replay."""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "ActuatorCommand": "morphquad.sim.simulator",
        "ConstantDisturbance": "morphquad.sim.disturbance",
        "FeedForwardController": "morphquad.sim.feedforward",
        "GustDisturbance": "morphquad.sim.disturbance",
        "PlantState": "morphquad.model.dynamics",
        "SENSOR_NAMES": "morphquad.sim.sensors",
        "SensorFrame": "morphquad.sim.simulator",
        "SensorStream": "morphquad.sim.sensors",
        "SensorSuite": "morphquad.sim.sensors",
        "SimLog": "morphquad.sim.log",
        "SimOptions": "morphquad.sim.simulator",
        "Simulator": "morphquad.sim.simulator",
        "UniformDisturbance": "morphquad.sim.disturbance",
        "sensor_preset": "morphquad.sim.sensors",
    },
)
