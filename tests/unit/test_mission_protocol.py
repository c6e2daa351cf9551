"""The MAVLink mission protocol: the firmware side (fcu.modules.gcs.mission_server) and the ground
station
side (groundstation.client.mission). Unit tests drive a MissionServer with a recording send()
and a hand-held clock; end-to-end tests run it on a UdpLink pumped by a background thread and
talk to it over real UDP on 127.0.0.1, with a VehicleClient or a hand-driven pymavlink link."""

from __future__ import annotations

import math
import queue
import select
import socket
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from fcu.mavlink.link import UdpLink
from fcu.mavlink.mission_item import MissionItem
from fcu.modules.gcs.mission_server import MissionServer
from groundstation.client.mission import clear_mission, download_mission, upload_mission
from groundstation.client.vehicle import ClientError, VehicleClient

M = mavlink
ENU, NED, GLOBAL_INT = M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_GLOBAL_INT
WP, SPEED = M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_DO_CHANGE_SPEED
FAST = {"item_timeout": 0.1, "retries": 3}  # server timeouts for the tests that wait them out


def validate(items: list[MissionItem]) -> str | tuple[int, str] | None:
    """The test firmware's mission check: local frames only, at least two waypoints."""
    for i in items:
        if i.command == WP and not i.is_local:
            return (M.MAV_MISSION_UNSUPPORTED_FRAME,
                    f"item {i.seq}: frame {i.frame} is not LOCAL_ENU or LOCAL_NED")
    n = sum(i.command == WP for i in items)
    if n < 2:
        return f"a mission needs at least 2 NAV_WAYPOINT items, got {n}"
    return None


def speed(seq: int, mps: float) -> MissionItem:
    return MissionItem(seq, M.MAV_FRAME_MISSION, SPEED, 0, 1, 1.0, mps, -1.0, 0.0, 0, 0, 0.0)


def mission_a() -> list[MissionItem]:
    """ENU and NED waypoints and a DO_CHANGE_SPEED; awkward values on every field."""
    return [
        MissionItem(0, ENU, WP, 1, 1, 0.5, 0.25, 0.0, math.pi, 123_456, -987_654, 10.1),
        speed(1, 3.3),
        MissionItem(2, ENU, WP, 0, 1, 0.0, 1.5, 0.0, -1.25, -2**31, 2**31 - 1, -0.001),
        MissionItem.waypoint(3, east=5.0, north=-7.25, up=2.5, frame=NED, yaw=0.0),
    ]


def mission_b() -> list[MissionItem]:
    return [MissionItem.waypoint(i, east=float(i), north=2.0 * i, up=3.0) for i in range(3)]


# -- unit level ------------------------------------------------------------------------------
class Recorder:
    """A fake send()/broadcast()/notify(): records what was sent."""

    def __init__(self) -> None:
        self.sent: list[tuple[Any, Any]] = []
        self.broadcast: list[Any] = []
        self.commits: list[list[MissionItem]] = []

    def __call__(self, msg: Any, addr: Any) -> None:
        self.sent.append((msg, addr))

    def types(self) -> list[str]:
        return [m.get_type() for m, _ in self.sent]

    def take(self) -> list[Any]:
        out = [m for m, _ in self.sent]
        self.sent.clear()
        return out


def unit_server(**kw: Any) -> tuple[MissionServer, Recorder]:
    rec = Recorder()
    srv = MissionServer(1, 1, rec, kw.pop("validate", validate), rec.commits.append,
                        broadcast=rec.broadcast.append, **kw)
    return srv, rec


GCS = ("127.0.0.1", 5555)
OTHER = ("127.0.0.1", 6666)


def acks(msgs: list[Any]) -> list[int]:
    return [m.type for m in msgs if m.get_type() == "MISSION_ACK"]


