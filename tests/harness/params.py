"""The MAVLink parameter protocol's messages for the tests: PARAM_SET / PARAM_REQUEST_READ /
PARAM_REQUEST_LIST built (pset, pread, plist), PARAM_VALUE decoded (bytewise INT32), STATUSTEXT
chunks reassembled, and the parameter table's size and indices."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from fcu import params as P
from fcu.mavlink.params_file import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32
from fcu.mavlink.text import int32_to_wire, wire_to_int32

INT32, REAL32 = MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32
COUNT = len(P.PARAMS)
INDEX = {p.name: i for i, p in enumerate(P.PARAMS)}


def wire(name: str, value: float) -> float:
    """The param_value field for ``name``: bytewise for INT32 parameters, plain for REAL32."""
    return int32_to_wire(int(value)) if P.BY_NAME[name].kind == "i" else float(value)


def ptype(name: str) -> int:
    return INT32 if P.BY_NAME[name].kind == "i" else REAL32


def pset(name: str | bytes, value: float, typ: int, ts: int = 1,
         tc: int = 1) -> mavlink.MAVLink_param_set_message:
    pid = name.encode("ascii") if isinstance(name, str) else name
    return mavlink.MAVLink_param_set_message(ts, tc, pid, value, typ)


def pread(name: str | bytes = b"", index: int = -1, ts: int = 1,
          tc: int = 1) -> mavlink.MAVLink_param_request_read_message:
    pid = name.encode("ascii") if isinstance(name, str) else name
    return mavlink.MAVLink_param_request_read_message(ts, tc, pid, index)


def plist(ts: int = 1, tc: int = 1) -> mavlink.MAVLink_param_request_list_message:
    return mavlink.MAVLink_param_request_list_message(ts, tc)


def decoded_value(m) -> float:
    """A received PARAM_VALUE's value (INT32 decoded bytewise)."""
    return wire_to_int32(m.param_value) if m.param_type == INT32 else m.param_value


def statustexts(msgs) -> list[str]:
    """Reassemble the STATUSTEXTs among ``msgs`` (id 0: single; else chunks until a short one)."""
    out, parts = [], {}
    for m in msgs:
        if m.get_type() != "STATUSTEXT":
            continue
        assert m.severity == mavlink.MAV_SEVERITY_WARNING
        if m.id == 0:
            out.append(m.text)
            continue
        parts.setdefault(m.id, []).append((m.chunk_seq, m.text))
        if len(m.text) < 50:
            chunks = sorted(parts.pop(m.id))
            assert [s for s, _ in chunks] == list(range(len(chunks)))
            out.append("".join(t for _, t in chunks))
    return out


def values_of(msgs) -> list:
    return [m for m in msgs if m.get_type() == "PARAM_VALUE"]
