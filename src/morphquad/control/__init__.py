"""Control: augmented incremental MPC (eqs. 5-6), DAQP backend, outer/inner/arm loops, dual-loop controller."""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "AugmentedMpc": "morphquad.control.mpc",
        "ControllerOptions": "morphquad.control.dual_loop",
        "ControllerTrace": "morphquad.control.dual_loop",
        "DualLoopController": "morphquad.control.dual_loop",
        "MpcSpec": "morphquad.control.mpc",
        "MpcStep": "morphquad.control.mpc",
        "TrackingReference": "morphquad.control.reference",
    },
)