def requested(msgs: list[Any]) -> list[int]:
    return [m.seq for m in msgs if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST")]


def upload_direct(srv: MissionServer, items: list[MissionItem], addr: Any = GCS,
                  now: float = 0.0) -> None:
    srv.handle(M.MAVLink_mission_count_message(1, 1, len(items)), addr, now)
    for i in items:
        srv.handle(i.to_msg(1, 1), addr, now)


def test_mission_item_positions_and_wire_rounding() -> None:
    a = MissionItem(0, ENU, WP, x=12_345, y=-50_000, z=2.5)
    assert a.enu() == (1.2345, -5.0, 2.5)
    b = MissionItem(0, NED, WP, x=-50_000, y=12_345, z=-2.5)  # north, east, down
    assert b.enu() == (1.2345, -5.0, 2.5)
    w = MissionItem.waypoint(3, 1.2345, -5.0, 2.5, frame=NED)
    assert (w.x, w.y, w.z, w.frame, w.command, w.seq) == (-50_000, 12_345, -2.5, NED, WP, 3)
    assert MissionItem(0, ENU, WP, param1=0.1).param1 == 0.10000000149011612  # float32
    with pytest.raises(ValueError):
        MissionItem(0, GLOBAL_INT, WP, x=473_977_418, y=85_455_939).enu()
    for bad in ({"x": 2**31}, {"seq": -1}, {"frame": 256}, {"command": 1.5}, {"z": "1"},
                {"current": True}):
        with pytest.raises(ValueError):
            MissionItem(**{"seq": 0, "frame": ENU, "command": WP, **bad})
    with pytest.raises(ValueError):
        MissionItem.waypoint(0, 1e6, 0.0, 0.0)  # 1e10 does not fit an int32
    assert MissionItem.coerce({"frame": ENU, "command": WP, "x": 7}, seq=4) == MissionItem(
        4, ENU, WP, x=7)
    with pytest.raises(ValueError):
        MissionItem.coerce({"frame": ENU, "command": WP, "colour": 1}, seq=0)
    msg = a.to_msg(1, 1)
    assert MissionItem.coerce(msg.to_dict()) == MissionItem.coerce(msg) == a


def test_upload_in_order_commits_atomically_and_acks_accepted() -> None:
    srv, rec = unit_server()
    items = mission_b()
    srv.handle(M.MAVLink_mission_count_message(1, 1, 3), GCS, 0.0)
    assert requested(rec.take()) == [0]
    srv.handle(items[0].to_msg(1, 1), GCS, 0.01)
    assert requested(rec.take()) == [1]
    srv.handle(items[2].to_msg(1, 1), GCS, 0.02)  # out of sequence: dropped, 1 re-requested
    assert requested(rec.take()) == [1]
    srv.handle(items[0].to_msg(1, 1), GCS, 0.03)  # a duplicate of the previous: nothing
    assert rec.take() == []
    assert srv.items == [] and srv.uploading()
    srv.handle(items[1].to_msg(1, 1), GCS, 0.04)
    srv.handle(items[2].to_msg(1, 1), GCS, 0.05)
    assert acks(rec.take()) == [M.MAV_MISSION_ACCEPTED]
    assert srv.items == items and rec.commits == [items] and not srv.uploading()
    assert rec.broadcast[-1].get_type() == "MISSION_CURRENT"
    assert (rec.broadcast[-1].total, rec.broadcast[-1].mission_state) == (
        3, M.MISSION_STATE_NOT_STARTED)
    srv.handle(items[2].to_msg(1, 1), GCS, 0.5)  # the last item again (our ACK was lost)
    assert acks(rec.take()) == [M.MAV_MISSION_ACCEPTED] and len(rec.commits) == 1


def test_upload_retries_then_cancels_keeping_the_old_mission() -> None:
    srv, rec = unit_server(item_timeout=0.25, retries=5)
    upload_direct(srv, mission_b())
    rec.take()
    srv.handle(M.MAVLink_mission_count_message(1, 1, 4), GCS, 10.0)
    srv.handle(mission_a()[0].to_msg(1, 1), GCS, 10.1)
    assert requested(rec.take()) == [0, 1]
    srv.tick(10.3)  # 0.2 s after the request: not yet
    assert rec.take() == []
    t = 10.1
    for _ in range(5):
        t += 0.25
        srv.tick(t)
        assert requested(rec.take()) == [1]
    srv.tick(t + 0.249)
    assert rec.take() == []
    srv.tick(t + 0.25)
    out = rec.take()
    assert acks(out) == [M.MAV_MISSION_OPERATION_CANCELLED]
    assert "timed out" in srv.notices[-1] and "no item 1 of 4" in srv.notices[-1]
    assert any(m.get_type() == "STATUSTEXT" for m in out)  # no notify(): STATUSTEXT to the GCS
    assert srv.items == mission_b() and not srv.uploading()
    srv.handle(mission_a()[1].to_msg(1, 1), GCS, t + 1)  # a late item: ignored
    assert rec.take() == []


def test_restart_denied_newcomer_and_gcs_cancel() -> None:
    srv, rec = unit_server()
    srv.handle(M.MAVLink_mission_count_message(1, 1, 3), GCS, 0.0)
    srv.handle(mission_b()[0].to_msg(1, 1), GCS, 0.0)
    rec.take()
    srv.handle(M.MAVLink_mission_count_message(1, 1, 2), OTHER, 0.1)
    out = [(m, a) for m, a in rec.sent]
    rec.take()
    assert [(m.type, a) for m, a in out if m.get_type() == "MISSION_ACK"] == [
        (M.MAV_MISSION_DENIED, OTHER)]
    srv.handle(M.MAVLink_mission_clear_all_message(1, 1), OTHER, 0.1)
    assert acks(rec.take()) == [M.MAV_MISSION_DENIED]
    srv.handle(M.MAVLink_mission_count_message(1, 1, 2), GCS, 0.2)  # same GCS: restart
    assert requested(rec.take()) == [0]
    srv.handle(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_OPERATION_CANCELLED), GCS, 0.3)
    assert not srv.uploading() and "cancelled" in srv.notices[-1]
    assert {m.get_type() for m in rec.take()} == {"STATUSTEXT"}  # the notice, nothing else
    srv.tick(10.0)
    assert rec.take() == [] and srv.items == []


