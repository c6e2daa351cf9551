"""The MAVLink parameter protocol (fcu.modules.gcs.param_server) and the .params file format
(fcu.mavlink.params_file): unit tests with a recording send(), and end-to-end tests over real UDP
sockets on 127.0.0.1 with pymavlink-encoded MAVLink 2 frames."""

from __future__ import annotations

import math
import select
import struct
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from fcu import params as P
from fcu.mavlink.link import UdpLink
from fcu.mavlink.params_file import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    format_params,
    read_params,
    write_params,
)
from fcu.mavlink.text import f32, int32_to_wire, statustext_messages, wire_to_int32
from fcu.modules.gcs.param_server import ParamServer
from fcu.modules.navigator.param_path import table_problem

INT32, REAL32 = MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32
COUNT = len(P.PARAMS)
INDEX = {p.name: i for i, p in enumerate(P.PARAMS)}
SENTINEL = "MAN_KAPPA3"  # read after a request to know its answers are complete; never set here


# -- helpers ---------------------------------------------------------------------------------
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


class Recorder:
    """A fake send(): records (msg, addr), per tick if asked."""

    def __init__(self) -> None:
        self.sent: list[tuple[object, object]] = []

    def __call__(self, msg, addr) -> None:
        self.sent.append((msg, addr))

    def msgs(self, addr=None) -> list:
        return [m for m, a in self.sent if addr is None or a == addr]

    def clear(self) -> None:
        self.sent.clear()


def server(tmp_path: Path | None = None, **kw) -> tuple[ParamServer, Recorder]:
    rec = Recorder()
    store = tmp_path / "params.params" if tmp_path is not None else None
    return ParamServer(store, 1, 1, rec, check=table_problem, **kw), rec


def through_wire(msg):
    """Encode ``msg`` with pymavlink and decode it again, as the firmware would receive it."""
    a = UdpLink()
    try:
        out = a.decode_datagram(a.pack(msg))
    finally:
        a.close()
    assert len(out) == 1
    return out[0]


# -- real UDP: a firmware pump thread and a client -------------------------------------------
class Firmware:
    """A UdpLink + ParamServer, pumped by a background thread until stopped."""

    def __init__(self, store: Path, **kw) -> None:
        self.link = UdpLink(("127.0.0.1", 0), sysid=1, compid=1)
        self.changes: list[dict[str, float]] = []
        self.server = ParamServer(store, 1, 1, self.link.send, on_change=self.changes.append,
                                  check=table_problem, **kw)
        self.stop = threading.Event()
        self.errors: list[BaseException] = []
        self.thread = threading.Thread(target=self._pump, daemon=True)
        self.thread.start()

    def _pump(self) -> None:
        try:
            while not self.stop.is_set():
                select.select([self.link.sock], [], [], 0.001)
                now = time.monotonic()
                for msg, addr in self.link.recv(now):
                    self.server.handle(msg, addr, now)
                self.server.tick(now)
        except BaseException as e:  # noqa: BLE001 - reported by close()
            self.errors.append(e)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2.0)
        self.link.close()
        assert not self.errors, self.errors


class Client:
    """The ground station side: a second UdpLink (sysid 255) talking to the firmware."""

    def __init__(self, fw: Firmware) -> None:
        self.link = UdpLink(("127.0.0.1", 0), remote=fw.link.address, sysid=255, compid=190)

    def send(self, msg) -> None:
        assert self.link.send(msg)

    def collect(self, until: Callable[[list], bool], timeout: float = 3.0) -> list:
        out: list = []
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            select.select([self.link.sock], [], [], 0.01)
            out += [m for m, _ in self.link.recv()]
            if until(out):
                return out
        raise AssertionError(f"timed out; got {[m.get_type() for m in out]}")

    def exchange(self, msg) -> list:
        """Send ``msg`` then a read of SENTINEL; return everything answered before the
        sentinel's PARAM_VALUE (the server answers in order)."""
        self.send(msg)
        self.send(pread(SENTINEL))

        def done(out: list) -> bool:
            return any(m.get_type() == "PARAM_VALUE" and m.param_id == SENTINEL for m in out)

        out = self.collect(done)
        i = next(i for i, m in enumerate(out)
                 if m.get_type() == "PARAM_VALUE" and m.param_id == SENTINEL)
        return out[:i]

    def close(self) -> None:
        self.link.close()


