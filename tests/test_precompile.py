"""Compiling the kernels ahead on two cores (morphquad.precompile): the groups prepare exactly the
specialisations a plan and a flight use, and the child process is run and reaped."""

import gc

import numpy as np
import pytest
from numba.core.registry import CPUDispatcher

from morphquad import precompile


def _signatures() -> dict[str, set]:
    out: dict[str, set] = {}
    for obj in gc.get_objects():
        if isinstance(obj, CPUDispatcher) and obj.py_func.__module__.startswith("morphquad"):
            name = f"{obj.py_func.__module__}.{obj.py_func.__qualname__}"
            out.setdefault(name, set()).update(obj.signatures)
    return out


def test_the_groups_prepare_every_kernel_a_plan_and_a_flight_call():
    """After the groups, a trackable plan and a flight call no kernel from Python with a signature
    the groups did not compile or load (a group calling a kernel with other types would leave it
    to compile on first use: then this fails)."""
    from morphquad.control import ControllerOptions
    from morphquad.flight.run import FlightOptions, fly_plan
    from morphquad.flight.trackable import plan_for_tracking
    from morphquad.model.vehicle_file import load_vehicle
    from morphquad.scenarios import load_scenario

    for group in precompile.GROUPS:
        precompile.compile_group(group)
    before = _signatures()
    sc = load_scenario("paper-fig3-seven-stage")
    fopts = FlightOptions(controller=ControllerOptions(kind="improved"), sensors="mocap")
    plan = plan_for_tracking(sc, load_vehicle(sc.vehicle), fopts.controller)
    fly_plan(plan, fopts, duration_s=0.3)
    new = {k: v - before.get(k, set()) for k, v in _signatures().items() if v - before.get(k, set())}
    assert not new, new


def test_compile_ahead_runs_and_reaps_its_child(monkeypatch):
    monkeypatch.setattr(precompile, "cores", lambda: 2)
    seen = []
    with precompile.compile_ahead(True, flight=False, on_progress=seen.append) as ahead:
        child = ahead._child
        assert child is not None
        ahead.wait()
        assert child.returncode == 0
    assert seen and "two cores" in seen[0]


def test_compile_ahead_does_nothing_when_warm_or_on_one_core(monkeypatch):
    with precompile.compile_ahead(False, flight=True) as ahead:
        assert ahead._child is None
        ahead.wait()
    monkeypatch.setattr(precompile, "cores", lambda: 1)
    with precompile.compile_ahead(True, flight=True) as ahead:
        assert ahead._child is None


def test_an_unknown_group_is_refused():
    with pytest.raises(SystemExit):
        precompile.main(["nothing"])


def test_the_plant_group_prepares_the_flights_plant_kernels():
    """``flight-plant`` (compiled by the parent while the child compiles the estimator) leaves the
    integrator, the IMU, the allocation and the Euler angles nothing to compile in a flight: else
    both processes would compile them at once."""
    from morphquad.control import ControllerOptions
    from morphquad.flight.procedure import hover_plan
    from morphquad.flight.run import FlightOptions, fly_plan
    from morphquad.model.presets import get_preset
    from morphquad.scenarios import load_scenario

    precompile.compile_group("flight-plant")
    before = _signatures()
    plan = hover_plan(load_scenario("paper-fig2-a"), get_preset("morphing"), 0.3)
    fly_plan(plan, FlightOptions(controller=ControllerOptions(kind="improved"), sensors="mocap"))
    plant = ("rk4_step", "imu_truth", "_allocate_kernel", "_euler_kernel")
    new = {k: v - before.get(k, set()) for k, v in _signatures().items() if k.endswith(plant)}
    assert set(new) and not any(new.values()), new


def test_the_kernels_are_ready_before_the_calibration_hover(monkeypatch):
    """``before_flight`` runs once, before the first flight: the calibration hover (which flies
    the kernels the child compiles), not only before the lap."""
    from morphquad.flight import procedure
    from morphquad.model.presets import get_preset
    from morphquad.scenarios import load_scenario

    calls: list[str] = []

    def hover(*args, **kwargs):
        calls.append("hover")
        return np.zeros(3)

    def plan(*args, **kwargs):
        calls.append("plan")
        raise _Stop

    monkeypatch.setattr(procedure, "measure_bias", hover)
    monkeypatch.setattr(procedure, "plan_for_tracking", plan)
    with pytest.raises(_Stop):
        procedure.fly_scenario(
            load_scenario("paper-fig2-a"),
            get_preset("morphing"),
            calibration=procedure.CalibrationOptions(),
            before_flight=lambda: calls.append("ready"),
        )
    assert calls == ["ready", "hover", "plan"]


class _Stop(Exception):
    """Raised where the lap would be planned."""
