"""The MAVLink parameter protocol (fcu.modules.gcs.param_server) over real UDP sockets on
127.0.0.1 with pymavlink-encoded MAVLink 2 frames: a ParamServer on a UdpLink pumped by a
background thread, and a ground-station client on a second UdpLink. The server with a recording
send() and the .params file format: tests/unit/test_param_server.py."""

from __future__ import annotations

import math
import select
import struct
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from fcu import params as P
from fcu.mavlink.link import UdpLink
from fcu.mavlink.params_file import read_params
from fcu.mavlink.text import f32, int32_to_wire, wire_to_int32
from fcu.modules.gcs.param_server import ParamServer
from fcu.modules.navigator.param_path import table_problem
from tests.harness.params import (
    COUNT,
    INDEX,
    INT32,
    REAL32,
    decoded_value,
    plist,
    pread,
    pset,
    ptype,
    statustexts,
    values_of,
    wire,
)

SENTINEL = "MAN_KAPPA3"  # read after a request to know its answers are complete; never set here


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
