"""The simulated vehicle on a UDP link, against the wall clock: what ``--sim-vehicle`` runs.

:func:`serve_vehicle` steps a :class:`~morphquad.link.vehicle.SimVehicle` in real time (one plant
step per ``dt_s`` of wall time, catching up after a late wake-up), sends what it produces over
UDP (the packets of one step in one datagram, through the downlink's :class:`FaultyChannel`),
and feeds every packet it receives (through the uplink's channel) to the vehicle.  It ends when
the lap has lasted ``lap_s``, at ``timeout_s`` of wall time, or when ``should_stop()`` says so,
and returns an :class:`EndpointReport` with the true flight.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from morphquad.link.address import LinkAddress
from morphquad.link.messages import ActuatorScaling, GateUpdate, MavlinkCodec
from morphquad.link.pauses import no_collector_pauses
from morphquad.link.transport import FaultyChannel, LinkFaults, UdpTransport
from morphquad.link.vehicle import SimVehicle
from morphquad.sim.log import SimLog


@dataclass(frozen=True, kw_only=True)
class EndpointOptions:
    """How the endpoint runs (documented defaults).

    Parameters
    ----------
    downlink, uplink : LinkFaults
        Faults of what the vehicle sends and of what it receives (default none).
    lap_s : float or None
        End this long after the lap started (None: only ``timeout_s`` or ``should_stop`` end it).
    timeout_s : float
        Wall-time limit of the whole run (default 120 s).
    pose_message : str
        ``odometry`` (default) or ``mocap``.
    gate_updates : tuple of (send_at_s, GateUpdate)
        Gate moves to announce, at lap times ``send_at_s`` (each sent three times, 20 ms apart,
        so that a lossy link still delivers it).
    seed : int
        Seed of the fault channels (default 0).
    """

    downlink: LinkFaults = field(default_factory=LinkFaults)
    uplink: LinkFaults = field(default_factory=LinkFaults)
    lap_s: float | None = None
    timeout_s: float = 120.0
    pose_message: str = "odometry"
    gate_updates: tuple = ()
    seed: int = 0


@dataclass(frozen=True)
class EndpointReport:
    """What the simulated vehicle saw.

    Attributes
    ----------
    log : SimLog                      the true flight from the lap start (the hold before it if none)
    lap_start_s, failsafe_s : float or None   vehicle clock
    events : tuple of (time_s, text)  mode changes and failsafes
    sent, received : int              datagrams
    submitted : int                   packets the vehicle produced
    dropped, reordered, silenced : int   packets the downlink's faults took
    late_steps : int                  plant steps run more than 5 ms behind the wall clock
    setpoints : int                   actuator setpoints received
    """

    log: SimLog
    lap_start_s: float | None
    failsafe_s: float | None
    events: tuple
    sent: int
    received: int
    submitted: int
    dropped: int
    reordered: int
    silenced: int
    late_steps: int
    setpoints: int


def serve_vehicle(
    vehicle: SimVehicle,
    address: LinkAddress,
    options: EndpointOptions | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> EndpointReport:
    """Run ``vehicle`` on the link at ``address`` in real time (module docstring)."""
    o = options or EndpointOptions()
    codec = MavlinkCodec(ActuatorScaling.for_vehicle(vehicle.plant), vehicle_side=True, pose_message=o.pose_message)
    transport = UdpTransport(address, binds=not address.companion_binds)
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(o.seed).spawn(2)]
    down, up = FaultyChannel(o.downlink, rngs[0]), FaultyChannel(o.uplink, rngs[1])
    gates = sorted(((t + 0.02 * r, g) for t, g in o.gate_updates for r in range(3)), key=lambda item: item[0])
    dt = vehicle.dt
    late = 0
    down.origin_s = up.origin_s = float("inf")  # no silence before the lap
    with no_collector_pauses():
        wall0 = time.perf_counter()
        try:
            while True:
                now = time.perf_counter() - wall0
                if now > o.timeout_s or (should_stop is not None and should_stop()):
                    break
                if (
                    vehicle.lap_start_s is not None
                    and o.lap_s is not None
                    and vehicle.time_s >= vehicle.lap_start_s + o.lap_s
                ):
                    break
                for data in transport.receive(0.0):
                    up.submit(now, data)
                for data in up.due(now):
                    for ev in codec.decode(data):
                        for reply in vehicle.handle(ev):
                            down.submit(now, codec.encode(reply))
                while vehicle.time_s <= now:  # catch up with the wall clock
                    if now - vehicle.time_s > 0.005:
                        late += 1
                    for ev, is_pose in vehicle.step():
                        down.submit(vehicle.time_s, codec.encode(ev), is_pose=is_pose)
                    if vehicle.lap_start_s is not None and down.origin_s == float("inf"):
                        down.origin_s = up.origin_s = vehicle.lap_start_s
                    lap = None if vehicle.lap_start_s is None else vehicle.time_s - vehicle.lap_start_s
                    while gates and lap is not None and lap >= gates[0][0]:
                        g = gates.pop(0)[1]
                        down.submit(vehicle.time_s, codec.encode(GateUpdate(vehicle.time_s, g.gate_index, g.center_m)))
                packets = down.due(vehicle.time_s)
                if packets:
                    transport.send(b"".join(packets))
                pause = vehicle.time_s - (time.perf_counter() - wall0)
                if pause > 0:
                    time.sleep(min(pause, dt))
        finally:
            transport.close()
    rec = vehicle.record
    return EndpointReport(
        vehicle.log(),
        vehicle.lap_start_s,
        vehicle.failsafe_s,
        tuple(rec.events),
        transport.sent,
        transport.received,
        down.submitted,
        down.dropped,
        down.reordered,
        down.silenced,
        late,
        vehicle.setpoints_received,
    )
