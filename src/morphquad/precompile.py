"""Compile the numba kernels of a plan and a flight ahead of their first use, on both cores.

A cold cache (the first run of a version) spends most of a command compiling: the planner's cost
(the per-piece pass with the flatness map, its VJP and the penalty), its serial parts (MINCO, the
maps, L-BFGS, the samplers) and the flight's estimator, controller and plant.  numba compiles in
one thread, so :func:`compile_ahead` spreads the independent groups over two processes: this
process compiles some while a child process (``python -m morphquad.precompile GROUP ...``)
compiles the others into the same cache; then the command runs as on a warm cache.  The result
does not depend on it (the cache holds the same machine code whoever compiled it); a child that
fails only leaves its kernels to be compiled on first use.

Groups (each calls the library as a plan or a flight does, on a tiny case, so that the kernels
compile for exactly the types those use):

* ``plan-serial``: the decision-vector assembly, MINCO's solve and adjoint, the sampling levels,
  the dense checks' sampler and L-BFGS' helpers;
* ``plan-pieces``: the per-piece pass (the flatness map and its VJP, the penalty, the piece
  sampler and its transpose);
* ``plan-cost``: the cost kernel that runs the pieces over the threads (after the two above);
* ``flight-plant``: the plant's integrator and IMU, the rotor allocation and the Euler angles (a
  flight's kernels outside the estimator), compiled by this process before the planner's so that
  the child's ``flight`` finds them in the cache;
* ``flight``: a short hover flown with the command's flight options (estimator, controller, plant).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

GROUPS = ("plan-serial", "plan-pieces", "plan-cost", "flight-plant", "flight")
HOVER_S = 0.5
"""Length of the hover the ``flight`` group flies (long enough for every sensor to update)."""


def _problem():
    """A one-piece-per-segment problem of the Fig. 2 (a) hop and a decision vector for it."""
    import numpy as np

    from morphquad.model.presets import get_preset
    from morphquad.planning.options import PlannerOptions
    from morphquad.planning.problem.setup import PlanSetup
    from morphquad.scenarios import load_scenario

    sc = load_scenario("paper-fig2-a")
    setup = PlanSetup.build(sc, get_preset("morphing"), sc.limits, PlannerOptions(two_stage=False))
    problem = setup.problem(1)  # the sampling levels
    return problem, np.zeros(problem.layout.size)


def _plan_serial() -> None:
    import numpy as np

    from morphquad.planning.kernels.assembly import _chain_back, _coefficients, _piece_arrays, assemble
    from morphquad.planning.kernels.bundles import PieceOutputs
    from morphquad.planning.kernels.maps import polygon_map
    from morphquad.planning.polynomial import PolyTrajectory
    from morphquad.planning.problem.check import path_summary
    from morphquad.planning.solve.lbfgs import minimize_lbfgs

    problem, x = _problem()
    b = problem.kernel_bundles()
    coeffs = np.zeros((problem.M, 2 * problem.s, problem.dim))
    durations, _, _, ab, _ = _coefficients(x, b.geometry, b.minco, coeffs)
    grad = np.empty(x.size)
    _chain_back(x, b.geometry, b.minco, coeffs, durations, ab, PieceOutputs(*_piece_arrays(coeffs)), grad)
    assemble(x, b.geometry, b.minco.tail_template)  # as TrajectoryProblem.trajectory calls it
    path_summary(PolyTrajectory(coeffs, durations))
    polygon_map(1.0 + 0.05 * np.arange(4) / 4, np.zeros((4, 3)))
    minimize_lbfgs(lambda z: (float(z @ z), 2.0 * z), np.ones(8))


def _plan_pieces() -> None:
    import numpy as np

    from morphquad.planning.kernels.bundles import PieceOutputs
    from morphquad.planning.kernels.fused import piece_costs

    problem, x = _problem()
    b = problem.kernel_bundles()
    m, n, dim = problem.M, 2 * problem.s, problem.dim
    coeffs = np.zeros((m, n, dim))
    coeffs[:, 0, 3] = 0.15  # a hovering arm (the values only need to keep the map defined)
    acc = PieceOutputs(
        np.zeros((m, n, dim)), np.empty(m), np.zeros(m), np.zeros(m, dtype=np.int64), np.full(m, -1, dtype=np.int64)
    )
    piece_costs(np.int64(0), 1, coeffs, np.ones(m), b.quadrature, b.penalty, b.consts, b.guards, b.gates, acc)


def _plan_cost() -> None:
    from morphquad.errors import MorphquadError

    problem, x = _problem()
    try:
        problem.cost_and_gradient(x)
    except MorphquadError:  # only the compilation matters
        pass


def _flight_plant() -> None:
    import numpy as np

    from morphquad.constants import GRAVITY_MPS2
    from morphquad.model.allocation import allocate
    from morphquad.model.dynamics import PlantState
    from morphquad.model.presets import get_preset
    from morphquad.model.rotation import quat_to_euler_zyx
    from morphquad.sim.simulator import ActuatorCommand, Simulator

    vehicle = get_preset("morphing")
    start = PlantState.hover(vehicle)
    hold = ActuatorCommand(np.full(4, vehicle.hover_rotor_speed_radps), start.servo_angle_rad)
    Simulator(vehicle).run(lambda t, frame: hold, 0.01, start)
    allocate(vehicle, vehicle.mass_kg * GRAVITY_MPS2, np.zeros(3), vehicle.arm_length_max_m)
    quat_to_euler_zyx(np.array([[1.0, 0.0, 0.0, 0.0]]))


def _flight(sensors: str, controller: str) -> None:
    from morphquad.control import ControllerOptions
    from morphquad.flight.procedure import hover_plan
    from morphquad.flight.run import FlightOptions, fly_plan
    from morphquad.model.presets import get_preset
    from morphquad.scenarios import load_scenario

    plan = hover_plan(load_scenario("paper-fig2-a"), get_preset("morphing"), HOVER_S)
    opts = FlightOptions(controller=ControllerOptions(kind=controller), sensors=sensors)
    fly_plan(plan, opts)


def compile_group(name: str, *, sensors: str = "mocap", controller: str = "improved") -> None:
    """Compile (or load from the cache) the kernels of group ``name`` (module docstring) in this
    process."""
    if name == "flight":
        _flight(sensors, controller)
        return
    groups = {"plan-serial": _plan_serial, "plan-pieces": _plan_pieces, "plan-cost": _plan_cost}
    {**groups, "flight-plant": _flight_plant}[name]()


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class Ahead:
    """A child process compiling kernels into the cache (:func:`compile_ahead`)."""

    def __init__(self, child: subprocess.Popen | None, done: tempfile.TemporaryDirectory | None):
        self._child, self._done = child, done

    def reached(self, group: str) -> None:
        """Wait until the child has compiled ``group`` (or has ended)."""
        if self._child is None or self._done is None:
            return
        marker = Path(self._done.name) / group
        while self._child.poll() is None and not marker.exists():
            time.sleep(0.05)

    def wait(self) -> None:
        """Wait until the child has finished (its failure is logged: its kernels then compile on
        first use)."""
        if self._child is None:
            return
        code = self._child.wait()
        if code != 0 and self._done is not None:
            err = (Path(self._done.name) / "stderr").read_text(errors="replace")
            log.info("the kernel precompile process failed (%s): %s", code, err.strip()[-500:])
        self._child = None

    def close(self) -> None:
        """End the child if it still runs, and remove its markers."""
        if self._child is not None and self._child.poll() is None:
            self._child.kill()
            self._child.wait()
        self._child = None
        if self._done is not None:
            self._done.cleanup()
            self._done = None


@contextlib.contextmanager
def compile_ahead(
    cold: bool,
    *,
    flight: bool,
    sensors: str = "mocap",
    controller: str = "improved",
    on_progress: Callable[[str], Any] | None = None,
) -> Iterator[Ahead]:
    """On a ``cold`` cache, compile a plan's kernels (and a flight's, with ``flight``) on two cores
    before the command uses them (module docstring): this process compiles ``flight-plant`` (with
    ``flight``) and ``plan-serial`` while a child process compiles ``plan-pieces`` and then
    ``flight``; once the pieces are in the cache this process compiles ``plan-cost``, and the block
    runs.  Call the yielded :meth:`Ahead.wait` before the first flight (a calibration hover or the
    lap; the plan needs only the planner's kernels); leaving the block ends the child.  Warm, or
    with one core, it does nothing (the kernels load or compile on first use)."""
    if not cold or cores() < 2:
        yield Ahead(None, None)
        return
    done = tempfile.TemporaryDirectory(prefix="morphquad-precompile-")
    groups = ["plan-pieces", *(["flight"] if flight else [])]
    cmd = [sys.executable, "-m", "morphquad.precompile", "--done", done.name, "--sensors", sensors]
    cmd += ["--controller", controller, *groups]
    with open(Path(done.name) / "stderr", "w") as err:  # a file: a pipe's buffer could fill and block the child
        child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
    ahead = Ahead(child, done)
    try:
        if on_progress is not None:
            on_progress("compiling the kernels on two cores")
        if flight:
            compile_group("flight-plant")
        compile_group("plan-serial", sensors=sensors, controller=controller)
        ahead.reached("plan-pieces")
        compile_group("plan-cost", sensors=sensors, controller=controller)
        yield ahead
    finally:
        ahead.close()


def main(argv: Sequence[str] | None = None) -> None:
    """The child process's entry: compile the groups named on the command line, in turn."""
    ap = argparse.ArgumentParser(prog="python -m morphquad.precompile", description=__doc__.splitlines()[0])
    ap.add_argument("groups", nargs="+", choices=GROUPS)
    ap.add_argument("--sensors", default="mocap")
    ap.add_argument("--controller", default="improved")
    ap.add_argument("--done", type=Path, default=None, help="a folder: an empty file GROUP is made after each group")
    args = ap.parse_args(argv)
    for name in args.groups:
        compile_group(name, sensors=args.sensors, controller=args.controller)
        if args.done is not None:
            (args.done / name).touch()


if __name__ == "__main__":
    main()
