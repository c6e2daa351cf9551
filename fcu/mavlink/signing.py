"""MAVLink 2 message signing (https://mavlink.io/en/guide/message_signing.html): the key file,
the secret's handling, and which messages need a signature.

The key file holds the 32-byte secret as 64 hexadecimal characters (whitespace or a newline
around it allowed, nothing else). Make one with ``python -m fcu.mavlink.signing FILE`` (mode
0600, from ``os.urandom``); the same file goes to ``fcu --signing-key FILE`` and to the
ground station (``gcs ... --signing-key FILE``, ``gcs sitl ... --signing-key FILE``).

The secret never leaves the process: it is not logged, printed, streamed or written anywhere,
and ``SigningKey`` (the ``bytes`` that ``load_key`` returns) renders as ``<signing key>`` in any
repr, str or format, so a traceback or a debug print of a link's state shows no key material.
Error messages name the file and what is wrong with it, never its content.

Protected messages (``PROTECTED``): with a key set, a link refuses these unless they carry a
valid signature with a fresh timestamp; everything else (HEARTBEAT, PARAM_REQUEST_LIST/READ,
MISSION_REQUEST_LIST/INT, MISSION_ACK, telemetry) is accepted unsigned too, so a ground station
without the key still reads telemetry, parameters and the mission. The protected set is every
message of the common dialect that changes the vehicle's state, moves it, or opens a back door:
parameter writes, commands, mission writes, mode and setpoint messages, manual control and RC
overrides, state injection (HIL, vision, mocap, GPS), the home and origin, file transfer, log
erase, the serial shell and SETUP_SIGNING itself. COMMAND_LONG / COMMAND_INT are protected
except the read-only requests in ``UNSIGNED_COMMANDS`` (request a message, the capabilities,
the protocol version, a message interval or the home position), which only make the vehicle
answer the asker. MAV_CMD_SET_MESSAGE_INTERVAL is protected: a link's stream rates are shared
by every ground station on it.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import sys
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

KEY_BYTES = 32
KEY_HEX_CHARS = 2 * KEY_BYTES
_MAX_FILE = 4096  # a key file is 64 characters and some whitespace; never read more than this
EPOCH_2015 = 1420070400  # the signing timestamp counts 10 us units since 2015-01-01 00:00 UTC
NEW_STREAM_WINDOW = 6_000_000  # [10 us] a new stream may start at most 60 s behind our clock

PROTECTED: frozenset[str] = frozenset({
    # parameters
    "PARAM_SET", "PARAM_EXT_SET", "PARAM_MAP_RC",
    # commands (see UNSIGNED_COMMANDS for the read-only exceptions)
    "COMMAND_LONG", "COMMAND_INT", "CHANGE_OPERATOR_CONTROL",
    # mission writes
    "MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_CLEAR_ALL",
    "MISSION_WRITE_PARTIAL_LIST", "MISSION_SET_CURRENT",
    # modes, setpoints, manual control
    "SET_MODE", "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT",
    "SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET", "MANUAL_CONTROL", "MANUAL_SETPOINT",
    "RC_CHANNELS_OVERRIDE", "SAFETY_SET_ALLOWED_AREA", "GIMBAL_DEVICE_SET_ATTITUDE",
    "GIMBAL_MANAGER_SET_ATTITUDE", "GIMBAL_MANAGER_SET_MANUAL_CONTROL",
    "GIMBAL_MANAGER_SET_PITCHYAW",
    # state injection
    "HIL_STATE", "HIL_STATE_QUATERNION", "HIL_SENSOR", "HIL_GPS", "HIL_OPTICAL_FLOW",
    "HIL_RC_INPUTS_RAW", "HIL_CONTROLS", "HIL_ACTUATOR_CONTROLS", "ODOMETRY",
    "VISION_POSITION_ESTIMATE", "VISION_SPEED_ESTIMATE", "GLOBAL_VISION_POSITION_ESTIMATE",
    "VICON_POSITION_ESTIMATE", "ATT_POS_MOCAP", "GPS_INPUT", "GPS_INJECT_DATA",
    "GPS_RTCM_DATA", "LANDING_TARGET", "FOLLOW_TARGET",
    # home, origin, files, logs, shell, signing
    "SET_HOME_POSITION", "SET_GPS_GLOBAL_ORIGIN", "FILE_TRANSFER_PROTOCOL", "LOG_ERASE",
    "SERIAL_CONTROL", "SETUP_SIGNING",
})

UNSIGNED_COMMANDS: frozenset[int] = frozenset({
    mavlink.MAV_CMD_REQUEST_MESSAGE,  # 512
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,  # 520
    mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION,  # 519
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL,  # 510
    mavlink.MAV_CMD_GET_HOME_POSITION,  # 410
})

COMMAND_MESSAGES = frozenset({"COMMAND_LONG", "COMMAND_INT"})

# verdicts of one received frame (SigningParser.verdict)
SIGNED_OK = "ok"
UNSIGNED = "unsigned"
BAD_SIGNATURE = "bad_signature"
REPLAY = "replay"


def message_ids(names: frozenset[str]) -> frozenset[int]:
    """The common dialect's ids of ``names``; ValueError for a name the dialect lacks."""
    ids = set()
    for n in names:
        mid = getattr(mavlink, f"MAVLINK_MSG_ID_{n}", None)
        if mid is None:
            raise ValueError(f"no message {n} in the common dialect")
        ids.add(mid)
    return frozenset(ids)


