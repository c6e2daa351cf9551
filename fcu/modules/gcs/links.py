"""The firmware's ground-station links: the UDP ports ground stations talk to, their peers,
telemetry schedules, STATUSTEXT broadcast and the shedding of floods.

Each link is one ``GcsLink``, numbered as PX4 SITL numbers them for instance i (``mavlink start
-u LOCAL -o REMOTE``): the ground-station link binds 18570 + i and sends to 14550 (where
QGroundControl listens), the API/offboard link binds 14580 + i and sends to 14540 + i (where
MAVSDK listens). A link sends HEARTBEAT and telemetry to its remote port from boot, and answers
whoever talks to its local port (a UdpLink, signing optional), with its own StreamSchedule.
A peer that says nothing for PEER_TIMEOUT_S stops getting telemetry (the remote never does); a
new peer is greeted with a HEARTBEAT before it is answered. ``receive`` decodes at most
GCS_BATCH datagrams per link per poll, and sheds those past the deadline it is given (the
real-time tick), so a flood cannot stall the control loop.
``on_heard`` is told when a ground station spoke, for the ground-station link failsafe (with
signing, only a signed message proves the link).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from fcu.contracts import Severity
from fcu.mavlink.link import Addr, UdpLink
from fcu.mavlink.text import statustext_messages
from fcu.modules.gcs.streams import StreamSchedule

M = mavlink
PEER_TIMEOUT_S = 10.0  # a ground station that says nothing for this long stops getting telemetry
GCS_BATCH = 64  # datagrams read from one ground-station link per poll (a flood is shed)
STREAM_BUDGET = 20_000.0  # telemetry datagrams per second one link sends at most
STREAM_BURST = 2_000.0  # ... and at once


@dataclass(frozen=True)
class Endpoint:
    """One ground-station link's ports: ``local`` is bound (clients talk to it), ``remote``
    is where the vehicle sends unasked (a client listens there; None: nowhere)."""

    name: str  # "gcs" or "api"
    local: Addr
    remote: Addr | None = None

    def describe(self) -> str:
        there = f" -> {self.remote[0]}:{self.remote[1]}" if self.remote else ""
        return f"{self.name} {self.local[0]}:{self.local[1]}{there}"


def px4_endpoints(instance: int = 0, bind: str = "127.0.0.1",
                  remote_host: str = "127.0.0.1") -> tuple[Endpoint, Endpoint]:
    """The ground-station and API links of PX4 SITL instance ``instance``."""
    return (Endpoint("gcs", (bind, 18570 + instance), (remote_host, 14550)),
            Endpoint("api", (bind, 14580 + instance), (remote_host, 14540 + instance)))


@dataclass
class GcsLink:
    """One ground-station port: its UDP link, its telemetry schedule, and the budget that
    bounds its telemetry (a token bucket of STREAM_BUDGET datagrams/s): however many peers
    talk and whatever intervals they ask for, streams never exceed it (answers to requests
    and STATUSTEXT are not budgeted)."""

    link: UdpLink
    name: str = "gcs"
    sched: StreamSchedule = field(default_factory=StreamSchedule)
    tokens: float = STREAM_BURST
    refilled: float = 0.0  # [s monotonic]
    throttled: int = 0  # stream messages not sent for the budget

    def send(self, msg: M.MAVLink_message, addr: Addr) -> bool:
        return self.link.send(msg, addr)

    def stream(self, msg: M.MAVLink_message, now: float) -> None:
        """Send one telemetry message to every target, within the budget."""
        n = len(self.link.targets())
        self.tokens = min(STREAM_BURST, self.tokens + (now - self.refilled) * STREAM_BUDGET)
        self.refilled = now
        if self.tokens < n:
            self.throttled += 1
            return
        self.tokens -= n
        self.link.send_to_peers(msg)


def _bound(e: Endpoint, sysid: int, signing_key: bytes | None) -> UdpLink:
    """The endpoint's UdpLink; OSError naming the link and its port if it cannot bind."""
    try:
        return UdpLink(bind=e.local, remote=e.remote, sysid=sysid, compid=1,
                       signing_key=signing_key)
    except OSError as err:
        raise OSError(err.errno, f"cannot bind the {e.name} link to {e.local[0]}:{e.local[1]}: "
                      f"{err.strerror or err}") from None


