"""A MAVLink 2 endpoint on one UDP socket: encode, send, receive and decode, never raising on
what arrives over the wire.

Used by the firmware (plant link and ground-station links), the plant bridge and the ground
station. Each datagram is decoded on its own (UDP carries whole frames; a truncated frame must
not glue onto the next datagram), with pymavlink's robust parsing; anything that is not a valid
message (bad CRC, bad length, garbage, a message id unknown to the common dialect, a decoder
exception) is counted in ``stats`` and dropped.

MAVLink 2 signing (``signing_key``, see ``fcu.mavlink.signing``): everything sent is signed; a
received
message of a ``protected`` type (``fcu.mavlink.signing.PROTECTED``: parameter writes, commands
except the
read-only requests, mission writes, setpoints...) is refused unless its signature is valid and
its timestamp newer than the last of its stream: refused messages are dropped and counted
(``stats.rejected_unsigned``, ``rejected_bad_signature``, ``rejected_replay``, all also in
``rx_dropped``), and the first refusal of each kind on the link leaves a line in ``notices``
for the owner to report. Other messages are accepted signed or not. The signing state (stream
timestamps, this end's clock) lives on the parser object and survives the per-datagram reset.
"""

from __future__ import annotations

import errno
import socket
import struct
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from fcu.mavlink import signing as sig

Addr = tuple[str, int]

ALWAYS_DECODED = 4  # datagrams of one recv() decoded whatever its deadline (see recv)

# -- the MAVLink 2 frame, for the lean codec of the hot path (fcu.mavlink.plant_messages)
# ----------------------
# header: magic 0xFD, payload length, incompat flags, compat flags, seq, sysid, compid, msgid
# (24 bit, little endian); then the payload, then the CRC-16/MCRF4XX of everything after the
# magic followed by the message's CRC_EXTRA byte. The 25 signature bytes of a signed frame
# (incompat flag 0x01) are never produced nor accepted by the lean path.
_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_BYTE = [bytes((i,)) for i in range(256)]
_MCRF4XX = getattr(mavlink, "mcrf4xx", None)  # fastcrc's, when pymavlink found fastcrc


def frame_crc(body: bytes, crc_extra: int) -> int:
    """CRC-16/MCRF4XX of ``body`` (header without magic, then payload) and CRC_EXTRA."""
    if _MCRF4XX is not None:
        return _MCRF4XX(_BYTE[crc_extra], _MCRF4XX(body, 0xFFFF))
    crc = mavlink.x25crc(body)
    crc.accumulate(_BYTE[crc_extra])
    return crc.crc


@dataclass
class LinkStats:
    """Counters of one link."""

    rx_datagrams: int = 0
    rx_messages: int = 0
    rx_dropped: int = 0  # bytes/frames that did not decode into a message
    tx_messages: int = 0
    tx_errors: int = 0
    by_reason: dict[str, int] = field(default_factory=dict)
    # protected messages refused by signing (each also counted in rx_dropped)
    rejected_unsigned: int = 0
    rejected_bad_signature: int = 0
    rejected_replay: int = 0

    def drop(self, reason: str) -> None:
        self.rx_dropped += 1
        key = reason.split(" ")[0][:40] if reason else "unknown"
        self.by_reason[key] = self.by_reason.get(key, 0) + 1

    def reject(self, verdict: str) -> None:
        """Count one protected message refused for ``verdict`` (fcu.mavlink.signing.UNSIGNED,
        BAD_SIGNATURE or REPLAY)."""
        name = f"rejected_{verdict}"
        setattr(self, name, getattr(self, name) + 1)
        self.drop(name)

    @property
    def rejected(self) -> int:
        """Protected messages refused by signing, all kinds."""
        return self.rejected_unsigned + self.rejected_bad_signature + self.rejected_replay