def test_count_zero_and_clear_all_clear_and_ack() -> None:
    srv, rec = unit_server()
    upload_direct(srv, mission_b())
    rec.take()
    srv.handle(M.MAVLink_mission_count_message(1, 1, 0), GCS, 1.0)
    assert acks(rec.take()) == [M.MAV_MISSION_ACCEPTED] and srv.items == []
    assert rec.commits[-1] == []
    m = srv.mission_current()
    assert (m.seq, m.total, m.mission_state) == (0, 65535, M.MISSION_STATE_NO_MISSION)
    upload_direct(srv, mission_b())
    srv.handle(M.MAVLink_mission_clear_all_message(0, 0, M.MAV_MISSION_TYPE_ALL), GCS, 2.0)
    assert acks(rec.take())[-1] == M.MAV_MISSION_ACCEPTED and srv.items == []


def test_refusals_name_the_reason_and_keep_the_old_mission() -> None:
    srv, rec = unit_server()
    upload_direct(srv, mission_b())
    rec.take()
    upload_direct(srv, mission_b()[:1])
    out = rec.take()
    assert acks(out) == [M.MAV_MISSION_INVALID]
    text = "".join(m.text for m in out if m.get_type() == "STATUSTEXT")  # (2 chunks)
    assert text == "mission refused: a mission needs at least 2 NAV_WAYPOINT items, got 1"
    assert out.index(next(m for m in out if m.get_type() == "STATUSTEXT")) < out.index(
        next(m for m in out if m.get_type() == "MISSION_ACK"))  # the reason comes first
    glob = [*mission_b(), MissionItem(3, GLOBAL_INT, WP, x=473_977_418, y=85_455_939, z=5.0)]
    upload_direct(srv, glob)
    assert acks(rec.take()) == [M.MAV_MISSION_UNSUPPORTED_FRAME]

    def broken(items: list[MissionItem]) -> None:
        raise RuntimeError("validator bug")

    srv.validate = broken
    upload_direct(srv, mission_a())
    assert acks(rec.take()) == [M.MAV_MISSION_ERROR]
    srv.validate = validate

    def refuse_commit(items: list[MissionItem]) -> None:
        raise OSError("disk full")

    srv.on_commit = refuse_commit
    upload_direct(srv, mission_a())
    assert acks(rec.take()) == [M.MAV_MISSION_ERROR] and "disk full" in srv.notices[-1]
    assert srv.items == mission_b() and srv.mission_current().total == 3


