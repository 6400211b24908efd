"""Control: augmented incremental MPC (eqs. 5-6), DAQP backend, outer/inner/arm loops, dual-loop controller."""

from morphquad.control.dual_loop import ControllerOptions, ControllerTrace, DualLoopController
from morphquad.control.mpc import AugmentedMpc, MpcSpec, MpcStep
from morphquad.control.reference import TrackingReference

__all__ = ["AugmentedMpc", "ControllerOptions", "ControllerTrace", "DualLoopController", "MpcSpec", "MpcStep",
           "TrackingReference"]
