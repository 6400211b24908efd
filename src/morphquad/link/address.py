"""``--link`` addresses: ``udp:HOST:PORT`` (listen there) and ``udpout:HOST:PORT`` (send there).

``udp:HOST:PORT`` is what PX4 SITL's offboard port (14540) and MAVSDK's ``udp://:14540`` mean:
the companion (our controller) binds ``HOST:PORT`` and answers whoever sends to it first;
the vehicle (PX4, or ``--sim-vehicle``) sends there.  ``udpout:HOST:PORT``: the vehicle
listens at ``HOST:PORT`` and the companion sends first (a telemetry radio or a vehicle at a
fixed address).
"""

from __future__ import annotations

import ipaddress
import re
from dataclasses import dataclass

from morphquad.errors import OptionsError

SCHEMES = ("udp", "udpout")
_HOSTNAME = re.compile(
    r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$"
)


@dataclass(frozen=True)
class LinkAddress:
    """A parsed ``--link`` string.

    Attributes
    ----------
    scheme : str      ``udp`` (the companion listens) or ``udpout`` (the companion sends first)
    host : str        IPv4 address or host name
    port : int        1..65535
    """

    scheme: str
    host: str
    port: int

    @property
    def companion_binds(self) -> bool:
        """True when the companion (controller) side binds the address (``udp:``)."""
        return self.scheme == "udp"

    def __str__(self) -> str:
        return f"{self.scheme}:{self.host}:{self.port}"


def parse_link(text: str) -> LinkAddress:
    """Parse ``udp:HOST:PORT`` or ``udpout:HOST:PORT``.

    Raises
    ------
    OptionsError
        Naming the string and what was expected (the CLI exits 2).
    """
    raw = text
    want = "expected udp:HOST:PORT or udpout:HOST:PORT (e.g. udp:127.0.0.1:14540)"
    if not isinstance(text, str) or text.count(":") != 2:
        raise OptionsError(f"--link {raw!r}: {want}")
    scheme, host, port_text = (p.strip() for p in text.split(":"))
    if scheme not in SCHEMES:
        raise OptionsError(f"--link {raw!r}: unknown scheme {scheme!r}; {want}")
    if not host:
        raise OptionsError(f"--link {raw!r}: no host; {want}")
    try:
        ipaddress.IPv4Address(host)
    except ValueError:
        if not _HOSTNAME.match(host) or host.replace(".", "").isdigit():
            raise OptionsError(f"--link {raw!r}: {host!r} is not an IPv4 address or host name") from None
    if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise OptionsError(f"--link {raw!r}: port {port_text!r} must be an integer in 1..65535")
    return LinkAddress(scheme, host, int(port_text))