def test_notify_hook_other_mission_types_and_caps() -> None:
    notes: list[str] = []
    srv, rec = unit_server(notify=notes.append, max_items=500)
    srv.handle(M.MAVLink_mission_count_message(1, 1, 501), GCS, 0.0)
    assert acks(rec.take()) == [M.MAV_MISSION_NO_SPACE] and "at most 500" in notes[-1]
    srv.handle(M.MAVLink_mission_count_message(1, 1, 65535), GCS, 0.0)
    assert acks(rec.take()) == [M.MAV_MISSION_NO_SPACE] and not srv.uploading()
    for msg in (M.MAVLink_mission_count_message(1, 1, 2, M.MAV_MISSION_TYPE_FENCE),
                M.MAVLink_mission_request_list_message(1, 1, M.MAV_MISSION_TYPE_RALLY),
                M.MAVLink_mission_request_int_message(1, 1, 0, M.MAV_MISSION_TYPE_FENCE),
                M.MAVLink_mission_clear_all_message(1, 1, M.MAV_MISSION_TYPE_RALLY)):
        assert srv.handle(msg, GCS, 0.0)
        out = rec.take()
        assert [(m.type, m.mission_type) for m in out] == [
            (M.MAV_MISSION_UNSUPPORTED, msg.mission_type)]
    assert not srv.handle(M.MAVLink_mission_count_message(2, 1, 2), GCS, 0.0)  # not for us
    assert not srv.handle(M.MAVLink_mission_request_list_message(1, 7), GCS, 0.0)
    assert rec.take() == [] and len(notes) == 2


def test_legacy_mission_item_upload_is_scaled_and_answered_with_legacy_requests() -> None:
    srv, rec = unit_server()
    srv.handle(M.MAVLink_mission_count_message(1, 1, 2), GCS, 0.0)
    rec.take()
    for seq, (e, n) in enumerate(((1.5, -2.25), (3.0, 4.0))):
        srv.handle(M.MAVLink_mission_item_message(1, 1, seq, ENU, WP, 0, 1, 0, 0, 0, 0, e, n,
                                                  7.5), GCS, 0.0)
    out = rec.take()
    assert [m.get_type() for m in out] == ["MISSION_REQUEST", "MISSION_ACK"]
    assert [i.enu() for i in srv.items] == [(1.5, -2.25, 7.5), (3.0, 4.0, 7.5)]
    srv.handle(M.MAVLink_mission_count_message(1, 1, 2), GCS, 0.0)
    srv.handle(M.MAVLink_mission_item_message(1, 1, 0, ENU, WP, 0, 1, 0, 0, 0, 0, math.nan, 0,
                                              0), GCS, 0.0)
    assert acks(rec.take()) == [M.MAV_MISSION_INVALID_PARAM5_X]
    assert len(srv.items) == 2


def test_download_answers_requests_in_any_order_from_a_snapshot() -> None:
    srv, rec = unit_server()
    upload_direct(srv, mission_a())
    rec.take()
    srv.handle(M.MAVLink_mission_request_list_message(1, 1), GCS, 1.0)
    (count,) = rec.take()
    assert (count.get_type(), count.count, count.mission_type) == ("MISSION_COUNT", 4, 0)
    upload_direct(srv, mission_b(), addr=OTHER, now=1.1)  # changes under the download
    rec.take()
    for seq in (3, 0, 2, 1, 1):
        srv.handle(M.MAVLink_mission_request_message(1, 1, seq), GCS, 1.2)
    got = rec.take()
    assert [m.get_type() for m in got] == ["MISSION_ITEM_INT"] * 5
    assert [MissionItem.from_msg(m) for m in got] == [mission_a()[s] for s in (3, 0, 2, 1, 1)]
    srv.handle(M.MAVLink_mission_ack_message(1, 1, 0), GCS, 1.3)  # the end: snapshot gone
    srv.handle(M.MAVLink_mission_request_int_message(1, 1, 2), GCS, 1.4)
    assert MissionItem.from_msg(rec.take()[0]) == mission_b()[2]
    srv.handle(M.MAVLink_mission_request_int_message(1, 1, 65535), GCS, 1.5)
    assert acks(rec.take()) == [M.MAV_MISSION_INVALID_SEQUENCE]


def test_current_reached_and_state() -> None:
    srv, rec = unit_server()
    assert not srv.set_current(0)  # no mission
    assert "cannot set current item 0" in srv.notices[-1]
    assert rec.broadcast[-1].get_type() == "STATUSTEXT"  # failure: broadcast STATUSTEXT
    upload_direct(srv, mission_b())
    assert srv.set_current(1, M.MISSION_STATE_ACTIVE)
    m = rec.broadcast[-1]
    assert (m.get_type(), m.seq, m.total, m.mission_state) == (
        "MISSION_CURRENT", 1, 3, M.MISSION_STATE_ACTIVE)
    assert srv.reached(1) and rec.broadcast[-1].get_type() == "MISSION_ITEM_REACHED"
    assert rec.broadcast[-1].seq == 1 and srv.state == M.MISSION_STATE_ACTIVE
    srv.set_state(M.MISSION_STATE_PAUSED)
    assert rec.broadcast[-1].mission_state == M.MISSION_STATE_PAUSED
    assert srv.reached(2)
    assert [m.get_type() for m in rec.broadcast[-2:]] == ["MISSION_ITEM_REACHED",
                                                          "MISSION_CURRENT"]
    assert rec.broadcast[-1].mission_state == M.MISSION_STATE_COMPLETE
    assert not srv.reached(3) and not srv.set_current(65535)


