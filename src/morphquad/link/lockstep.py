"""The simulated vehicle and the companion in lock-step: the same packets, no wall clock.

:class:`LockstepLink` stands where the UDP transport stands in a real-time flight (it has its
``send`` / ``receive`` / ``close`` and a ``clock``), but owns the :class:`SimVehicle`: waiting
for packets steps the vehicle, so simulated time passes only while the companion waits, and
its computation takes none.  Each wait first integrates the step whose sensors were last
delivered (with whatever setpoint the companion sent in reply, as the in-process
:class:`~morphquad.sim.simulator.Simulator` does), then delivers the next step's packets.
Every packet is encoded and decoded as MAVLink and goes through the same fault channels as on
the real link, so a flight over it is repeatable: that is how faults are tested.
"""

from __future__ import annotations

import numpy as np

from morphquad.link.endpoint import EndpointOptions, EndpointReport
from morphquad.link.messages import ActuatorScaling, GateUpdate, MavlinkCodec
from morphquad.link.transport import FaultyChannel
from morphquad.link.vehicle import SimVehicle


class LockstepLink:
    """The vehicle behind an in-memory link (module docstring).

    Parameters
    ----------
    vehicle : SimVehicle
    options : EndpointOptions, optional
        Faults, pose message, gate updates (``lap_s`` and ``timeout_s`` are not used here).
    """

    def __init__(self, vehicle: SimVehicle, options: EndpointOptions | None = None):
        self.vehicle = vehicle
        self.options = o = options or EndpointOptions()
        self.codec = MavlinkCodec(
            ActuatorScaling.for_vehicle(vehicle.plant), vehicle_side=True, pose_message=o.pose_message
        )
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(o.seed).spawn(2)]
        self.down, self.up = FaultyChannel(o.downlink, rngs[0]), FaultyChannel(o.uplink, rngs[1])
        self.down.origin_s = self.up.origin_s = float("inf")
        self._gates = sorted(((t + 0.02 * r, g) for t, g in o.gate_updates for r in range(3)), key=lambda i: i[0])
        self._sensed = False
        self.sent = self.received = 0

    def clock(self) -> float:
        """Simulated time (the vehicle's clock), s."""
        return self.vehicle.time_s

    def send(self, datagram: bytes) -> bool:
        self.received += 1
        self.up.submit(self.vehicle.time_s, datagram)
        self._deliver_up()
        return True

    def _deliver_up(self) -> None:
        v = self.vehicle
        for data in self.up.due(v.time_s):
            for ev in self.codec.decode(data):
                for reply in v.handle(ev):
                    self.down.submit(v.time_s, self.codec.encode(reply))

    def receive(self, timeout_s: float = 0.0) -> list[bytes]:
        """Step the vehicle until a datagram is due or ``timeout_s`` of simulated time has passed."""
        v = self.vehicle
        end = v.time_s + max(timeout_s, 0.0)
        stepped = False
        while True:
            out = self.down.due(v.time_s)
            if out or timeout_s <= 0.0 or (stepped and v.time_s >= end - 1e-12):
                self.sent += len(out)
                return [b"".join(out)] if out else []
            if self._sensed:
                v.advance()
                self._sensed = False
            self._deliver_up()
            for ev, is_pose in v.sense():
                self.down.submit(v.time_s, self.codec.encode(ev), is_pose=is_pose)
            self._sensed = True
            stepped = True
            if v.lap_start_s is not None and self.down.origin_s == float("inf"):
                self.down.origin_s = self.up.origin_s = v.lap_start_s
            lap = None if v.lap_start_s is None else v.time_s - v.lap_start_s
            while self._gates and lap is not None and lap >= self._gates[0][0]:
                g = self._gates.pop(0)[1]
                self.down.submit(v.time_s, self.codec.encode(GateUpdate(v.time_s, g.gate_index, g.center_m)))

    def close(self) -> None:
        """Nothing to release (the interface of the UDP transport)."""

    def report(self) -> EndpointReport:
        v, rec = self.vehicle, self.vehicle.record
        return EndpointReport(
            v.log(),
            v.lap_start_s,
            v.failsafe_s,
            tuple(rec.events),
            self.sent,
            self.received,
            self.down.submitted,
            self.down.dropped,
            self.down.reordered,
            self.down.silenced,
            0,
            v.setpoints_received,
        )
