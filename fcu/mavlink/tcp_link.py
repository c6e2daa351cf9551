"""A MAVLink 2 stream over one TCP connection that this end opens, as PX4's simulator_mavlink
connects to its simulator (which listens, on 4560 by default). Never raises on what arrives.

TCP is a byte stream: one parser keeps its buffer across reads (a frame may arrive in pieces);
whatever does not decode into a message (garbage, bad CRC, an unknown id, a decoder exception)
is counted in ``stats`` and dropped, as fcu.mavlink.link.UdpLink does for datagrams. The
connection is retried every ``retry`` seconds while there is none (``poll``); a peer that
closes, resets or stops reading for ``send_timeout`` seconds is dropped (counted) and
reconnected to. PX4's simulator link is not signed, nor is this one.
"""

from __future__ import annotations

import select
import socket
import time

from pymavlink.dialects.v20 import common as mavlink

from fcu.mavlink.link import Addr, LinkStats

RECV_CHUNK = 65536


class TcpClientLink:
    """The client end of one TCP MAVLink connection to ``remote``; ``sysid``/``compid`` are this
    end's identity."""

    def __init__(self, remote: Addr, sysid: int = 1, compid: int = 1, retry: float = 0.1,
                 connect_timeout: float = 0.5, send_timeout: float = 1.0) -> None:
        self.remote = remote
        self.sysid, self.compid = sysid, compid
        self.retry = retry
        self.connect_timeout = connect_timeout
        self.send_timeout = send_timeout
        self.sock: socket.socket | None = None
        self.stats = LinkStats()
        self.connections = 0  # connections made
        self.disconnects = 0  # connections lost (closed, reset, stalled)
        self.last_error = ""
        self._next_try = 0.0
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._rx = self._parser()

    def _parser(self) -> mavlink.MAVLink:
        rx = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        rx.robust_parsing = True
        return rx

    @property
    def connected(self) -> bool:
        return self.sock is not None

    def fileno(self) -> int:
        """The socket's descriptor, or -1 while there is no connection."""
        return self.sock.fileno() if self.sock is not None else -1

    def poll(self, now: float) -> bool:
        """Connect if there is no connection and a retry is due; True on a new connection."""
        if self.sock is not None or now < self._next_try:
            return False
        self._next_try = now + self.retry
        try:
            sock = socket.create_connection(self.remote, timeout=self.connect_timeout)
        except OSError as e:
            self.last_error = e.strerror or str(e)
            return False
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # as PX4 sets it
        sock.setblocking(False)
        self.sock = sock
        self._rx = self._parser()  # nothing of an old connection's stream carries over
        self.connections += 1
        return True

    def drop(self, reason: str) -> None:
        """Close the connection (``reason`` kept in ``last_error``); the next poll reconnects."""
        if self.sock is not None:
            try:
                self.sock.close()
            except OSError:
                pass
            self.sock = None
            self.disconnects += 1
            self.last_error = reason

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    # -- sending --------------------------------------------------------------------------
    def pack(self, msg: mavlink.MAVLink_message) -> bytes:
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def send_bytes(self, data: bytes) -> bool:
        """Send ``data`` whole, waiting at most ``send_timeout`` [s] for a peer that is slow to
        read; False (and the connection dropped) if it cannot be sent."""
        sock = self.sock
        if sock is None:
            return False
        view = memoryview(data)
        deadline = None
        try:
            while view:
                try:
                    view = view[sock.send(view):]
                except BlockingIOError:
                    now = time.monotonic()
                    deadline = deadline or now + self.send_timeout
                    if now >= deadline:
                        raise TimeoutError("the simulator stopped reading") from None
                    select.select([], [sock], [], deadline - now)
        except OSError as e:  # closed, reset, or a peer that stopped reading
            self.stats.tx_errors += 1
            self.drop(f"send: {e.strerror or e}")
            return False
        self.stats.tx_messages += 1
        return True

    def send(self, msg: mavlink.MAVLink_message) -> bool:
        return self.send_bytes(self.pack(msg))

    # -- receiving ------------------------------------------------------------------------
    def recv(self) -> list[mavlink.MAVLink_message]:
        """Every message the waiting bytes complete (never blocks); garbage is counted."""
        if self.sock is None:
            return []
        out: list[mavlink.MAVLink_message] = []
        while self.sock is not None:
            try:
                data = self.sock.recv(RECV_CHUNK, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as e:
                self.drop(f"recv: {e.strerror or type(e).__name__}")
                break
            if not data:
                self.drop("closed by the simulator")
                break
            self.stats.rx_datagrams += 1
            out += self._decode(data)
        return out

    def _decode(self, data: bytes) -> list[mavlink.MAVLink_message]:
        try:
            msgs = self._rx.parse_buffer(data) or []
        except Exception as e:  # noqa: BLE001 - whatever the wire brings, the link survives
            self.stats.drop(type(e).__name__)
            self._rx = self._parser()
            return []
        out = []
        for m in msgs:
            if (isinstance(m, mavlink.MAVLink_bad_data) or m.get_msgId() < 0
                    or m.get_type().startswith(("BAD_DATA", "UNKNOWN"))):
                self.stats.drop(getattr(m, "reason", "bad data"))
            else:
                out.append(m)
        self.stats.rx_messages += len(out)
        return out