class UdpLink:
    """One UDP socket speaking MAVLink 2.

    ``bind``: local (host, port) to listen on (port 0 picks a free one); ``remote``: a fixed peer
    to send to (optional: otherwise replies go to whoever last sent a valid message, see
    ``peers``). ``sysid``/``compid`` are this end's MAVLink identity. ``signing_key``: the 32-byte
    secret to sign with and to require on the ``protected`` message types (None: no signing);
    ``unsigned_commands``: the COMMAND_LONG/COMMAND_INT commands accepted unsigned all the same;
    ``link_id``: the signature's link id of what this end sends.
    """

    def __init__(self, bind: Addr = ("127.0.0.1", 0), remote: Addr | None = None,
                 sysid: int = 1, compid: int = 1, rcvbuf: int = 4 << 20,
                 signing_key: bytes | None = None, protected: frozenset[str] = sig.PROTECTED,
                 unsigned_commands: frozenset[int] = sig.UNSIGNED_COMMANDS,
                 link_id: int = 0) -> None:
        if signing_key is not None and len(signing_key) != sig.KEY_BYTES:
            raise ValueError(f"a signing key has {sig.KEY_BYTES} bytes")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, rcvbuf)
        except OSError:
            pass
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.remote = remote
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self._rx = sig.SigningParser(None, srcSystem=sysid, srcComponent=compid)
        self._rx.robust_parsing = True
        self.signing = signing_key is not None
        self._protected_ids = sig.message_ids(protected)
        self._command_ids = sig.message_ids(sig.COMMAND_MESSAGES)
        self._unsigned_commands = frozenset(unsigned_commands)
        self.notices: list[str] = []  # first refusal of each kind, for the owner to report
        self._noticed: set[str] = set()
        if signing_key is not None:
            sig.setup(self.mav, self._rx, signing_key, link_id)
        self.stats = LinkStats()
        self.peers: dict[Addr, float] = {}  # peer address -> time of its last valid message
        self.new_peers: list[Addr] = []  # peers heard for the first time, for the owner to greet
        self.last_peer: Addr | None = None

    @property
    def address(self) -> Addr:
        return self.sock.getsockname()

    def __repr__(self) -> str:
        return (f"UdpLink({self.sock.getsockname() if self.sock.fileno() >= 0 else 'closed'}, "
                f"signing {'on' if self.signing else 'off'})")

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()

    # -- sending --------------------------------------------------------------------------
    def pack(self, msg: mavlink.MAVLink_message) -> bytes:
        """Encode ``msg`` with this end's identity and the next sequence number (signed, with
        a timestamp newer than every one sent or received before, when signing)."""
        if self.signing:
            s = self.mav.signing
            s.timestamp = max(s.timestamp, sig.now_timestamp())
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256  # pymavlink advances it only in send()
        return data

    def pack_payload(self, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
        """Frame an already packed payload (the message's pymavlink ``unpacker`` layout) as an
        unsigned MAVLink 2 frame with this end's identity and the next sequence number: the
        same bytes as ``pack`` gives for that message (trailing zero bytes of the payload
        dropped, as MAVLink 2 requires, keeping at least one). Not for a signing link."""
        if self.signing:
            raise ValueError("pack_payload frames unsigned messages only")
        plen = len(payload.rstrip(b"\0")) or 1
        mav = self.mav
        seq = mav.seq
        mav.seq = (seq + 1) % 256
        body = _HEADER.pack(253, plen, 0, 0, seq, mav.srcSystem, mav.srcComponent,
                            msg_id & 0xFFFF, msg_id >> 16) + payload[:plen]
        return body + _CRC.pack(frame_crc(body[1:], crc_extra))

    def lean_payload(self, data: bytes, msg_id: int, crc_extra: int, size: int) -> bytes | None:
        """The payload (zero-padded to ``size`` bytes) if ``data`` is exactly one valid unsigned
        MAVLink 2 frame of message ``msg_id``; None for anything else, which the caller hands
        to :meth:`decode_datagram` (the full parser, which counts what it drops). Never on a
        signing link (None)."""
        n = len(data)
        if n < 12 or data[0] != 253 or data[2] != 0 or self.signing:
            return None
        plen = data[1]
        if n != plen + 12 or plen > size or (data[7] | data[8] << 8 | data[9] << 16) != msg_id:
            return None
        if frame_crc(data[1:n - 2], crc_extra) != (data[n - 2] | data[n - 1] << 8):
            return None
        payload = data[10:n - 2]
        return payload if plen == size else payload + bytes(size - plen)

    def send_bytes(self, data: bytes, addr: Addr | None = None) -> bool:
        """Send one datagram to ``addr`` (or the fixed remote, or the last peer)."""
        dest = addr or self.remote or self.last_peer
        if dest is None:
            return False
        try:
            self.sock.sendto(data, dest)
        except OSError as e:
            # ECONNREFUSED shows up on Linux when the peer's port is closed; EAGAIN when full
            self.stats.tx_errors += 1
            if e.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS, errno.EPERM):
                raise
            return False
        self.stats.tx_messages += 1
        return True

    def send(self, msg: mavlink.MAVLink_message, addr: Addr | None = None) -> bool:
        """Encode and send one message; returns False if there is nowhere to send or it failed."""
        return self.send_bytes(self.pack(msg), addr)

    def targets(self) -> list[Addr]:
        """Where a broadcast goes: every known peer, and the fixed remote (PX4's ``mavlink
        start -o PORT``: a ground station listening there hears the vehicle before it talks)."""
        out = list(self.peers)
        if self.remote is not None and self.remote not in self.peers:
            out.append(self.remote)
        return out

    def send_to_peers(self, msg: mavlink.MAVLink_message) -> None:
        """Encode once, send to every target (a ground-station link's broadcast)."""
        data = self.pack(msg)
        for addr in self.targets():
            self.send_bytes(data, addr)

    # -- receiving ------------------------------------------------------------------------
    def decode_datagram(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """Decode the frames of one datagram; drop (and count) everything invalid."""
        rx = self._rx
        rx.buf = bytearray()
        rx.buf_index = 0
        rx.expected_length = mavlink.HEADER_LEN_V1 + 2
        rx.have_prefix_error = False
        out: list[mavlink.MAVLink_message] = []
        try:
            msgs = rx.parse_buffer(data) or []
        except Exception as e:  # noqa: BLE001 - whatever the wire brings, the link survives
            self.stats.drop(type(e).__name__)
            return out
        for m in msgs:
            if (isinstance(m, mavlink.MAVLink_bad_data) or m.get_msgId() < 0
                    or m.get_type().startswith(("BAD_DATA", "UNKNOWN"))):
                self.stats.drop(getattr(m, "reason", "bad data"))
            elif self.signing and self._needs_signature(m) \
                    and getattr(m, "signing_verdict", sig.UNSIGNED) != sig.SIGNED_OK:
                self._refuse(m, getattr(m, "signing_verdict", sig.UNSIGNED))
            else:
                out.append(m)
        if rx.buf_len() > 0:  # a truncated frame at the end of the datagram
            self.stats.drop("truncated")
        return out

    def _needs_signature(self, m: mavlink.MAVLink_message) -> bool:
        mid = m.get_msgId()
        if mid not in self._protected_ids:
            return False
        if mid in self._command_ids:
            try:
                return int(m.command) not in self._unsigned_commands
            except (AttributeError, TypeError, ValueError):
                return True
        return True

    _NOTICES = {
        sig.UNSIGNED: "unsigned {} refused: signing is required",
        sig.BAD_SIGNATURE: "{} with a bad signature refused: wrong signing key?",
        sig.REPLAY: "replayed {} refused: its signing timestamp is not newer than the last",
    }

    def _refuse(self, m: mavlink.MAVLink_message, verdict: str) -> None:
        self.stats.reject(verdict)
        if verdict not in self._noticed:
            self._noticed.add(verdict)
            self.notices.append(self._NOTICES[verdict].format(m.get_type()))

    def recv_datagrams(self, max_datagrams: int = 256) -> list[tuple[bytes, Addr]]:
        """Read every waiting datagram (up to ``max_datagrams``) without blocking, undecoded."""
        out: list[tuple[bytes, Addr]] = []
        recvfrom = self.sock.recvfrom
        for _ in range(max_datagrams):
            try:
                out.append(recvfrom(65535))
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # e.g. ECONNREFUSED reported for an earlier send; nothing to read
                break
        self.stats.rx_datagrams += len(out)
        return out

    def heard(self, addr: Addr, now: float, messages: int = 1) -> None:
        """Book ``messages`` valid messages from ``addr`` at ``now``: peers, last peer, counts
        (what :meth:`recv` does for every datagram that decoded; the lean path calls it)."""
        if addr not in self.peers:
            self.new_peers.append(addr)
        self.peers[addr] = now
        self.last_peer = addr
        self.stats.rx_messages += messages

    def recv(self, now: float = 0.0, max_datagrams: int = 256,
             deadline: float | None = None) -> list[tuple[mavlink.MAVLink_message, Addr]]:
        """Read and decode every waiting datagram (up to ``max_datagrams``) without
        blocking. ``deadline`` [s, time.monotonic]: datagrams beyond the first ALWAYS_DECODED
        read after it are not decoded but shed (counted in ``rx_dropped`` as "shed"): under
        a flood the owner's loop keeps its rate, and the backlog does not grow behind it."""
        out: list[tuple[mavlink.MAVLink_message, Addr]] = []
        clock = time.monotonic
        for i, (data, addr) in enumerate(self.recv_datagrams(max_datagrams)):
            if deadline is not None and i >= ALWAYS_DECODED and clock() >= deadline:
                self.stats.drop("shed")
                continue
            msgs = self.decode_datagram(data)
            if msgs:
                self.heard(addr, now, len(msgs))
            for m in msgs:
                out.append((m, addr))
        return out
