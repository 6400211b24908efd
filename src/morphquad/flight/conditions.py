"""Named flight conditions of the robustness study: sensors, plant mismatch, aerodynamics,
disturbances, each one change from the nominal flight (and one of several at once), plus the
variants of the procedure (one-shot plan, an identification flight first, the paper's controller).

Used by ``benchmarks/robustness.py`` and the built-in ``robustness`` sweep.  Every condition flies
what ``morphquad track SCENARIO`` flies (:func:`~morphquad.flight.procedure.track_scenario`: the
hover calibration, the refined trackable plan, the lap), with the condition's flags.  A condition
changes the *plant* (the simulated vehicle) and the flight, never the controller's model: the
controller always flies on the nominal vehicle and the plan made for it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from morphquad.errors import UnknownNameError
from morphquad.model.params import VehicleParams


def _scaled3(v: tuple[float, float, float], k: float) -> tuple[float, float, float]:
    return (v[0] * k, v[1] * k, v[2] * k)


@dataclass(frozen=True, kw_only=True)
class Condition:
    """One flight condition (the ``track`` flags it stands for in brackets).

    Parameters
    ----------
    name, description : str
    sensors : str                 sensor preset (``ideal``, ``mocap``, ``onboard``) [--sensors]
    plant : str                   ``morphquad``, ``rotorpy`` or ``rotorpy-aero`` [--plant]
    mass_scale, inertia_scale, motor_time_constant_scale, thrust_coeff_scale : float
        The plant's parameters over the model's [--plant-vehicle].
    disturbance_mps2 : float      uniform disturbance amplitude per axis (the paper's: 0.01)
                                  [--disturbance]
    one_shot : bool or None       the one-shot trackable plan [--fast] (None: the command's
                                  default, refined for the improved controller, one-shot for
                                  the paper's; False: the refined plan whatever the controller)
    identify_first : bool         fly one identification lap first and fly the lap on the model
                                  it fits (the ``identify drag`` workflow; aerodynamic plants)
    controller : str              controller kind [--controller]
    """

    name: str
    description: str
    sensors: str = "ideal"
    plant: str = "morphquad"
    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    motor_time_constant_scale: float = 1.0
    thrust_coeff_scale: float = 1.0
    disturbance_mps2: float = 0.01
    one_shot: bool | None = None
    identify_first: bool = False
    controller: str = "improved"

    def plant_vehicle(self, model: VehicleParams) -> VehicleParams:
        """The simulated vehicle under this condition."""
        scales = (self.mass_scale, self.inertia_scale, self.motor_time_constant_scale, self.thrust_coeff_scale)
        if scales == (1, 1, 1, 1):
            return model
        return dataclasses.replace(
            model,
            name=f"{model.name}@{self.name}",
            mass_kg=model.mass_kg * self.mass_scale,
            inertia_base_kgm2=_scaled3(model.inertia_base_kgm2, self.inertia_scale),
            inertia_arm_kg=_scaled3(model.inertia_arm_kg, self.inertia_scale),
            motor_time_constant_s=model.motor_time_constant_s * self.motor_time_constant_scale,
            thrust_coeff_n_per_radps2=model.thrust_coeff_n_per_radps2 * self.thrust_coeff_scale,
        )


CONDITIONS: tuple[Condition, ...] = (
    Condition(name="nominal", description="ideal sensors, the paper's disturbance"),
    Condition(name="mocap", description="motion capture + IMU + estimator (the track default)", sensors="mocap"),
    Condition(name="onboard", description="onboard VIO-grade pose + IMU + estimator", sensors="onboard"),
    Condition(
        name="rotorpy-aero", description="RotorPy with its aerodynamics, no identification flight", plant="rotorpy-aero"
    ),
    Condition(name="mass+10%", description="plant 10 % heavier than the model", mass_scale=1.1),
    Condition(name="mass-10%", description="plant 10 % lighter than the model", mass_scale=0.9),
    Condition(name="inertia x1.3", description="plant inertia 1.3x the model's", inertia_scale=1.3),
    Condition(name="motor tau x2", description="plant motor lag twice the model's", motor_time_constant_scale=2.0),
    Condition(name="k_T -5%", description="plant thrust coefficient 5 % below the model's", thrust_coeff_scale=0.95),
    Condition(
        name="updraft", description="disturbance U[0, 2] m/s^2 per axis: mean 1 m/s^2 upward", disturbance_mps2=2.0
    ),
    Condition(
        name="all at once",
        description="mocap + RotorPy aerodynamics + plant 10 % lighter",
        sensors="mocap",
        plant="rotorpy-aero",
        mass_scale=0.9,
    ),
)
"""The conditions of the matrix (single changes use ideal sensors so each shows its own effect)."""

EXTRA_CONDITIONS: tuple[Condition, ...] = (
    Condition(
        name="mocap+aero", description="motion capture in RotorPy's aerodynamics", sensors="mocap", plant="rotorpy-aero"
    ),
    Condition(
        name="one-shot", description="mocap, the one-shot trackable plan (track --fast)", sensors="mocap", one_shot=True
    ),
    Condition(
        name="aero, identified",
        description="mocap in RotorPy's aerodynamics, after an identification lap (identify drag)",
        sensors="mocap",
        plant="rotorpy-aero",
        identify_first=True,
    ),
    Condition(
        name="paper",
        description="mocap, the paper's controller on its one-shot plan (track --controller paper)",
        sensors="mocap",
        controller="paper",
    ),
    Condition(
        name="paper, refined",
        description="mocap, the paper's controller on the refined plan (not a track default)",
        sensors="mocap",
        controller="paper",
        one_shot=False,
    ),
)
"""Variants of the procedure, flown on some scenarios (``benchmarks/robustness.py``)."""

CONDITION_NAMES = tuple(c.name for c in CONDITIONS + EXTRA_CONDITIONS)


def condition(name: str) -> Condition:
    """A condition by name.

    Raises
    ------
    UnknownNameError
    """
    for c in CONDITIONS + EXTRA_CONDITIONS:
        if c.name == name:
            return c
    raise UnknownNameError(f"unknown flight condition {name!r}; known: {', '.join(CONDITION_NAMES)}")


def identified_model(scenario, model: VehicleParams, plant_vehicle: VehicleParams, plant: str, seed: int = 0):
    """The model after one identification flight: the scenario's one-shot trackable plan flown in
    ``plant`` (ideal sensors), its log fitted for drag and lift
    (:func:`~morphquad.model.aero_identification.identify_aero`).  Returns ``(model, fit)``."""
    from morphquad.flight.run import FlightOptions, fly_plan
    from morphquad.flight.trackable import plan_for_tracking
    from morphquad.model.aero_identification import identify_aero
    from morphquad.planning.options import PlannerOptions

    plan = plan_for_tracking(scenario, model, planner_options=PlannerOptions(two_stage=False))
    res = fly_plan(plan, FlightOptions(sensors="ideal", plant=plant, seed=seed + 7919), plant_vehicle=plant_vehicle)
    log = res.log
    thrust = model.thrust_coeff_n_per_radps2 * log.rotor_speed_radps**2  # what rotor telemetry gives
    fit = identify_aero(model, log.time_s, log.velocity_mps, log.quaternion_wxyz, thrust)
    return fit.apply(model), fit


def fly_condition(
    scenario, model: VehicleParams, cond: Condition, *, seed: int = 0, controller=None, planner_options=None
):
    """Fly ``scenario`` under ``cond`` the way ``morphquad track SCENARIO`` with the condition's
    flags does (:func:`~morphquad.flight.procedure.track_scenario`), after an identification
    flight when the condition asks for one.

    Parameters
    ----------
    controller : ControllerOptions, optional
        Overrides the condition's controller kind (an A/B study of controller options).
    planner_options : PlannerOptions, optional
        The planner's settings (a sweep's ``planner.*`` keys); the condition's ``one_shot`` applies
        on top.

    Returns :class:`~morphquad.flight.procedure.ScenarioFlight`.
    """
    from morphquad.control import ControllerOptions
    from morphquad.flight.procedure import track_scenario
    from morphquad.flight.run import FlightOptions

    plant_v = cond.plant_vehicle(model)
    flying_model = model
    if cond.identify_first:
        from morphquad.errors import InputError

        try:
            flying_model, _ = identified_model(scenario, model, plant_v, cond.plant, seed)
        except InputError as exc:  # a hop too slow to tell drag from noise: fly the model as it is
            import logging

            logging.getLogger(__name__).info("no aerodynamic identification for %s: %s", scenario.name, exc)
    opts = FlightOptions(
        controller=controller or ControllerOptions(kind=cond.controller),
        sensors=cond.sensors,
        plant=cond.plant,
        disturbance_mps2=cond.disturbance_mps2,
        seed=seed,
    )
    return track_scenario(
        scenario, flying_model, opts, fast=cond.one_shot, planner_options=planner_options, plant_vehicle=plant_v
    )