class Weird:
    """Anything a decoder might hand over: fields of the wrong type, missing, raising."""

    def __init__(self, mtype: str, **fields: Any) -> None:
        self._t = mtype
        self.__dict__.update(fields)

    def get_type(self) -> str:
        return self._t

    def get_srcSystem(self) -> int:
        raise RuntimeError("no header")


_FIELD = st.one_of(st.integers(-2**40, 2**40), st.floats(allow_nan=True), st.none(),
                   st.text(max_size=3), st.binary(max_size=3))
_TYPES = ["MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST",
          "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK", "MISSION_CLEAR_ALL"]
_NAMES = ["seq", "count", "frame", "command", "current", "autocontinue", "param1", "x", "y",
          "z", "type", "mission_type"]


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(_TYPES),
                          st.dictionaries(st.sampled_from(_NAMES), _FIELD),
                          st.sampled_from([0, 1]), st.floats(0, 5)), max_size=12))
def test_handle_and_tick_never_raise(script: list) -> None:
    srv, rec = unit_server(item_timeout=0.25, retries=2)
    upload_direct(srv, mission_b())
    for mtype, fields, target, now in script:
        srv.handle(Weird(mtype, target_system=target, target_component=0, **fields), GCS, now)
        srv.tick(now)
    for k in range(4):  # (1 + 2 retries) item timeouts
        srv.tick(1e9 + k)
    assert not srv.uploading()
    assert srv.items == mission_b() or all(isinstance(i, MissionItem) for i in srv.items)
    assert srv.handle(object(), GCS, 0.0) is False  # type: ignore[arg-type]


def test_garbage_wire_values_are_answered_not_raised() -> None:
    srv, rec = unit_server()
    upload_direct(srv, mission_b())
    rec.take()
    srv.handle(M.MAVLink_mission_request_int_message(1, 1, 65535), GCS, 0.0)
    srv.handle(M.MAVLink_mission_count_message(1, 1, 65535), GCS, 0.0)
    srv.handle(M.MAVLink_mission_item_int_message(1, 1, 65535, 255, 65535, 255, 255, math.inf,
                                                  math.nan, 0, 0, -2**31, 2**31 - 1, math.nan),
               GCS, 0.0)
    srv.handle(M.MAVLink_mission_ack_message(1, 1, 255, 255), GCS, 0.0)
    assert acks(rec.take()) == [M.MAV_MISSION_INVALID_SEQUENCE, M.MAV_MISSION_NO_SPACE]
    assert srv.items == mission_b()


# -- real UDP ---------------------------------------------------------------------------------
class Firmware:
    """A UdpLink + MissionServer pumped by a background thread until closed; ``call(fn)`` runs
    ``fn`` in that thread (the server is not shared between threads)."""

    def __init__(self, **kw: Any) -> None:
        self.link = UdpLink(("127.0.0.1", 0), sysid=1, compid=1)
        self.commits: list[list[MissionItem]] = []
        self.server = MissionServer(1, 1, self.link.send, validate, self.commits.append,
                                    broadcast=self.link.send_to_peers, **kw)
        self.calls: queue.Queue[tuple[Callable[[], Any], queue.Queue]] = queue.Queue()
        self.stop = threading.Event()
        self.errors: list[BaseException] = []
        self.thread = threading.Thread(target=self._pump, daemon=True)
        self.thread.start()

    @property
    def port(self) -> int:
        return self.link.address[1]

    def _pump(self) -> None:
        try:
            while not self.stop.is_set():
                select.select([self.link.sock], [], [], 0.001)
                now = time.monotonic()
                for msg, addr in self.link.recv(now):
                    self.server.handle(msg, addr, now)
                self.server.tick(time.monotonic())
                while not self.calls.empty():
                    fn, answer = self.calls.get()
                    answer.put(fn())
        except BaseException as e:  # noqa: BLE001 - reported by close()
            self.errors.append(e)

    def call(self, fn: Callable[[], Any]) -> Any:
        answer: queue.Queue = queue.Queue()
        self.calls.put((fn, answer))
        return answer.get(timeout=2.0)

    def client(self, **kw: Any) -> VehicleClient:
        c = VehicleClient("127.0.0.1", self.port, **kw)
        c.recv(0.02)  # its HEARTBEAT makes it a peer of the link
        return c

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2.0)
        self.link.close()
        assert not self.errors, self.errors