@pytest.fixture
def fw(tmp_path: Path) -> Iterator[Firmware]:
    f = Firmware(tmp_path / "store" / "params.params")
    yield f
    f.close()


@pytest.fixture
def client(fw: Firmware) -> Iterator[Client]:
    c = Client(fw)
    yield c
    c.close()


def expected_value(name: str) -> float:
    p = P.BY_NAME[name]
    return int(p.default) if p.kind == "i" else f32(p.default)


# -- list ------------------------------------------------------------------------------------
def full_list(client: Client) -> list:
    client.send(plist())
    return client.collect(lambda out: len(values_of(out)) >= COUNT)


def test_list_over_udp_has_every_index_once(client: Client) -> None:
    msgs = values_of(full_list(client))
    assert sorted(m.param_index for m in msgs) == list(range(COUNT))
    assert all(m.param_count == COUNT for m in msgs)
    for m in msgs:
        p = P.PARAMS[m.param_index]
        assert m.param_id == p.name
        assert m.param_type == ptype(p.name)
        assert decoded_value(m) == expected_value(p.name)


def test_two_clients_list_at_once(fw: Firmware, client: Client) -> None:
    other = Client(fw)
    try:
        client.send(plist())
        other.send(plist(0, 0))  # broadcast target
        for c in (client, other):
            msgs = values_of(c.collect(lambda out: len(values_of(out)) >= COUNT))
            assert sorted(m.param_index for m in msgs) == list(range(COUNT))
    finally:
        other.close()


def test_list_is_paced_by_tick() -> None:
    s, rec = server(burst=10, interval=0.002)
    assert s.handle(plist(), "A", 0.0)
    assert rec.sent == []  # nothing goes out before tick
    per_tick, now = [], 0.0
    while s.streaming():
        rec.clear()
        n = s.tick(now)
        assert n == len(rec.sent) <= 10
        per_tick.append(n)
        assert s.tick(now + 0.001) == 0  # within the interval: nothing more
        now += 0.002
    assert sum(per_tick) == COUNT and max(per_tick) == 10 and len(per_tick) >= COUNT // 10


def test_list_restart_and_concurrent_addresses() -> None:
    s, rec = server(burst=4, interval=0.0)
    s.handle(plist(), "A", 0.0)
    for k in range(5):
        s.tick(k)
    rec.clear()
    s.handle(plist(), "A", 5.0)  # restart from index 0
    s.handle(plist(0, 0), "B", 5.0)
    now = 6.0
    while s.streaming():
        before = len(rec.sent)
        s.tick(now)
        assert len(rec.sent) - before <= 4
        now += 1.0
    for addr in ("A", "B"):
        idx = [m.param_index for m in rec.msgs(addr)]
        assert idx == list(range(COUNT))


def test_requests_for_other_targets_are_not_handled() -> None:
    s, rec = server()
    assert not s.handle(plist(2, 1), "A", 0.0)
    assert not s.handle(plist(1, 5), "A", 0.0)
    assert not s.handle(pread("MAN_C1", ts=3), "A", 0.0)
    assert not s.handle(pset("MAN_C1", 0.3, REAL32, tc=42), "A", 0.0)
    assert not s.handle(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), "A", 0.0)
    assert not s.streaming() and rec.sent == [] and s.get("MAN_C1") == f32(0.25)
    assert s.handle(plist(0, 0), "A", 0.0) and s.handle(plist(1, 0), "A", 0.0)
    assert s.handle(pread("MAN_C1", tc=0), "A", 0.0)


# -- read ------------------------------------------------------------------------------------
def test_read_by_name_index_and_unknown(client: Client) -> None:
    out = client.exchange(pread("MAN_C2"))
    (m,) = out
    assert (m.param_id, m.param_index, m.param_count) == ("MAN_C2", INDEX["MAN_C2"], COUNT)
    assert m.param_value == f32(0.8) and m.param_type == REAL32

    out = client.exchange(pread(b"IGNORED", INDEX["SPD_MODE"]))
    (m,) = out
    assert m.param_id == "SPD_MODE" and m.param_type == INT32 and decoded_value(m) == 1

    out = client.exchange(pread("NO_SUCH_PARAM"))
    assert values_of(out) == [] and statustexts(out) == ["unknown parameter NO_SUCH_PARAM"]
    out = client.exchange(pread(b"", COUNT + 7))
    assert values_of(out) == [] and statustexts(out) == [f"unknown parameter index {COUNT + 7}"]


