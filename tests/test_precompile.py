"""Compiling the kernels ahead on two cores (morphquad.precompile): the groups prepare exactly the
specialisations a plan and a flight use, and the child process is run and reaped."""

import gc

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