class Raw:
    """A hand-driven ground station: a UdpLink (sysid 255) and the messages it got."""

    def __init__(self, fw: Firmware, sysid: int = 255) -> None:
        self.link = UdpLink(("127.0.0.1", 0), remote=fw.link.address, sysid=sysid, compid=190)
        self.got: list[tuple[float, Any]] = []
        self._unread: list[Any] = []

    def send(self, msg: Any) -> None:
        assert self.link.send(msg)

    def wait(self, match: Callable[[Any], bool], timeout: float = 2.0) -> Any:
        """The first message (not seen before) matching, with the others kept in ``got``."""
        deadline = time.monotonic() + timeout
        while True:
            while self._unread:
                m = self._unread.pop(0)
                if match(m):
                    return m
            if time.monotonic() >= deadline:
                break
            select.select([self.link.sock], [], [], 0.005)
            for m, _ in self.link.recv():
                self.got.append((time.monotonic(), m))
                self._unread.append(m)
        raise AssertionError(f"timed out; got {[m.get_type() for _, m in self.got]}")

    def close(self) -> None:
        self.link.close()


def is_request(seq: int) -> Callable[[Any], bool]:
    return lambda m: m.get_type() == "MISSION_REQUEST_INT" and m.seq == seq


def is_type(t: str) -> Callable[[Any], bool]:
    return lambda m: m.get_type() == t


@pytest.fixture
def fw() -> Iterator[Firmware]:
    f = Firmware()
    try:
        yield f
    finally:
        f.close()


@pytest.fixture
def fast_fw() -> Iterator[Firmware]:
    f = Firmware(**FAST)
    try:
        yield f
    finally:
        f.close()


def test_upload_download_round_trip_is_exact(fw: Firmware) -> None:
    with fw.client() as c:
        upload_mission(c, mission_a())
        assert download_mission(c) == mission_a()
        assert fw.commits == [mission_a()]
        assert fw.server.items == mission_a()
        # dicts and seq renumbering
        upload_mission(c, [{"frame": ENU, "command": WP, "x": 10_000, "seq": 9},
                           {"frame": ENU, "command": WP, "x": 20_000, "z": 1.5}])
        got = download_mission(c)
        assert [(i.seq, i.x, i.z) for i in got] == [(0, 10_000, 0.0), (1, 20_000, 1.5)]
        assert [i.enu() for i in got] == [(1.0, 0.0, 0.0), (2.0, 0.0, 1.5)]


def test_a_lost_item_is_re_requested(fw: Firmware) -> None:
    items = mission_b()
    raw = Raw(fw)
    try:
        raw.send(M.MAVLink_mission_count_message(1, 1, 3))
        raw.wait(is_request(0))
        raw.send(items[0].to_msg(1, 1))
        raw.wait(is_request(1))  # "lost": not answered
        t1 = raw.got[-1][0]
        raw.wait(is_request(1))
        t2 = raw.got[-1][0]
        assert 0.15 <= t2 - t1 <= 1.5  # after item_timeout (0.25 s)
        raw.send(items[1].to_msg(1, 1))
        raw.wait(is_request(2))
        raw.send(items[2].to_msg(1, 1))
        ack = raw.wait(is_type("MISSION_ACK"))
        assert ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == 0
        assert (ack.target_system, ack.target_component) == (255, 190)
        assert fw.server.items == items
    finally:
        raw.close()


