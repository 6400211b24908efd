"""morphquad: time-optimal planning and dual-loop MPC for morphing quadrotors.

Conventions (used everywhere in the package)
--------------------------------------------
* SI units; names carry the unit (``arm_length_m``, ``rotor_speed_radps``).
* World frame ``W``: z up, gravity ``GRAVITY_MPS2`` along -z.  Body frame ``Q``:
  x forward, z along the thrust.
* Quaternions are unit, scalar first: ``[w, x, y, z]``, rotating body to world.
* Euler angles are ZYX (yaw-pitch-roll): ``R = Rz(psi) Ry(theta) Rx(phi)``.
* Rotors in "+" configuration: 1 on +x, 2 on +y, 3 on -x, 4 on -y (paper eq. 2).
* Arrays of samples are time-major: axis 0 is time / sample index.

Importing the package is cheap: the names below load their modules on first use, and no
numba kernel, matplotlib, scipy.signal, CasADi, RotorPy or Dask is imported until a plan or a
flight needs it.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from morphquad._version import __version__
from morphquad.constants import GRAVITY_MPS2
from morphquad.errors import (
    ExtraNotInstalledError,
    FlatnessSingularityError,
    FlightFailedError,
    InfeasibleProblemError,
    InputError,
    InputFileError,
    MorphquadError,
    OptionsError,
    OutputError,
    PlanningFailedError,
    SolveError,
    UnknownNameError,
    VehicleParamsError,
)

_LAZY = {
    "VehicleParams": "morphquad.model.params",
    "get_preset": "morphquad.model.presets",
    "preset_names": "morphquad.model.presets",
    "load_vehicle": "morphquad.model.vehicle_file",
    "load_scenario": "morphquad.scenarios.loading",
    "Planner": "morphquad.planning.solve.planner",
    "PlannerOptions": "morphquad.planning.options",
}

if TYPE_CHECKING:  # pragma: no cover
    from morphquad.model.params import VehicleParams
    from morphquad.model.presets import get_preset, preset_names
    from morphquad.model.vehicle_file import load_vehicle
    from morphquad.planning.options import PlannerOptions
    from morphquad.planning.solve.planner import Planner
    from morphquad.scenarios.loading import load_scenario


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'morphquad' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "GRAVITY_MPS2",
    "ExtraNotInstalledError",
    "FlatnessSingularityError",
    "FlightFailedError",
    "InfeasibleProblemError",
    "InputError",
    "InputFileError",
    "MorphquadError",
    "OptionsError",
    "OutputError",
    "Planner",
    "PlannerOptions",
    "PlanningFailedError",
    "SolveError",
    "UnknownNameError",
    "VehicleParams",
    "VehicleParamsError",
    "__version__",
    "get_preset",
    "load_scenario",
    "load_vehicle",
    "preset_names",
]