class SigningKey(bytes):
    """The 32-byte secret: ``bytes`` (pymavlink hashes it as such) that never shows itself."""

    def __repr__(self) -> str:
        return "<signing key>"

    __str__ = __repr__

    def __format__(self, spec: str) -> str:
        return "<signing key>"

    def hex(self, *args, **kwargs) -> str:  # noqa: ARG002 - not even by accident
        raise TypeError("the signing key is not rendered")


def load_key(path: str | os.PathLike) -> SigningKey:
    """The secret in key file ``path``. ValueError (naming the file and what is wrong, never
    its content) if it cannot be read or is not exactly 64 hexadecimal characters with optional
    whitespace around them. See ``key_file_warning`` for the file's permissions."""
    p = Path(path)
    what = f"signing key file {p}"
    try:
        with open(p, "rb") as f:
            raw = f.read(_MAX_FILE + 1)
    except OSError as e:
        raise ValueError(f"{what}: cannot read: {e.strerror or type(e).__name__}") from None
    if len(raw) > _MAX_FILE:
        raise ValueError(f"{what}: too large for a key file (expected {KEY_HEX_CHARS} "
                         "hexadecimal characters)")
    text = raw.strip()
    if not text:
        raise ValueError(f"{what}: is empty (expected {KEY_HEX_CHARS} hexadecimal characters)")
    if not all(c in b"0123456789abcdefABCDEF" for c in text):
        raise ValueError(f"{what}: contains characters that are not hexadecimal digits "
                         f"(expected {KEY_HEX_CHARS} hexadecimal characters, whitespace only "
                         "around them)")
    if len(text) != KEY_HEX_CHARS:
        raise ValueError(f"{what}: has {len(text)} hexadecimal characters, expected "
                         f"{KEY_HEX_CHARS} (a {KEY_BYTES}-byte key)")
    key = bytes.fromhex(text.decode("ascii"))
    if not any(key):
        raise ValueError(f"{what}: the key is all zeros (which means 'signing off' in MAVLink)")
    return SigningKey(key)