class LossyProxy:
    """A UDP relay between one client and the firmware that drops every ``n``-th datagram in
    each direction (deterministically)."""

    def __init__(self, fw_addr: tuple[str, int], n: int = 3) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.fw_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.fw_sock.bind(("127.0.0.1", 0))
        self.fw_addr, self.n = fw_addr, n
        self.client: tuple[str, int] | None = None
        self.counts = [0, 0]
        self.dropped = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def _forward(self, direction: int, data: bytes, sock: socket.socket, dest: Any) -> None:
        self.counts[direction] += 1
        if self.counts[direction] % self.n == 0:
            self.dropped += 1
            return
        if dest is not None:
            sock.sendto(data, dest)

    def _run(self) -> None:
        while not self.stop.is_set():
            ready, _, _ = select.select([self.sock, self.fw_sock], [], [], 0.01)
            if self.sock in ready:
                data, self.client = self.sock.recvfrom(65535)
                self._forward(0, data, self.fw_sock, self.fw_addr)
            if self.fw_sock in ready:
                data, _ = self.fw_sock.recvfrom(65535)
                self._forward(1, data, self.sock, self.client)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2.0)
        self.sock.close()
        self.fw_sock.close()


def test_upload_and_download_survive_a_lossy_link() -> None:
    fw = Firmware(item_timeout=0.08, retries=10)
    proxy = LossyProxy(fw.link.address, n=3)
    try:
        items = [MissionItem.waypoint(i, east=i * 1.5, north=-i * 0.5, up=2.0)
                 for i in range(12)]
        with VehicleClient("127.0.0.1", proxy.port) as c:
            upload_mission(c, items, timeout=0.3, item_timeout=0.05, retries=8)
            assert fw.server.items == items
            assert download_mission(c, timeout=0.3, item_timeout=0.05, retries=8) == items
        assert proxy.dropped >= 8
    finally:
        proxy.close()
        fw.close()


def test_interrupted_upload_keeps_the_old_mission_and_notifies(fast_fw: Firmware) -> None:
    fw = fast_fw
    with fw.client() as c:
        upload_mission(c, mission_b())
        raw = Raw(fw)
        try:
            raw.send(M.MAVLink_mission_count_message(1, 1, 4))
            for seq in (0, 1):
                raw.wait(is_request(seq))
                raw.send(mission_a()[seq].to_msg(1, 1))
            raw.wait(is_request(2))
            t0 = time.monotonic()
            ack = raw.wait(is_type("MISSION_ACK"))  # the GCS "went away"
            assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED
            assert 0.3 <= time.monotonic() - t0 <= 2.0  # (1 + 3 retries) * 0.1 s
            assert sum(is_request(2)(m) for _, m in raw.got) == 1 + 3
            texts = [m.text for _, m in raw.got if m.get_type() == "STATUSTEXT"]
            assert texts and "timed out" in texts[0]
        finally:
            raw.close()
        assert not fw.server.uploading()
        assert download_mission(c) == mission_b()
        assert fw.commits == [mission_b()]


def test_refused_upload_raises_with_the_reason_and_keeps_the_old_mission(fw: Firmware) -> None:
    with fw.client() as c:
        upload_mission(c, mission_a())
        with pytest.raises(ClientError) as e:
            upload_mission(c, mission_b()[:1])
        assert "MAV_MISSION_INVALID" in str(e.value)
        assert "at least 2 NAV_WAYPOINT items, got 1" in str(e.value)
        glob = [*mission_b(), MissionItem(3, GLOBAL_INT, WP, x=473_977_418, y=85_455_939)]
        with pytest.raises(ClientError, match="MAV_MISSION_UNSUPPORTED_FRAME.*item 3: frame 5"):
            upload_mission(c, glob)
        assert download_mission(c) == mission_a()
        with pytest.raises(ClientError, match="MAV_MISSION_NO_SPACE.*at most 500"):
            upload_mission(c, [MissionItem.waypoint(0, 0.0, 0.0, 0.0)] * 501)
        assert fw.server.items == mission_a()


def test_count_zero_and_clear_all_clear_the_mission(fw: Firmware) -> None:
    with fw.client() as c:
        upload_mission(c, mission_a())
        upload_mission(c, [])
        assert download_mission(c) == [] and fw.commits[-1] == []
        upload_mission(c, mission_b())
        clear_mission(c)
        assert download_mission(c) == [] and fw.server.items == []
        assert len(fw.commits) == 4


