"""The MAVLink mission protocol over real UDP on 127.0.0.1: the firmware side
(fcu.modules.gcs.mission_server) run on a UdpLink pumped by a background thread, talked to with a
VehicleClient (groundstation.client.mission) or a hand-driven pymavlink link, through a lossy
relay too. The MissionServer driven with a recording send() and a hand-held clock:
tests/unit/test_mission_protocol.py."""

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
from pymavlink.dialects.v20 import common as mavlink

from fcu.mavlink.link import UdpLink
from fcu.mavlink.mission_item import MissionItem
from fcu.modules.gcs.mission_server import MissionServer
from groundstation.client.mission import clear_mission, download_mission, upload_mission
from groundstation.client.vehicle import ClientError, VehicleClient
from tests.harness.missions import ENU, GLOBAL_INT, WP, mission_a, mission_b, validate

M = mavlink


FAST = {"item_timeout": 0.1, "retries": 3}  # server timeouts for the tests that wait them out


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
