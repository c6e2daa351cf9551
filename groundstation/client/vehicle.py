"""A ground-station link to one vehicle: MAVLink 2 over UDP, as QGroundControl or MAVProxy talk
to PX4.

``VehicleClient`` sends from an ephemeral local port to the vehicle's ground-station port
(default 127.0.0.1:18570, PX4 SITL's local ground-station port) with the identity of a
ground station (sysid 255, compid 190 MAV_COMP_ID_MISSIONPLANNER). It sends a HEARTBEAT
(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID) at connect and then every second while it waits for
anything, so the vehicle learns it as a peer and keeps streaming to it.

Protocols (https://mavlink.io/en/services/):

* parameters: ``param_list`` (PARAM_REQUEST_LIST, collected by index until all param_count
  indices are seen; missing indices are re-requested with PARAM_REQUEST_READ by index),
  ``param_get`` (PARAM_REQUEST_READ by name), ``param_set`` (PARAM_SET, checked against the
  PARAM_VALUE echo). INT32 parameters travel bytewise in the float field (PX4's
  MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE).
* commands: ``command`` (COMMAND_LONG, retried with an incremented confirmation until the
  COMMAND_ACK of that command arrives), ``arm``, ``disarm``, ``start``, ``set_message_interval``.
* STATUSTEXT: every one seen (MAVLink 2 chunks reassembled) is appended to ``statustexts``.

Every failure (no answer within the timeout, a socket error) raises ``ClientError(message)``.

Signing: with ``signing_key`` (the 32-byte secret, ``fcu.mavlink.signing.load_key``) every message
sent
is MAVLink 2 signed (link id 0, timestamps from the wall clock), as a vehicle started with
``fcu --signing-key`` requires for parameter writes, commands and mission uploads. What the
vehicle sends is read whether it is signed or not. The key is never logged or shown.

Telemetry log: with ``tlog`` set to a binary file, every message received and sent is appended
in the .tlog format MAVProxy and QGroundControl write (and ``mavlogdump.py`` reads): an 8-byte
big-endian timestamp in microseconds since the Unix epoch, then the message's raw bytes.
"""

from __future__ import annotations

import math
import select
import socket
import struct
import time
from collections import deque
from collections.abc import Callable
from typing import BinaryIO

from pymavlink.dialects.v20 import common as mavlink

from fcu.mavlink.link import Addr, UdpLink
from fcu.mavlink.text import c_string, f32, f32_str, int32_to_wire
from fcu.params import BY_NAME

M = mavlink
Message = mavlink.MAVLink_message

GCS_SYSID = 255
GCS_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER
DEFAULT_ADDR: Addr = ("127.0.0.1", 18570)  # the local ground-station port of PX4 SITL
HEARTBEAT_PERIOD = 1.0  # [s wall]
PENDING_MAX = 20000  # unconsumed received messages kept for recv()
STATUSTEXT_LEN = 50
PARAM_LIST_QUIET = 0.25  # [s] without a new PARAM_VALUE before missing indices are re-requested
PARAM_READ_BATCH = 20  # PARAM_REQUEST_READs sent per re-request round
REASON_LINGER = 0.3  # [s] to wait for the STATUSTEXT that follows a refusal
#: how the firmware says it could not store an accepted change (sent before the echo)
STORE_ERROR = "parameter store: could not save"

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
_INT_FORMATS = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}  # bytewise types


class ClientError(Exception):
    """The vehicle did not answer as expected (or the link failed); the message says what."""


# -- wire values ----------------------------------------------------------------------------
def decode_param_value(value: float, param_type: int) -> float:
    """The value a PARAM_VALUE carries: bytewise-decoded for the integer types up to 32 bits
    (an ``int``), the float itself otherwise."""
    fmt = _INT_FORMATS.get(int(param_type))
    if fmt is None:
        return float(value)
    raw = struct.pack("<f", value)
    return struct.unpack(fmt, raw[: struct.calcsize(fmt)])[0]


def wire_value(name: str, value: float) -> float:
    """``value`` as the vehicle holds parameter ``name``: an int for INT32 parameters (ValueError
    if it is not integral), the float32-rounded float otherwise. KeyError for an unknown name."""
    p = BY_NAME[name]
    if p.kind == "i":
        if isinstance(value, float) and (not math.isfinite(value) or value != int(value)):
            raise ValueError(f"{name} is an integer parameter, got {value!r}")
        return int(value)
    return f32(float(value))


