"""Nonlinear simulation: RK4 integrator, simulator, disturbances, logs, feed-forward replay."""

from morphquad.model.dynamics import PlantState
from morphquad.sim.disturbance import ConstantDisturbance, GustDisturbance, UniformDisturbance
from morphquad.sim.feedforward import FeedForwardController
from morphquad.sim.log import SimLog
from morphquad.sim.simulator import ActuatorCommand, SimOptions, Simulator

__all__ = ["ActuatorCommand", "ConstantDisturbance", "FeedForwardController", "GustDisturbance",
           "PlantState", "SimLog", "SimOptions", "Simulator", "UniformDisturbance"]