def test_read_16_char_name_without_nul() -> None:
    s, rec = server()
    assert s.handle(through_wire(pread(b"ABCDEFGHIJKLMNOP")), "A", 0.0)
    assert statustexts(rec.msgs()) == ["unknown parameter ABCDEFGHIJKLMNOP"]
    rec.clear()
    s.handle(through_wire(pread(b"MAN_C1" + b"\0" * 10)), "A", 0.0)
    assert [m.param_id for m in rec.msgs()] == ["MAN_C1"]


# -- set -------------------------------------------------------------------------------------
def test_set_accepted_echoes_and_persists(fw: Firmware, client: Client) -> None:
    out = client.exchange(pset("MAN_C1", 0.3, REAL32))
    (m,) = out  # the echo, and no STATUSTEXT
    assert m.param_id == "MAN_C1" and m.param_index == INDEX["MAN_C1"]
    assert m.param_value == f32(0.3) and m.param_type == REAL32
    assert fw.server.get("MAN_C1") == f32(0.3)
    assert fw.changes and fw.changes[-1]["MAN_C1"] == f32(0.3)
    stored = read_params(fw.server.store_path)
    assert stored["MAN_C1"] == f32(0.3)
    assert stored == fw.server.values
    text = fw.server.store_path.read_text()
    assert text.startswith("# Onboard parameters for Vehicle 1\n#\n# Stack: PX4 Pro\n")
    assert f"1\t1\tMAN_C1\t{f32(0.3)!r}\t9\n" in text
    assert "1\t1\tSPD_MODE\t1\t6\n" in text


REFUSALS = [
    ("MAN_C1", 99.0, REAL32, "MAN_C1: 99 is outside [0.001, 50]"),
    ("MAN_C1", math.nan, REAL32, "MAN_C1: nan is not a finite number"),
    ("MAN_C1", math.inf, REAL32, "MAN_C1: inf is not a finite number"),
    ("MAN_C1", -math.inf, REAL32, "MAN_C1: -inf is not a finite number"),
    ("MAN_C1", int32_to_wire(1), INT32,
     "MAN_C1: param_type INT32 refused, the parameter is REAL32"),
    ("SPD_MODE", 0.0, REAL32, "SPD_MODE: param_type REAL32 refused, the parameter is INT32"),
    ("SPD_MODE", int32_to_wire(7), INT32, "SPD_MODE: 7 is outside [0, 1]"),
    ("SPD_MODE", 0.0, 200, "SPD_MODE: param_type type 200 refused, the parameter is INT32"),
    ("LIM_KHAT_MIN", 25.0, REAL32, "LIM_KHAT_MIN=25.0 must be below LIM_KHAT_MAX=20.0"),
    ("LIM_KHAT_MAX", f32(0.02), REAL32, "must be below LIM_KHAT_MAX"),
    ("LIM_THR_MAX", 0.0, REAL32, "LIM_THR_MIN=0.0 must be below LIM_THR_MAX=0.0"),
]


@pytest.mark.parametrize("name,value,typ,reason", REFUSALS)
def test_set_refused_echoes_old_value(fw: Firmware, client: Client, name: str, value: float,
                                      typ: int, reason: str) -> None:
    before = fw.server.values
    out = client.exchange(pset(name, value, typ))
    (m,) = values_of(out)
    assert m.param_id == name and m.param_index == INDEX[name] and m.param_type == ptype(name)
    assert decoded_value(m) == before[name]
    (text,) = statustexts(out)
    assert reason in text
    assert fw.server.values == before and fw.changes == []
    assert not fw.server.store_path.exists()


def test_set_unknown_name_gets_statustext_only(client: Client) -> None:
    out = client.exchange(pset("NO_SUCH_PARAM", 1.0, REAL32))
    assert values_of(out) == []
    assert statustexts(out) == ["unknown parameter NO_SUCH_PARAM"]


