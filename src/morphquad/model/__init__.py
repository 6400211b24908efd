"""Vehicle model: parameters and presets, arm mechanism and identification, allocation, dynamics."""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "AllocationResult": "morphquad.model.allocation",
        "ArmDynamics": "morphquad.model.arm",
        "ArmFit": "morphquad.model.identification",
        "ArmGeometry": "morphquad.model.arm",
        "ArmMechanism": "morphquad.model.params",
        "VehicleParams": "morphquad.model.params",
        "allocate": "morphquad.model.allocation",
        "allocation_matrix": "morphquad.model.allocation",
        "get_preset": "morphquad.model.presets",
        "identify_arm_dynamics": "morphquad.model.identification",
        "identify_arm_dynamics_csv": "morphquad.model.identification",
        "load_vehicle": "morphquad.model.vehicle_file",
        "preset_names": "morphquad.model.presets",
        "vehicle_from_mapping": "morphquad.model.vehicle_file",
    },
)