def test_second_gcs_is_denied_during_a_transaction(fw: Firmware) -> None:
    raw = Raw(fw)
    try:
        with fw.client() as c:
            raw.send(M.MAVLink_mission_count_message(1, 1, 3))
            raw.wait(is_request(0))
            raw.send(mission_b()[0].to_msg(1, 1))
            raw.wait(is_request(1))
            with pytest.raises(ClientError, match="MAV_MISSION_DENIED.*another ground station"):
                upload_mission(c, mission_a(), timeout=0.5)
            with pytest.raises(ClientError, match="mission clear refused: MAV_MISSION_DENIED"):
                clear_mission(c, timeout=0.5)
            # the first transaction goes on undisturbed
            for seq in (1, 2):
                raw.send(mission_b()[seq].to_msg(1, 1))
                if seq == 1:
                    raw.wait(is_request(2))
            assert raw.wait(is_type("MISSION_ACK")).type == M.MAV_MISSION_ACCEPTED
            assert download_mission(c) == mission_b()
    finally:
        raw.close()


def test_download_burst_of_requests_answers_every_item(fw: Firmware) -> None:
    items = [MissionItem.waypoint(i, east=i, north=-i, up=1.0 + i / 8) for i in range(40)]
    with fw.client() as c:
        upload_mission(c, items)
    raw = Raw(fw)
    try:
        raw.send(M.MAVLink_mission_request_list_message(1, 1))
        count = raw.wait(is_type("MISSION_COUNT"))
        assert (count.count, count.mission_type, count.target_system) == (40, 0, 255)
        for seq in range(40):  # all at once, as MAVProxy does; one in the legacy form
            cls = M.MAVLink_mission_request_message if seq == 7 else (
                M.MAVLink_mission_request_int_message)
            raw.send(cls(1, 1, seq))
        got: dict[int, Any] = {}
        while len(got) < 40:
            m = raw.wait(is_type("MISSION_ITEM_INT"))
            got[m.seq] = m
        assert [MissionItem.from_msg(got[s]) for s in range(40)] == items
        assert all(m.mission_type == 0 and m.target_system == 255 for m in got.values())
        raw.send(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_ACCEPTED))
    finally:
        raw.close()


def test_garbage_over_the_wire_then_business_as_usual(fw: Firmware) -> None:
    raw = Raw(fw)
    try:
        raw.send(M.MAVLink_mission_request_int_message(1, 1, 65535))
        assert raw.wait(is_type("MISSION_ACK")).type == M.MAV_MISSION_INVALID_SEQUENCE
        raw.send(M.MAVLink_mission_count_message(1, 1, 65535))
        assert raw.wait(is_type("MISSION_ACK")).type == M.MAV_MISSION_NO_SPACE
        raw.send(M.MAVLink_mission_item_int_message(1, 1, 0, 255, 65535, 255, 255, math.nan,
                                                    math.inf, 0, 0, 1, 1, math.nan))
        raw.link.send_bytes(b"\xfd\x09garbage" * 5)
        raw.send(M.MAVLink_mission_count_message(9, 9, 2))  # another target: no answer
    finally:
        raw.close()
    with fw.client() as c:
        upload_mission(c, mission_b())
        assert download_mission(c) == mission_b()
    assert not any("not handled" in n for n in fw.server.notices)


def collect(c: VehicleClient, types: list[str], timeout: float = 1.0) -> list[Any]:
    """The next messages of ``types`` the client receives, as many as ``types`` lists, in
    arrival order (other messages are skipped)."""
    out: list[Any] = []
    deadline = time.monotonic() + timeout
    while len(out) < len(types) and time.monotonic() < deadline:
        out += [m for m in c.recv(0.01) if m.get_type() in types]
    assert [m.get_type() for m in out] == types
    return out


def test_mission_current_and_item_reached_are_broadcast(fw: Firmware) -> None:
    with fw.client() as c:
        upload_mission(c, mission_b())
        m = next(m for m in c.recv(0.05) if m.get_type() == "MISSION_CURRENT")  # at commit
        assert (m.seq, m.total, m.mission_state) == (0, 3, M.MISSION_STATE_NOT_STARTED)
        assert fw.call(lambda: fw.server.set_current(1, M.MISSION_STATE_ACTIVE))
        (m,) = collect(c, ["MISSION_CURRENT"])
        assert (m.seq, m.total, m.mission_state) == (1, 3, M.MISSION_STATE_ACTIVE)
        assert fw.call(lambda: fw.server.reached(2))
        r, m = collect(c, ["MISSION_ITEM_REACHED", "MISSION_CURRENT"])
        assert r.seq == 2
        assert (m.seq, m.total, m.mission_state) == (1, 3, M.MISSION_STATE_COMPLETE)
        assert fw.call(lambda: fw.server.mission_current()).total == 3