def test_path_whose_tangent_vanishes_is_refused(fw: Firmware, client: Client) -> None:
    # without z's atan term the path is (cos 0.1rho, 2 sin 0.1rho, 1): tangent never vanishes
    (m,) = client.exchange(pset("PTH_Z1_F", wire("PTH_Z1_F", 0), INT32))
    assert decoded_value(m) == 0 and fw.server.get("PTH_Z1_F") == 0
    # without y's too only x = cos(0.1 rho) remains: its tangent vanishes at rho = 0
    out = client.exchange(pset("PTH_Y1_F", wire("PTH_Y1_F", 0), INT32))
    (m,) = values_of(out)
    assert decoded_value(m) == P.FUNCTION_CODES["sin"] and fw.server.get("PTH_Y1_F") == 2
    (text,) = statustexts(out)  # longer than one STATUSTEXT: sent in chunks
    assert text.startswith("PTH_Y1_F: |r_d^rho| may fall to 0 (near rho=0)")
    assert "speed mode" in text
    # in rate mode v_s does not divide by |r_d^rho|: the same path is accepted
    (m,) = client.exchange(pset("SPD_MODE", wire("SPD_MODE", 0), INT32))
    (m,) = client.exchange(pset("PTH_Y1_F", wire("PTH_Y1_F", 0), INT32))
    assert decoded_value(m) == 0
    # ...and going back to speed mode is refused
    out = client.exchange(pset("SPD_MODE", wire("SPD_MODE", 1), INT32))
    assert decoded_value(values_of(out)[0]) == 0 and "|r_d^rho|" in statustexts(out)[0]


def test_int32_bytewise_round_trip(fw: Firmware, client: Client) -> None:
    (m,) = client.exchange(pset("SPD_MODE", int32_to_wire(0), INT32))
    assert m.param_type == INT32
    assert struct.pack("<f", m.param_value) == struct.pack("<i", 0)
    (m,) = client.exchange(pset("PTH_X2_F", int32_to_wire(5), INT32))
    assert struct.pack("<f", m.param_value) == struct.pack("<i", 5)  # a float32 denormal
    assert m.param_value != 5.0
    (m,) = client.exchange(pread("PTH_X2_F"))
    assert wire_to_int32(m.param_value) == 5
    assert fw.server.get("PTH_X2_F") == 5 and type(fw.server.get("PTH_X2_F")) is int
    assert read_params(fw.server.store_path)["PTH_X2_F"] == 5


def test_set_same_value_again_is_accepted_even_when_locked() -> None:
    s, rec = server()
    s.locked = lambda name: "maneuver in progress" if name.startswith("PTH_") else None
    s.handle(pset("PTH_X1_A", 2.0, REAL32), "A", 0.0)
    (m,) = rec.msgs()[:1]
    assert m.param_value == 1.0
    assert statustexts(rec.msgs()) == ["PTH_X1_A: maneuver in progress"]
    rec.clear()
    s.handle(pset("PTH_X1_A", 1.0, REAL32), "A", 0.0)  # unchanged: a retransmission
    assert [m.get_type() for m in rec.msgs()] == ["PARAM_VALUE"]
    rec.clear()
    s.handle(pset("MAN_C1", 0.5, REAL32), "A", 0.0)
    assert [m.get_type() for m in rec.msgs()] == ["PARAM_VALUE"] and s.get("MAN_C1") == 0.5


def test_float32_rounding_at_the_bounds() -> None:
    s, _ = server()
    hi = P.BY_NAME["LIM_TILT"].hi  # 89 deg: its float32 lies just above the double
    assert f32(hi) > hi
    assert s.set("LIM_TILT", hi) is None and s.get("LIM_TILT") == f32(hi)
    assert s.set("MAN_C1", 1e-3) is None and s.get("MAN_C1") == f32(1e-3)
    assert s.set("MAN_C1", 1e300) is not None  # beyond float32


# -- persistence -----------------------------------------------------------------------------
def test_values_survive_a_restart(tmp_path: Path) -> None:
    s, _ = server(tmp_path)
    s.handle(pset("MAN_C2", 1.25, REAL32), "A", 0.0)
    s.handle(pset("SPD_MODE", int32_to_wire(0), INT32), "A", 0.0)
    s2, _ = server(tmp_path)
    assert s2.warnings == []
    assert s2.get("MAN_C2") == 1.25 and s2.get("SPD_MODE") == 0
    assert s2.values == s.values


