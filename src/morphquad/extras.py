"""Optional extras: whether one is installed, and a clear error when one is needed.

Only a *missing* module counts as "not installed"; an extra that is installed but broken (an
``ImportError`` other than a missing module, say a missing shared library) raises, so it can never
pass for an absent one and turn into a silent skip.
"""

from __future__ import annotations

import importlib

from morphquad.errors import ExtraNotInstalledError

EXTRAS = {
    "rotorpy": ("rotorpy.vehicles.multirotor", "RotorPy as an independent plant"),
    "reference": ("casadi", "CasADi + IPOPT for the lower bounds and the full-dynamics optimum"),
}


def available(extra: str) -> bool:
    """True when the extra's module imports; False when it is not installed.

    Raises
    ------
    ImportError
        The extra is installed but fails to import (broken install).
    """
    module = EXTRAS[extra][0]
    try:
        importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module.startswith(exc.name.split(".")[0]):
            return False
        raise
    return True


def require(extra: str) -> None:
    """Raise :class:`ExtraNotInstalledError` with the install command unless ``extra`` is installed."""
    if not available(extra):
        raise ExtraNotInstalledError(
            f"this needs the optional extra '{extra}' ({EXTRAS[extra][1]}): python -m pip install 'morphquad[{extra}]'"
        )
