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
"""

from morphquad import _numba_cache

_numba_cache.configure()  # before any kernel module is imported

from morphquad.constants import GRAVITY_MPS2  # noqa: E402
from morphquad.errors import (  # noqa: E402
    FlatnessSingularityError,
    MorphquadError,
    VehicleParamsError,
)
from morphquad.model.params import VehicleParams  # noqa: E402
from morphquad.model.presets import get_preset, preset_names  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "GRAVITY_MPS2",
    "FlatnessSingularityError",
    "MorphquadError",
    "VehicleParams",
    "VehicleParamsError",
    "get_preset",
    "preset_names",
    "__version__",
]