def test_corrupt_store_keeps_defaults(tmp_path: Path) -> None:
    path = tmp_path / "params.params"
    defaults = server()[0].values
    for data in (b"1\t1\tMAN_C1\tbanana\t9\n", b"\xff\xfe\x00garbage", b"MAN_C1 0.3\n"):
        path.write_bytes(data)
        s, _ = server(tmp_path)
        assert s.values == defaults
        assert len(s.warnings) == 1 and f"{path}:1:" in s.warnings[0]


def test_store_skips_bad_entries_and_rejects_an_invalid_table(tmp_path: Path) -> None:
    path = tmp_path / "params.params"
    write_params(path, {"MAN_C1": 0.5, "NOT_A_PARAM": 1.0, "MAN_C2": 999.0, "SPD_MODE": 0})
    s, _ = server(tmp_path)
    assert s.get("MAN_C1") == 0.5 and s.get("SPD_MODE") == 0 and s.get("MAN_C2") == f32(0.8)
    assert len(s.warnings) == 2
    assert "NOT_A_PARAM" in s.warnings[0] and "MAN_C2: 999 is outside" in s.warnings[1]
    path.write_text("1\t1\tSPD_MODE\t1\t9\n")  # wrong type for an INT32 parameter
    s, _ = server(tmp_path)
    assert s.get("SPD_MODE") == 1 and "expected INT32" in s.warnings[0]
    write_params(path, {"MAN_C1": 0.5, "LIM_KHAT_MIN": 30.0})  # each fine, together not
    s, _ = server(tmp_path)
    assert s.get("MAN_C1") == f32(0.25) and s.get("LIM_KHAT_MIN") == f32(0.02)
    assert "rejected as a whole" in s.warnings[-1]


# -- robustness ------------------------------------------------------------------------------
@pytest.mark.parametrize("pid", [b"ABCDEFGHIJKLMNOP", b"", b"\xff\xfe\x80MAN_C1", b"\0MAN_C1",
                                 b"MAN_C1\xff", b" MAN_C1"])
def test_garbage_ids_are_handled(pid: bytes) -> None:
    s, rec = server()
    before = s.values
    assert s.handle(through_wire(pset(pid, 1.0, REAL32)), "A", 0.0)
    assert s.handle(through_wire(pread(pid)), "A", 0.0)
    assert s.values == before and s.warnings == []
    assert values_of(rec.msgs()) == []
    assert len(statustexts(rec.msgs())) == 2


names = st.one_of(st.binary(max_size=16),
                  st.sampled_from([p.name.encode() for p in P.PARAMS]))


@settings(max_examples=150, deadline=None)
@given(pid=names, value=st.floats(width=32), typ=st.integers(0, 255),
       index=st.integers(-32768, 32767), ts=st.sampled_from([0, 1, 2]),
       tc=st.sampled_from([0, 1, 7]))
def test_handle_never_raises(pid: bytes, value: float, typ: int, index: int, ts: int,
                             tc: int) -> None:
    s, rec = server()
    for msg in (pset(pid, value, typ, ts, tc), pread(pid, index, ts, tc), plist(ts, tc)):
        assert s.handle(through_wire(msg), "A", 0.0) in (True, False)
    s.tick(0.0)
    assert s.warnings == []
    assert s.set("MAN_C1", 0.5) is None  # still serving


def test_long_statustext_is_chunked() -> None:
    (one,) = statustext_messages(4, "x" * 50)
    assert one.id == 0 and one.text == "x" * 50
    two = statustext_messages(4, "y" * 51, 9)
    assert [(m.id, m.chunk_seq, len(m.text)) for m in two] == [(9, 0, 50), (9, 1, 1)]
    three = statustext_messages(4, "z" * 100, 9)
    assert [len(m.text) for m in three] == [50, 50, 0]
    assert statustexts([through_wire(m) for m in three]) == ["z" * 100]


# -- the .params file ------------------------------------------------------------------------
def _value_strategy(p: P.ParamDef):
    if p.kind == "i":
        return st.integers(-(2**31), 2**31 - 1)
    return st.floats(width=32, allow_nan=False, allow_infinity=False)