def format_value(value: float) -> str:
    """Render a parameter value: ints as ints, floats as the shortest text that reads back as the
    same float32 (``fcu.modules.gcs.param_server.f32_str``)."""
    if isinstance(value, int):
        return str(value)
    return f32_str(f32(value)) if math.isfinite(value) else repr(value)


def result_name(result: int) -> str:
    """MAV_RESULT name without its prefix, e.g. ``ACCEPTED``."""
    e = M.enums.get("MAV_RESULT", {}).get(result)
    return e.name.removeprefix("MAV_RESULT_") if e is not None else f"RESULT_{result}"


class VehicleClient:
    """A ground station's link to one vehicle (see the module docstring).

    ``host``/``port``: the vehicle's ground-station port. ``target_system``/``target_component``:
    the vehicle's MAVLink identity. ``tlog``: optional binary file every message received and
    sent is appended to (.tlog format). ``bind``: local address (default: loopback for a loopback
    vehicle, all interfaces otherwise; port 0 picks a free one). ``signing_key``: the 32-byte
    MAVLink 2 signing secret to sign everything sent with (None: unsigned).
    """

    def __init__(self, host: str = DEFAULT_ADDR[0], port: int = DEFAULT_ADDR[1],
                 target_system: int = 1, target_component: int = 1,
                 tlog: BinaryIO | None = None, bind: Addr | None = None,
                 signing_key: bytes | None = None) -> None:
        try:
            ip = socket.gethostbyname(host)
        except OSError as e:
            raise ClientError(f"cannot resolve host {host!r}: {e}") from None
        if bind is None:
            bind = ("127.0.0.1", 0) if ip.startswith("127.") else ("0.0.0.0", 0)
        try:
            self.link = UdpLink(bind=bind, remote=(ip, port), sysid=GCS_SYSID,
                                compid=GCS_COMPID, signing_key=signing_key)
        except OSError as e:
            raise ClientError(f"cannot open a UDP socket on {bind[0]}:{bind[1]}: {e}") from None
        self.signing = signing_key is not None
        self.remote: Addr = (ip, port)
        self.where = f"{host}:{port}"
        self.target_system = target_system
        self.target_component = target_component
        self.tlog = tlog
        self.statustexts: list[str] = []
        self.last_heartbeat: Message | None = None
        self.last_heartbeat_time = -math.inf  # time.monotonic() of the target's last HEARTBEAT
        self.last_reason: str | None = None  # STATUSTEXT(s) seen by the last command()
        self.store_error: str | None = None  # the vehicle could not store the last set
        self.rx_count = 0  # messages received from the target
        self._pending: deque[Message] = deque(maxlen=PENDING_MAX)
        self._chunks: dict[tuple[int, int, int], tuple[float, dict[int, str]]] = {}
        self._new_texts: list[str] = []  # completed STATUSTEXTs not yet seen by a waiter
        self._confirmation = 0
        self.heartbeats = True  # send HEARTBEAT at 1 Hz while pumping (False: a silent station)
        self._next_hb = time.monotonic()
        self._heartbeat()

    # -- lifecycle ------------------------------------------------------------------------
    def close(self) -> None:
        """Close the socket (the tlog file is the caller's)."""
        self.link.close()

    def __enter__(self) -> VehicleClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- sending --------------------------------------------------------------------------
    def send(self, msg: Message) -> None:
        """Encode and send one message to the vehicle (and append it to the tlog)."""
        data = self.link.pack(msg)
        try:
            self.link.send_bytes(data)
        except OSError as e:
            raise ClientError(f"cannot send to {self.where}: {e}") from None
        self._log(data)

    def _heartbeat(self) -> None:
        self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                              M.MAV_STATE_ACTIVE, 3))

    def _maybe_heartbeat(self, now: float) -> None:
        if now >= self._next_hb and self.heartbeats:
            self._heartbeat()
            self._next_hb += HEARTBEAT_PERIOD
            if self._next_hb <= now:  # we were not pumping for a while: re-anchor
                self._next_hb = now + HEARTBEAT_PERIOD

    def _log(self, data: bytes) -> None:
        if self.tlog is not None:
            self.tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(data))

    # -- receiving ------------------------------------------------------------------------
    def _pump(self, timeout: float) -> list[Message]:
        """Wait up to ``timeout`` s for datagrams (heartbeating meanwhile); return the messages
        from the target system that arrived (all received messages go to the tlog)."""
        now = time.monotonic()
        self._maybe_heartbeat(now)
        wait = max(0.0, min(timeout, self._next_hb - now) if self.heartbeats else timeout)
        try:
            ready, _, _ = select.select([self.link.sock], [], [], wait)
        except InterruptedError:
            ready = []
        except (OSError, ValueError) as e:
            raise ClientError(f"link to {self.where} failed: {e}") from None
        out: list[Message] = []
        if not ready:
            return out
        now = time.monotonic()
        for msg, _addr in self.link.recv(now):
            self._log(msg.get_msgbuf())
            if msg.get_srcSystem() != self.target_system:
                continue
            self.rx_count += 1
            mtype = msg.get_type()
            if mtype == "HEARTBEAT" and msg.get_srcComponent() == self.target_component:
                self.last_heartbeat = msg
                self.last_heartbeat_time = now
            elif mtype == "STATUSTEXT":
                self._statustext(msg, now)
            out.append(msg)
        return out

    def _statustext(self, msg: Message, now: float) -> None:
        text = c_string(msg.text)
        chunk_id = int(getattr(msg, "id", 0) or 0)
        if chunk_id == 0:
            self._add_text(text)
            return
        key = (msg.get_srcSystem(), msg.get_srcComponent(), chunk_id)
        _, parts = self._chunks.get(key, (now, {}))
        parts[int(getattr(msg, "chunk_seq", 0) or 0)] = text
        self._chunks[key] = (now, parts)
        if len(text) < STATUSTEXT_LEN:  # the last chunk (holds the NUL)
            del self._chunks[key]
            self._add_text("".join(parts[i] for i in sorted(parts)))
        for k, (seen, p) in list(self._chunks.items()):  # a lost last chunk: flush what came
            if now - seen > 1.0:
                del self._chunks[k]
                self._add_text("".join(p[i] for i in sorted(p)))

    def _add_text(self, text: str) -> None:
        self.statustexts.append(text)
        self._new_texts.append(text)

    def _wait_for(self, match: Callable[[Message], bool], timeout: float) -> Message | None:
        """The first message from the target arriving within ``timeout`` s that ``match``es;
        the others are kept for ``recv``. None on timeout."""
        deadline = time.monotonic() + timeout
        while True:
            for i, msg in enumerate(got := self._pump(max(0.0, deadline - time.monotonic()))):
                if match(msg):
                    self._pending.extend(got[:i])
                    self._pending.extend(got[i + 1:])
                    return msg
            self._pending.extend(got)
            if time.monotonic() >= deadline:
                return None

    def _take_pending(self, match: Callable[[Message], bool]) -> Message | None:
        """The first already received message that ``match``es, taken out of the pending ones
        (it came with an earlier answer, e.g. right behind a COMMAND_ACK)."""
        for i, msg in enumerate(self._pending):
            if match(msg):
                del self._pending[i]
                return msg
        return None

    def _take_texts(self) -> list[str]:
        texts, self._new_texts = self._new_texts, []
        return texts

    def recv(self, timeout: float = 0.0) -> list[Message]:
        """Every message from the target received so far and within ``timeout`` s (messages
        received while another call waited come first), heartbeating meanwhile."""
        out = list(self._pending)
        self._pending.clear()
        deadline = time.monotonic() + timeout
        while True:
            out.extend(self._pump(max(0.0, deadline - time.monotonic())))
            if time.monotonic() >= deadline:
                return out

    def wait_heartbeat(self, timeout: float = 3.0) -> Message:
        """The next HEARTBEAT of the target; ClientError if none arrives within ``timeout`` s."""
        msg = self._wait_for(lambda m: m.get_type() == "HEARTBEAT"
                             and m.get_srcComponent() == self.target_component, timeout)
        if msg is None:
            raise ClientError(f"no HEARTBEAT from system {self.target_system} at {self.where} "
                              f"within {timeout:g} s")
        return msg

    # -- parameters -----------------------------------------------------------------------
    def _request_read(self, name: str = "", index: int = -1) -> None:
        self.send(M.MAVLink_param_request_read_message(
            self.target_system, self.target_component, name.encode("ascii"), index))

    def param_list(self, timeout: float = 5.0) -> dict[str, float]:
        """Every parameter of the vehicle, ``{name: value}`` in index order (ints for the integer
        types). Missing indices are re-requested by index after a quiet spell; ClientError if
        the list is not complete within ``timeout`` s."""
        self.send(M.MAVLink_param_request_list_message(self.target_system,
                                                       self.target_component))
        start = time.monotonic()
        deadline = start + timeout
        got: dict[int, tuple[str, float]] = {}
        count: int | None = None
        last_new = start
        while count is None or len(got) < count:
            now = time.monotonic()
            if now >= deadline:
                have = f"{len(got)} of {count}" if count is not None else "no"
                raise ClientError(f"parameter list from system {self.target_system} at "
                                  f"{self.where} incomplete: {have} parameters within "
                                  f"{timeout:g} s")
            for msg in self._pump(min(0.05, deadline - now)):
                if msg.get_type() != "PARAM_VALUE":
                    self._pending.append(msg)
                    continue
                n, i = int(msg.param_count), int(msg.param_index)
                if n <= 0 or not 0 <= i < n:
                    continue
                count = n if count is None else count
                if i not in got:
                    last_new = time.monotonic()
                got[i] = (c_string(msg.param_id), decode_param_value(msg.param_value,
                                                                  msg.param_type))
            now = time.monotonic()
            if now - last_new < PARAM_LIST_QUIET:
                continue
            last_new = now  # one re-request round per quiet spell
            if count is None:
                self.send(M.MAVLink_param_request_list_message(self.target_system,
                                                               self.target_component))
                continue
            missing = [i for i in range(count) if i not in got]
            for i in missing[:PARAM_READ_BATCH]:
                self._request_read(index=i)
        return {name: value for _, (name, value) in sorted(got.items())}

    def param_get(self, name: str, timeout: float = 1.0, retries: int = 3) -> float:
        """The vehicle's value of ``name`` (PARAM_REQUEST_READ by name); ClientError if the
        vehicle reports it unknown or does not answer."""
        self._take_texts()
        for _ in range(max(1, retries)):
            self._request_read(name=name)
            msg = self._wait_for(lambda m: m.get_type() == "PARAM_VALUE"
                                 and c_string(m.param_id) == name
                                 or self._unknown_reported(name), timeout)
            if msg is None:
                continue
            if msg.get_type() == "PARAM_VALUE":
                return decode_param_value(msg.param_value, msg.param_type)
            raise ClientError(f"the vehicle has no parameter {name}")
        raise ClientError(f"no PARAM_VALUE for {name} from system {self.target_system} at "
                          f"{self.where} after {max(1, retries)} requests")

    def _unknown_reported(self, name: str) -> bool:
        return any(t == f"unknown parameter {name}" for t in self._new_texts)

    def param_set(self, name: str, value: float, retries: int = 3,
                  timeout: float = 1.0) -> tuple[bool, float, str | None]:
        """Set ``name`` to ``value`` (PARAM_SET with the table's type); returns (accepted, the
        echoed value, the reason from STATUSTEXT or None). Accepted iff the PARAM_VALUE echo
        equals the requested value after float32 rounding (integers exactly). Retried on
        timeout; ClientError if no echo ever comes (or for a name not in the table)."""
        p = BY_NAME.get(name)
        if p is None:
            raise ClientError(f"unknown parameter {name}")
        try:
            want = wire_value(name, value)
        except ValueError as e:
            raise ClientError(str(e)) from None
        if p.kind == "i":
            wire, ptype = int32_to_wire(int(want)), MAV_PARAM_TYPE_INT32
        else:
            wire, ptype = float(want), MAV_PARAM_TYPE_REAL32
        msg_out = M.MAVLink_param_set_message(self.target_system, self.target_component,
                                              name.encode("ascii"), wire, ptype)
        self._take_texts()
        texts: list[str] = []
        for _ in range(max(1, retries)):
            self.send(msg_out)
            echo = self._wait_for(lambda m: m.get_type() == "PARAM_VALUE"
                                  and c_string(m.param_id) == name
                                  or self._unknown_reported(name), timeout)
            texts += self._take_texts()
            if echo is None:
                continue
            if echo.get_type() != "PARAM_VALUE":
                return False, math.nan, f"unknown parameter {name}"
            got = decode_param_value(echo.param_value, echo.param_type)
            accepted = got == want and not (isinstance(got, float) and math.isnan(got))
            self.store_error = next((t for t in texts if t.startswith(STORE_ERROR)), None)
            if not accepted:  # the reason follows the echo
                deadline = time.monotonic() + REASON_LINGER
                while not texts and time.monotonic() < deadline:
                    self._pending.extend(self._pump(deadline - time.monotonic()))
                    texts += self._take_texts()
            return accepted, got, _reason(texts, name)
        raise ClientError(f"no PARAM_VALUE echo for {name} from system {self.target_system} "
                          f"at {self.where} after {max(1, retries)} attempts"
                          + (f" ({_reason(texts, name)})" if texts else ""))

    # -- commands -------------------------------------------------------------------------
    def command(self, cmd: int, *params: float, timeout: float = 1.0, retries: int = 3,
                frame: int | None = None) -> int:
        """Send COMMAND_LONG ``cmd`` with up to 7 params; return the MAV_RESULT of its
        COMMAND_ACK. Retried with an incremented confirmation on timeout; ClientError if no
        ACK comes. ``last_reason`` holds the STATUSTEXT(s) received meanwhile (or None).
        ``frame``: send COMMAND_INT in that MAV_FRAME instead, params 5 and 6 as its int32 x, y
        (degrees * 1e7 in the global frames)."""
        if len(params) > 7:
            raise ValueError("COMMAND_LONG has 7 parameters")
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self._take_texts()
        texts: list[str] = []
        self.last_reason = None
        for confirmation in range(max(1, retries)):
            if frame is None:
                self.send(M.MAVLink_command_long_message(
                    self.target_system, self.target_component, cmd, confirmation, *p))
            else:  # COMMAND_INT has no confirmation field: a retry is the same message
                self.send(M.MAVLink_command_int_message(
                    self.target_system, self.target_component, frame, cmd, 0, 0, *p[:4],
                    round(p[4]), round(p[5]), p[6]))
            deadline = time.monotonic() + timeout
            while True:
                ack = self._wait_for(lambda m: m.get_type() == "COMMAND_ACK"
                                     and m.command == cmd, max(0.0, deadline - time.monotonic()))
                texts += self._take_texts()
                if ack is None or ack.result != M.MAV_RESULT_IN_PROGRESS:
                    break
                deadline = time.monotonic() + timeout  # in progress: keep waiting
            if ack is None:
                continue
            result = int(ack.result)
            if result != M.MAV_RESULT_ACCEPTED and not texts:
                linger = time.monotonic() + REASON_LINGER / 3
                while not texts and time.monotonic() < linger:
                    self._pending.extend(self._pump(linger - time.monotonic()))
                    texts += self._take_texts()
            self.last_reason = "; ".join(texts) if texts else None
            return result
        raise ClientError(f"no COMMAND_ACK for command {_command_name(cmd)} from system "
                          f"{self.target_system} at {self.where} after {max(1, retries)} "
                          "attempts")

    def arm(self, timeout: float = 1.0, retries: int = 3) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM(1); the MAV_RESULT."""
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, timeout=timeout,
                            retries=retries)

    def disarm(self, timeout: float = 1.0, retries: int = 3) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM(0); the MAV_RESULT (disarming also stops a maneuver)."""
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, timeout=timeout,
                            retries=retries)

    def start(self, timeout: float = 1.0, retries: int = 3) -> int:
        """MAV_CMD_MISSION_START: start the maneuver; the MAV_RESULT."""
        return self.command(M.MAV_CMD_MISSION_START, 0.0, 0.0, timeout=timeout,
                            retries=retries)

    def request_message(self, msg_id: int, timeout: float = 1.0, retries: int = 3) -> Message:
        """MAV_CMD_REQUEST_MESSAGE: the message the vehicle sends in answer; ClientError if it
        refuses or none comes."""
        for _ in range(max(1, retries)):
            result = self.command(M.MAV_CMD_REQUEST_MESSAGE, float(msg_id), timeout=timeout,
                                  retries=1)
            if result != M.MAV_RESULT_ACCEPTED:
                raise ClientError(f"the vehicle at {self.where} refused to send message "
                                  f"{msg_id}: {result_name(result)}")
            msg = self._take_pending(lambda m: m.get_msgId() == msg_id) or self._wait_for(
                lambda m: m.get_msgId() == msg_id, timeout)
            if msg is not None:
                return msg
        raise ClientError(f"no message {msg_id} from system {self.target_system} at "
                          f"{self.where} after {max(1, retries)} requests")

    def set_message_interval(self, msg_id: int, interval_us: float, timeout: float = 1.0,
                             retries: int = 3) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL (us; -1 off, 0 default); the MAV_RESULT."""
        return self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), float(interval_us),
                            timeout=timeout, retries=retries)


def _command_name(cmd: int) -> str:
    e = M.enums.get("MAV_CMD", {}).get(cmd)
    return e.name if e is not None else str(cmd)


def _reason(texts: list[str], name: str) -> str | None:
    """The STATUSTEXTs that explain a refusal of ``name``: those naming it, else all."""
    if not texts:
        return None
    mine = [t for t in texts if name in t]
    return "; ".join(mine or texts)
