"""Figures and summary of an open-loop feed-forward flight (log vs flat reference)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morphquad.flatness.outputs import FlatOutputs
from morphquad.model.params import VehicleParams
from morphquad.model.presets import RPM_TO_RADPS
from morphquad.report.figures import new_figure, save_figure, styled
from morphquad.sim.log import SimLog


@dataclass(frozen=True)
class FeedForwardSummary:
    """Deviation of an open-loop replay from its flat reference.

    Attributes
    ----------
    duration_s : float
    position_max_error_m : float            over the whole flight
    position_max_error_1s_m : float         over the first second
    arm_length_max_error_m : float
    rotor_speed_min_radps, rotor_speed_max_radps : float   commanded extremes
    peak_speed_mps : float
    """

    duration_s: float
    position_max_error_m: float
    position_max_error_1s_m: float
    arm_length_max_error_m: float
    rotor_speed_min_radps: float
    rotor_speed_max_radps: float
    peak_speed_mps: float


def summarize_feedforward(log: SimLog, ref: FlatOutputs) -> FeedForwardSummary:
    """Compare ``log`` with ``ref`` sampled at the log's times."""
    err = np.linalg.norm(log.position_m - ref.position_m, axis=1)
    first = log.time_s <= 1.0 + 1e-9
    return FeedForwardSummary(
        duration_s=float(log.time_s[-1]),
        position_max_error_m=float(err.max()),
        position_max_error_1s_m=float(err[first].max()),
        arm_length_max_error_m=float(np.abs(log.arm_length_m - ref.arm_length_m).max()),
        rotor_speed_min_radps=float(log.rotor_speed_cmd_radps.min()),
        rotor_speed_max_radps=float(log.rotor_speed_cmd_radps.max()),
        peak_speed_mps=float(np.linalg.norm(ref.velocity_mps, axis=1).max()),
    )


@styled
def plot_feedforward(log: SimLog, ref: FlatOutputs, params: VehicleParams, path: str | Path) -> Path:
    """Four panels: top view, position error, arm length with bounds, rotor speeds with bounds."""
    fig, ax = new_figure(2, 2, width_in=10, height_in=7)
    t = log.time_s
    a = ax[0, 0]
    a.plot(ref.position_m[:, 0], ref.position_m[:, 1], "r-", lw=1.5, label="flat reference")
    a.plot(log.position_m[:, 0], log.position_m[:, 1], "k--", lw=1, label="simulated (open loop)")
    a.set_xlabel("x [m]"), a.set_ylabel("y [m]"), a.set_title("top view"), a.axis("equal"), a.legend()
    a = ax[0, 1]
    a.semilogy(t, np.maximum(np.linalg.norm(log.position_m - ref.position_m, axis=1), 1e-9), "k")
    a.set_xlabel("t [s]"), a.set_ylabel("|p - p_ref| [m]"), a.set_title("position error (no feedback)")
    a = ax[1, 0]
    a.plot(t, ref.arm_length_m, "r-", label="reference")
    a.plot(t, log.arm_length_m, "k--", label="simulated")
    for v in (params.arm_length_min_m, params.arm_length_max_m):
        a.axhline(v, color="gray", ls=":", lw=1)
    a2 = a.twinx()
    a2.plot(t, log.servo_angle_rad, color="tab:blue", lw=0.8, label="servo angle")
    a2.set_ylabel("servo angle [rad]", color="tab:blue")
    a.set_xlabel("t [s]"), a.set_ylabel("arm length [m]"), a.set_title("arm length"), a.legend(loc="lower left")
    a = ax[1, 1]
    rpm = log.rotor_speed_radps / RPM_TO_RADPS
    for j in range(4):
        a.plot(t, rpm[:, j], lw=0.8, label=f"rotor {j + 1}")
    for v in (params.rotor_speed_min_radps, params.rotor_speed_max_radps):
        a.axhline(v / RPM_TO_RADPS, color="gray", ls=":", lw=1)
    a.set_xlabel("t [s]"), a.set_ylabel("rotor speed [rpm]"), a.set_title("rotor speeds and limits"), a.legend(ncol=2)
    fig.suptitle(f"open-loop feed-forward flight, vehicle '{params.name}'")
    return save_figure(fig, path)
