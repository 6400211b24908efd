"""Datagram transport of the link: a UDP socket, and the faults a real link has, injected on purpose.

:class:`UdpTransport` sends and receives MAVLink datagrams (each holding one or more packets).
:class:`FaultyChannel` sits in front of a sender and drops, delays, reorders or silences
packets (:class:`LinkFaults`), seeded by an ``np.random.Generator``, so the same faults can be
replayed.  Both are used by the simulated vehicle's end of the link (:mod:`morphquad.link.vehicle`),
which is where a flight's faults are injected.
"""

from __future__ import annotations

import heapq
import math
import select
import socket
from dataclasses import dataclass

import numpy as np

from morphquad.errors import OptionsError
from morphquad.link.address import LinkAddress

MAX_DATAGRAM = 65507


@dataclass(frozen=True, kw_only=True)
class LinkFaults:
    """Faults of one direction of the link (documented defaults: none).

    Parameters
    ----------
    drop_fraction : float
        Each packet is lost with this probability (0..1).
    reorder_fraction : float
        Each packet is held back with this probability and sent after the next one (0..1).
    delay_s : float
        Every packet arrives this much later (s, >= 0).
    jitter_s : float
        Plus a uniform random delay in ``[0, jitter_s]`` (s; packets may overtake each other).
    silent_after_s : float or None
        From this time after the channel's origin (:attr:`FaultyChannel.origin_s`: the lap start
        at the simulated vehicle), nothing is sent at all.
    pose_silent_after_s : float or None
        From this time after the origin, pose packets (ODOMETRY / ATT_POS_MOCAP) are not sent;
        the rest is.
    """

    drop_fraction: float = 0.0
    reorder_fraction: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    silent_after_s: float | None = None
    pose_silent_after_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("drop_fraction", "reorder_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise OptionsError(f"link faults: {name} must be in [0, 1], got {v!r}")
        for name in ("delay_s", "jitter_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v <= 10.0):
                raise OptionsError(f"link faults: {name} must be in [0, 10] s, got {v!r}")
        for name in ("silent_after_s", "pose_silent_after_s"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise OptionsError(f"link faults: {name} must be None or finite and >= 0, got {v!r}")

    @property
    def none(self) -> bool:
        """True when the channel passes every packet through unchanged."""
        return self == LinkFaults()


class FaultyChannel:
    """Apply :class:`LinkFaults` to a stream of packets.

    :meth:`submit` takes a packet at the sender's time ``now_s``; :meth:`due` returns the
    packets to put on the wire at ``now_s`` (in order).  With no faults every packet is due at
    once, in order.  The silences count from :attr:`origin_s` (default 0; set it when the lap
    starts, e.g.).
    """

    def __init__(self, faults: LinkFaults, rng: np.random.Generator):
        self.faults = faults
        self.rng = rng
        self._heap: list[tuple[float, int, bytes]] = []
        self._seq = 0
        self._held: bytes | None = None
        self.submitted = 0
        self.dropped = 0
        self.reordered = 0
        self.silenced = 0
        self.origin_s = 0.0

    def submit(self, now_s: float, packet: bytes, *, is_pose: bool = False) -> None:
        f = self.faults
        self.submitted += 1
        since = now_s - self.origin_s
        if (f.silent_after_s is not None and since >= f.silent_after_s) or (
            is_pose and f.pose_silent_after_s is not None and since >= f.pose_silent_after_s
        ):
            self.silenced += 1
            return
        if f.drop_fraction > 0.0 and self.rng.random() < f.drop_fraction:
            self.dropped += 1
            return
        release = now_s + f.delay_s + (self.rng.random() * f.jitter_s if f.jitter_s > 0.0 else 0.0)
        if f.reorder_fraction > 0.0:
            if self._held is not None:
                self._push(release, packet)
                self._push(release, self._held)  # the held one goes after the one that overtook it
                self._held = None
                return
            if self.rng.random() < f.reorder_fraction:
                self._held = packet
                self.reordered += 1
                return
        self._push(release, packet)

    def _push(self, release: float, packet: bytes) -> None:
        heapq.heappush(self._heap, (release, self._seq, packet))
        self._seq += 1

    def due(self, now_s: float) -> list[bytes]:
        out = []
        h = self._heap
        while h and h[0][0] <= now_s:
            out.append(heapq.heappop(h)[2])
        return out


class UdpTransport:
    """One end of a UDP link (loopback or a real network).

    Parameters
    ----------
    address : LinkAddress
    binds : bool
        True: bind ``address`` and answer the first peer that sends (its address is learned);
        False: bind an ephemeral port and send to ``address``.
    """

    def __init__(self, address: LinkAddress, *, binds: bool):
        self.address = address
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            if binds:
                self.sock.bind((address.host, address.port))
                self.peer: tuple[str, int] | None = None
            else:
                self.sock.bind(("0.0.0.0" if address.host not in ("127.0.0.1", "localhost") else address.host, 0))
                self.peer = (socket.gethostbyname(address.host), address.port)
        except OSError as exc:
            self.sock.close()
            raise OptionsError(f"--link {address}: cannot use the address: {exc.strerror or exc}") from None
        self.sock.setblocking(False)
        self.sent = 0
        self.received = 0

    def send(self, datagram: bytes) -> bool:
        """Send one datagram to the peer; False when there is no peer yet or the send failed."""
        if self.peer is None or not datagram:
            return False
        try:
            self.sock.sendto(datagram, self.peer)
        except OSError:  # no one listening (ECONNREFUSED on loopback), a full buffer: the link drops it
            return False
        self.sent += 1
        return True

    def receive(self, timeout_s: float = 0.0) -> list[bytes]:
        """Every datagram waiting, after waiting at most ``timeout_s`` for the first."""
        out: list[bytes] = []
        if timeout_s > 0.0:
            ready, _, _ = select.select([self.sock], [], [], timeout_s)
            if not ready:
                return out
        for _ in range(100_000):  # bounded: a socket that keeps failing cannot spin forever
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # an ICMP port-unreachable is reported once on the next call: skip it
                continue
            if self.peer is None:
                self.peer = addr
            out.append(data)
        self.received += len(out)
        return out

    def close(self) -> None:
        self.sock.close()
