"""The dual-loop controller for a vehicle whose own attitude and rate loops close the inner loop.

An autopilot in offboard attitude mode (PX4's SET_ATTITUDE_TARGET: attitude + collective thrust)
takes the place of the inner attitude MPC and the allocation of paper Fig. 1a: the companion keeps
the outer position MPC (Sec. II.C) and the arm-length MPC, and sends the attitude the inner loop
would have tracked.  :class:`AttitudeSetpointController` is :class:`DualLoopController` with that
step (:meth:`~AttitudeSetpointController.attitude_step`); its outer loop, reference, splice and
trace are the same.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.control.dual_loop import DualLoopController
from morphquad.estimation.estimator import StateEstimate
from morphquad.model.rotation import euler_zyx_to_quat


@dataclass(frozen=True)
class AttitudeCommand:
    """An attitude setpoint.

    Attributes
    ----------
    quaternion_wxyz : (4,)    desired attitude, body FLU -> world z-up
    body_rate_radps : (3,)    the reference's body rates there (feed-forward), body FLU
    thrust_n : float          collective thrust, N
    servo_angle_rad : float   arm servo command, rad
    """

    quaternion_wxyz: np.ndarray
    body_rate_radps: np.ndarray
    thrust_n: float
    servo_angle_rad: float


class AttitudeSetpointController(DualLoopController):
    """:class:`DualLoopController` stepped by :meth:`attitude_step` (same parameters)."""

    def attitude_step(self, time_s: float, estimate: StateEstimate, lead_s: float = 0.0) -> AttitudeCommand:
        """The outer loop (every ``ratio`` calls) and the arm loop on ``estimate``, then the
        attitude the inner loop would track (the plan's thrust axis with the outer loop's
        correction, yaw 0), the plan's body rates and the collective thrust (one motor time
        constant ahead, as the inner loop has it), read ``lead_s`` (s, >= 0) later on the reference
        so that a lagging attitude loop can be led; the servo command is for now.  Call it every
        inner-loop period (``dt_in``), instead of :meth:`step`."""
        lead = max(float(lead_s), 0.0)
        return self._period(time_s, estimate, lambda: self._target(time_s, estimate, lead))

    def _target(self, t: float, est: StateEstimate, lead_s: float) -> AttitudeCommand:
        r = self.ref
        k = r.index(self.clock.tau if self.settings.improved else t)
        j = min(k + int(round(lead_s / self.dt_in)), r.time_s.size - 1)
        if self.settings.preview:  # the plan's attitude and thrust with the outer loop's offsets
            att = r.attitude_rad[j] + self._att_offset
            thrust = float(r.thrust_n[min(j + self._lead, r.thrust_n.size - 1)]) + self._thrust_offset
        else:
            att, thrust = self._att_des, self._thrust
        q = np.asarray(euler_zyx_to_quat(float(att[0]), float(att[1]), 0.0), dtype=float)
        thrust = min(max(thrust, self._thrust_lo), self._thrust_hi)
        self._arm_step(k, est)
        nan3 = np.full(3, np.nan)  # the autopilot's rate loop makes the torque, and allocates
        tr = self.trace
        tr.inner_time_s.append(t)
        tr.reference_time_s.append(self.clock.tau if self.settings.improved else t)
        tr.torque_nm.append(nan3)
        tr.torque_bound_nm.append(nan3)
        tr.desired_attitude_rad.append(np.array([att[0], att[1], 0.0]))
        tr.servo_cmd_rad.append(self._servo)
        tr.saturated.append(False)
        return AttitudeCommand(q, r.body_rate_radps[j].copy(), thrust, self._servo)