def key_file_warning(path: str | os.PathLike) -> str | None:
    """A warning if key file ``path`` is readable by its group or others (None otherwise, also
    when it cannot be examined: ``load_key`` reports that)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        return (f"signing key file {path} is accessible by group or others (mode "
                f"{stat.S_IMODE(mode):04o}); chmod 600 it")
    return None


def write_key(path: str | os.PathLike, overwrite: bool = False) -> SigningKey:
    """Write a new random key (os.urandom) to ``path`` as 64 hexadecimal characters and a newline,
    mode 0600; FileExistsError if the file exists unless ``overwrite``. Returns the key."""
    key = SigningKey(os.urandom(KEY_BYTES))
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    fd = os.open(path, flags, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, bytes(key).hex().encode("ascii") + b"\n")
        os.fsync(fd)
    finally:
        os.close(fd)
    return key


def now_timestamp() -> int:
    """The signing clock now: 10 us units since 2015-01-01 UTC."""
    return int((max(time.time(), EPOCH_2015) - EPOCH_2015) * 100_000)


class SigningParser(mavlink.MAVLink):
    """pymavlink's parser with the signature check done strictly: the signature is verified
    first (constant-time), and only a verified frame moves its stream's timestamp (pymavlink's
    own check records a forged frame's timestamp, which would lock a real station out). The
    outcome of the last frame decoded is in ``verdict``: SIGNED_OK, UNSIGNED, BAD_SIGNATURE or
    REPLAY (a timestamp not newer than the last one of its (link id, system, component) stream,
    or a new stream starting more than 60 s behind this end's clock). pymavlink's
    ``allow_unsigned_callback`` accepts every frame here: the link decides what to refuse."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.verdict = UNSIGNED

    def decode(self, msgbuf: bytearray) -> mavlink.MAVLink_message:
        self.verdict = UNSIGNED
        m = super().decode(msgbuf)
        m.signing_verdict = self.verdict  # per message: a datagram may carry several frames
        return m

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:  # noqa: N803
        s = self.signing
        h = hashlib.sha256()
        h.update(s.secret_key)
        h.update(msgbuf[:-6])
        if not hmac.compare_digest(h.digest()[:6], bytes(msgbuf[-6:])):
            self.verdict = BAD_SIGNATURE
            return False
        tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        timestamp = tlow + (thigh << 32)
        key = (msgbuf[-13], srcSystem, srcComponent)
        last = s.stream_timestamps.get(key)
        if last is not None:
            if timestamp <= last:
                self.verdict = REPLAY
                return False
        else:
            s.timestamp = max(s.timestamp, now_timestamp())
            if timestamp + NEW_STREAM_WINDOW < s.timestamp:
                self.verdict = REPLAY
                return False
        s.stream_timestamps[key] = timestamp
        s.timestamp = max(s.timestamp, timestamp)
        self.verdict = SIGNED_OK
        return True


def _accept_all(_mav: object, _msg_id: int) -> bool:
    return True


def setup(tx: mavlink.MAVLink, rx: SigningParser, key: bytes, link_id: int = 0) -> None:
    """Sign what ``tx`` packs with ``key``; check what ``rx`` decodes; one shared signing state
    (stream timestamps, our clock), which outlives every per-datagram parser reset."""
    s = tx.signing
    s.secret_key = key if isinstance(key, SigningKey) else SigningKey(key)
    s.sign_outgoing = True
    s.allow_unsigned_callback = _accept_all
    s.link_id = link_id & 0xFF
    s.timestamp = now_timestamp()
    rx.signing = s


def main(argv: list[str] | None = None) -> int:
    """``python -m fcu.mavlink.signing FILE``: write a new key file (mode 0600; refuses to
    overwrite)."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m fcu.mavlink.signing",
                                 description="write a new MAVLink 2 signing key file")
    ap.add_argument("file", type=Path)
    ap.add_argument("--force", action="store_true", help="overwrite an existing file")
    args = ap.parse_args(argv)
    try:
        write_key(args.file, overwrite=args.force)
    except OSError as e:
        print(f"signing: error: cannot write {args.file}: {e.strerror or e}", file=sys.stderr)
        return 2
    print(f"wrote a new signing key to {args.file} (mode 0600)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
