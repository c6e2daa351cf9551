"""Small MAVLink text and number helpers, one copy for the firmware, the bridge and the ground
station: float32 rounding and its shortest text, PX4's bytewise INT32 parameter encoding,
NUL-padded char[] fields, and STATUSTEXT (chunked as MAVLink 2 allows). No I/O."""

from __future__ import annotations

import math
import struct

from pymavlink.dialects.v20 import common as mavlink

STATUSTEXT_LEN = 50  # bytes of text per STATUSTEXT chunk
_MAX_CHUNKS = 8  # longer reasons are cut (a STATUSTEXT is for a short human message)


# -- float32 / int32 wire helpers ----------------------------------------------------------
def f32(x: float) -> float:
    """Round a float to the nearest float32 (what a MAVLink float field carries); beyond
    float32's range this is +-inf."""
    try:
        return struct.unpack("<f", struct.pack("<f", x))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


def int32_to_wire(v: int) -> float:
    """PX4's bytewise INT32 encoding: the float whose float32 bytes are ``v``'s int32 bytes."""
    return struct.unpack("<f", struct.pack("<i", v))[0]


def wire_to_int32(x: float) -> int:
    """Inverse of ``int32_to_wire``: the int32 whose bytes are the float32 ``x``'s bytes.

    Exact for every int32 except those whose bytes form a signalling NaN (0x7f800001..0x7fbfffff
    and 0xff800001..0xffbfffff), which Python's float conversion quiets; no table range
    comes near them."""
    return struct.unpack("<i", struct.pack("<f", x))[0]


def f32_str(x: float) -> str:
    """The shortest decimal text that reads back as the same float32 (``0.1`` not
    ``0.10000000149011612``); for messages and range checks."""
    if not math.isfinite(x):
        return repr(x)
    for digits in range(1, 10):
        s = f"{x:.{digits}g}"
        if f32(float(s)) == x:
            return repr(float(s)).removesuffix(".0") if "e" in s and abs(x) < 1e15 else s
    return repr(x)


def c_string(field: object) -> str:
    """The text of a received char[] field (a param_id, a NAMED_VALUE or DEBUG array name, a
    STATUSTEXT): str or bytes, NUL-padded or filling the whole field; undecodable bytes become
    U+FFFD."""
    if isinstance(field, (bytes, bytearray)):
        field = bytes(field).decode("ascii", errors="replace")
    return str(field).split("\x00", 1)[0]


def same_f32(a: float, b: float) -> bool:
    """True if ``a`` and ``b`` are the same float32 on the wire."""
    return f32(a) == f32(b) or (math.isnan(f32(a)) and math.isnan(f32(b)))


def statustext_messages(severity: int, text: str,
                        chunk_id: int = 0) -> list[mavlink.MAVLink_statustext_message]:
    """STATUSTEXT message(s) for ``text`` (ASCII; other characters become ``?``).

    Up to 50 bytes: one message with id 0. Longer: MAVLink 2 chunks with id ``chunk_id``
    (non-zero) and chunk_seq 0, 1, ...; the last chunk holds a NUL (an empty chunk follows when
    the text is an exact multiple of 50 bytes), at most ``_MAX_CHUNKS`` chunks.
    """
    data = text.encode("ascii", errors="replace")
    if len(data) <= STATUSTEXT_LEN:
        return [mavlink.MAVLink_statustext_message(severity, data, 0, 0)]
    data = data[: STATUSTEXT_LEN * _MAX_CHUNKS - 1]
    chunk_id = chunk_id or 1
    chunks = [data[i:i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)]
    if len(chunks[-1]) == STATUSTEXT_LEN:
        chunks.append(b"")
    return [mavlink.MAVLink_statustext_message(severity, c, chunk_id, seq)
            for seq, c in enumerate(chunks)]
