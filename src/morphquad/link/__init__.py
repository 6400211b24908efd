"""The MAVLink link between the flight software and a vehicle (PX4's offboard protocol).

* :mod:`~morphquad.link.frames`: NED / FRD on the wire <-> world z-up / body FLU (the only place);
* :mod:`~morphquad.link.messages`: typed events and their MAVLink 2 encoding (``pymavlink``);
* :mod:`~morphquad.link.address`: ``--link udp:HOST:PORT`` strings;
* :mod:`~morphquad.link.transport`: UDP datagrams and injectable faults;
* :mod:`~morphquad.link.vehicle`: the simulated vehicle (plant + sensors + offboard front end).

Importing this package loads none of them (``pymavlink`` loads with ``messages``).
"""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "LinkAddress": "morphquad.link.address",
        "parse_link": "morphquad.link.address",
        "LinkFaults": "morphquad.link.transport",
        "MavlinkCodec": "morphquad.link.messages",
        "SimVehicle": "morphquad.link.vehicle",
        "SimVehicleOptions": "morphquad.link.vehicle",
    },
)