class GroundStations:
    """Every ground-station link of the firmware."""

    def __init__(self, endpoints: tuple[Endpoint, ...] | list[Endpoint], sysid: int,
                 signing_key: bytes | None = None,
                 greet: Callable[[UdpLink, Addr], None] | None = None,
                 on_heard: Callable[[float], None] | None = None) -> None:
        self.endpoints = tuple(endpoints)
        self.links: list[GcsLink] = []
        try:
            for e in endpoints:
                self.links.append(GcsLink(_bound(e, sysid, signing_key), e.name))
        except OSError:
            self.close()
            raise
        self.signing = signing_key is not None
        self.greet = greet  # what a new peer gets first (a HEARTBEAT, pending notices)
        self.on_heard = on_heard  # called with the time a ground station proved the link
        self._addr_link: dict[Addr, GcsLink] = {}
        self._text_id = 0

    # -- sending --------------------------------------------------------------------------
    def send_to(self, msg: M.MAVLink_message, addr: Addr) -> None:
        """Send to ``addr`` on the link it talked to us on."""
        g = self._addr_link.get(addr)
        if g is not None:
            g.link.send(msg, addr)

    def broadcast(self, msg: M.MAVLink_message) -> None:
        for g in self.links:
            g.link.send_to_peers(msg)

    def statustext(self, text: str, severity: int = Severity.WARNING) -> None:
        """Send a STATUSTEXT to every ground station (and echo it on stderr)."""
        print(f"fcu: {text}", file=sys.stderr)
        for msg in self.statustext_messages(text, severity):
            self.broadcast(msg)

    def statustext_messages(self, text: str, severity: int = Severity.WARNING
                            ) -> list[M.MAVLink_message]:
        """The STATUSTEXT chunks of ``text`` with the next chunk id."""
        self._text_id = self._text_id % 65535 + 1
        return statustext_messages(int(severity), text, self._text_id)

    def forget_silent_peers(self, now: float) -> None:
        for g in self.links:
            peers = g.link.peers
            for addr, seen in list(peers.items()):
                if now - seen > PEER_TIMEOUT_S:
                    del peers[addr]

    def reset_schedules(self) -> None:
        for g in self.links:
            g.sched.reset_clock()

    # -- receiving ------------------------------------------------------------------------
    def socks(self) -> list:
        return [g.link.sock for g in self.links]

    def receive(self, ready: list, now: float, deadline: float | None = None
                ) -> Iterator[tuple[M.MAVLink_message, GcsLink, Addr]]:
        """Every message that arrived on the ready links (sockets in ``ready``), decoded until
        ``deadline`` [s monotonic] and shed after it."""
        for g in self.links:
            link = g.link
            if link.sock not in ready:
                continue
            msgs = link.recv(now, GCS_BATCH, deadline)
            if msgs and self.on_heard is not None and (
                    not link.signing or any(m.get_signed() for m, _ in msgs)):
                self.on_heard(now)  # with signing, only a signed message proves the link
            while link.new_peers:  # greet a new ground station before answering it
                addr = link.new_peers.pop()
                if self.greet is not None:
                    self.greet(link, addr)
            while link.notices:  # the first refusal of each kind by signing on this link
                self.statustext(link.notices.pop(0))
            for msg, addr in msgs:
                self._addr_link[addr] = g
                yield msg, g, addr

    # -- accounting -----------------------------------------------------------------------
    def dropped(self) -> int:
        return sum(g.link.stats.rx_dropped for g in self.links)

    def received(self) -> int:
        return sum(g.link.stats.rx_datagrams for g in self.links)

    def signing_summary(self) -> str:
        st = [g.link.stats for g in self.links]
        return (f"signing refused: unsigned {sum(x.rejected_unsigned for x in st)}, "
                f"bad signature {sum(x.rejected_bad_signature for x in st)}, replay "
                f"{sum(x.rejected_replay for x in st)}")

    def close(self) -> None:
        for g in self.links:
            g.link.close()
