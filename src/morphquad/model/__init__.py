"""Vehicle model: parameters and presets, arm mechanism and identification, allocation, dynamics."""

from morphquad.model.allocation import AllocationResult, allocate, allocation_matrix
from morphquad.model.arm import ArmDynamics, ArmGeometry
from morphquad.model.identification import ArmFit, identify_arm_dynamics, identify_arm_dynamics_csv
from morphquad.model.params import ArmMechanism, VehicleParams
from morphquad.model.presets import get_preset, preset_names
from morphquad.model.vehicle_file import load_vehicle, vehicle_from_mapping

__all__ = [
    "AllocationResult", "ArmDynamics", "ArmFit", "ArmGeometry", "ArmMechanism", "VehicleParams",
    "allocate", "allocation_matrix", "get_preset", "identify_arm_dynamics", "identify_arm_dynamics_csv",
    "load_vehicle", "preset_names", "vehicle_from_mapping",
]