param_dicts = st.lists(st.sampled_from(P.PARAMS), unique=True, max_size=20).flatmap(
    lambda ps: st.fixed_dictionaries({p.name: _value_strategy(p) for p in ps}))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(values=param_dicts,
       extra=st.dictionaries(st.from_regex(r"[A-Z][A-Z0-9_]{0,15}", fullmatch=True),
                             st.floats(width=32, allow_nan=False, allow_infinity=False),
                             max_size=3))
def test_params_file_round_trip(tmp_path_factory: pytest.TempPathFactory,
                                values: dict[str, float], extra: dict[str, float]) -> None:
    values = {**{k: v for k, v in extra.items() if k not in P.BY_NAME}, **values}
    path = tmp_path_factory.mktemp("rt") / "x.params"
    write_params(path, values, sysid=7, compid=3)
    back = read_params(path)
    assert back == values
    assert all(type(back[k]) is type(v) or P.BY_NAME.get(k) is None for k, v in values.items())
    assert list(path.parent.iterdir()) == [path]  # no temporary file left behind


def test_params_file_header_as_qgc_writes_it() -> None:
    lines = format_params({"MAN_C1": f32(0.25), "SPD_MODE": 1}).splitlines()
    assert lines[:4] == ["# Onboard parameters for Vehicle 1", "#", "# Stack: PX4 Pro",
                         "# Vehicle: Multi-Rotor"]
    assert lines[4].startswith("# Version: ")
    assert lines[5:] == ["#", "# MAV ID  COMPONENT ID  PARAM NAME  VALUE (TYPE)",
                         "1\t1\tMAN_C1\t0.25\t9", "1\t1\tSPD_MODE\t1\t6"]


@pytest.mark.parametrize("line,reason", [
    ("1\t1\tMAN_C1\t0.3", "expected 5 tab-separated fields"),
    ("1\t1\tMAN_C1\t0.3\t9\t0", "expected 5 tab-separated fields"),
    ("1 1 MAN_C1 0.3 9", "expected 5 tab-separated fields"),
    ("1\t1\tMAN_C1\tabc\t9", "value 'abc' is not a number"),
    ("1\t1\tMAN_C1\tnan\t9", "not a finite number"),
    ("1\t1\tMAN_C1\t0.3\t42", "unknown type 42"),
    ("1\t1\tMAN_C1\t0.3\tREAL32", "type 'REAL32' is not an integer"),
    ("1\t1\tSPD_MODE\t0.5\t6", "is not an integer but the type is INT32"),
    ("x\t1\tMAN_C1\t0.3\t9", "sysid 'x' is not an integer"),
    ("1\t1\t\t0.3\t9", "empty parameter name"),
    ("1\t1\tABCDEFGHIJKLMNOPQ\t0.3\t9", "longer than 16 characters"),
    ("1\t1\tMAN_C2\t0.5\t9", "MAN_C2 given twice (first on line 3)"),
])
def test_params_file_malformed_lines(tmp_path: Path, line: str, reason: str) -> None:
    path = tmp_path / "bad.params"
    path.write_text(f"# header\n\n1\t1\tMAN_C2\t0.5\t9\n{line}\n")
    with pytest.raises(ValueError) as e:
        read_params(path)
    assert str(e.value).startswith(f"{path}:4: ")
    assert reason in str(e.value)


def test_params_file_crlf_comments_and_unknown_names(tmp_path: Path) -> None:
    path = tmp_path / "qgc.params"
    path.write_bytes(b"# Onboard parameters for Vehicle 1\r\n#\r\n1\t1\tMAN_C1\t0.300000011920929"
                     b"\t9\r\n1\t1\tFOREIGN_PARAM\t3\t6\r\n")
    values = read_params(path)
    assert values == {"MAN_C1": 0.300000011920929, "FOREIGN_PARAM": 3}  # as written
    assert f32(values["MAN_C1"]) == f32(0.3)


def test_write_params_refuses_what_it_cannot_write(tmp_path: Path) -> None:
    for bad in ({"MAN_C1": math.nan}, {"SPD_MODE": 0.5}, {"WAY_TOO_LONG_A_NAME": 1.0},
                {"HAS SPACE": 1.0}):
        with pytest.raises(ValueError):
            write_params(tmp_path / "w.params", bad)
    assert list(tmp_path.iterdir()) == []
