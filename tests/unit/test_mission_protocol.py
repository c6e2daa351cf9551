"""The MAVLink mission protocol: the firmware side (fcu.modules.gcs.mission_server) and the ground
station
side (groundstation.client.mission). Unit tests drive a MissionServer with a recording send()
and a hand-held clock; the tests over real UDP on 127.0.0.1 (the server on a UdpLink pumped by a
background thread, a VehicleClient or a hand-driven pymavlink link) are in
tests/integration/test_mission_protocol.py."""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from fcu.mavlink.mission_item import MissionItem
from fcu.modules.gcs.mission_server import MissionServer
from tests.harness.missions import ENU, GLOBAL_INT, NED, WP, mission_a, mission_b, validate

M = mavlink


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
