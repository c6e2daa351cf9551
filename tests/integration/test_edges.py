"""The edges a hostile or careless user found (issue 11), with one process at a time: a launcher
that never touches a vehicle it did not start, a parameter store whose problems reach the
ground station, saves that fail loudly, one-line refusals of bad options, and a firmware whose
telemetry a crowd of clients cannot multiply."""

from __future__ import annotations

import select
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as M

from fcu.mavlink.link import UdpLink
from fcu.modules.gcs.links import STREAM_BUDGET, STREAM_BURST
from groundstation.client.upload import upload_scenario
from groundstation.client.vehicle import ClientError, VehicleClient
from groundstation.launcher import Ports, ProcessDied, port_in_use
from groundstation.sitl import Flight, Stack
from sim_bridge.scenario import load_scenario
from tests.harness.stack import (
    STORE,
    free_ports,
    live_processes,
    port_args,
    run_gcs,
    start_fw,
    stop,
)


def one_line_error(r, *names: str) -> None:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert all(n in lines[0] for n in names), lines[0]


# -- the launcher -------------------------------------------------------------------------------
def test_gcs_sitl_refuses_a_busy_port_before_it_starts_anything(tmp_path):
    plant, gcs, api = free_ports(3)
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(("127.0.0.1", gcs))  # another vehicle, or any program, holds the gcs port
    try:
        out = tmp_path / "B"
        r = run_gcs("sitl", "paper", "--duration", "2", "--out", str(out),
                    *port_args([plant, gcs, api]), timeout=60)
        one_line_error(r, f"--gcs-local-port {gcs}", "in use")
        assert not out.exists()
        assert not any(str(out) in args for _, args in live_processes())
        holder.setblocking(False)
        with pytest.raises(BlockingIOError):  # and nothing was sent to the holder
            holder.recv(65535)
    finally:
        holder.close()


def test_a_tcp_plant_port_in_time_wait_is_free_a_listening_one_is_not():
    """PX4's simulator API listens on TCP: right after a run its port is in TIME_WAIT, which a
    new listener (SO_REUSEADDR, as pymavlink's tcpin) may bind; a second `gcs sitl
    rotorpy-quadx` was refused for it ("--plant-port 4560 is in use")."""
    listener = socket.socket()
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    port = listener.getsockname()[1]
    assert port_in_use(port, tcp=True)  # a simulator listens there
    client = socket.create_connection(("127.0.0.1", port))
    conn, _ = listener.accept()
    conn.close()  # the listening side closes first: its end of the connection is in TIME_WAIT
    listener.close()
    client.close()
    time.sleep(0.05)
    plain = socket.socket()
    try:
        with pytest.raises(OSError):  # the port is held by TIME_WAIT for a plain bind ...
            plain.bind(("127.0.0.1", port))
    finally:
        plain.close()
    assert port_in_use(port, tcp=True) is None  # ... not for the listener that will bind it


def test_the_launcher_refuses_a_vehicle_it_did_not_start(tmp_path):
    """The firmware answering on the port is not the child just started (its boot uid differs):
    the flight stops before it sends anything but the read-only request of AUTOPILOT_VERSION."""
    fw = start_fw(tmp_path / "other", extra=("--uid", "12345"))
    try:
        sc = load_scenario("paper")
        f = Flight(sc, "paper", tmp_path, 1.0, 500.0, False, Ports(0, fw.port, 0), uid=999)
        stack = Stack(f, tmp_path, None)
        with fw.client() as c:
            c.wait_heartbeat(3.0)
            with pytest.raises(ProcessDied, match="not the firmware this command started"):
                stack._identify(c)
        with fw.client() as c:  # its parameters are untouched
            assert c.param_get("MAN_C1") == pytest.approx(0.25)
    finally:
        stop(fw.proc)


def test_an_upload_stops_as_soon_as_a_child_dies(tmp_path):
    fw = start_fw(tmp_path / "fw")
    calls = []

    def alive():
        calls.append(1)
        if len(calls) > 2:
            raise ProcessDied("sim-bridge exited with code 1")

    try:
        sc = load_scenario("square")  # differs from the defaults in a few parameters
        with fw.client() as c:
            before = c.param_list()
            with pytest.raises(ProcessDied):
                upload_scenario(c, sc, alive=alive)
            after = c.param_list()
        changed = [n for n in before if before[n] != after[n]]
        assert len(changed) == 2, changed  # the two sets before the third alive() raised
    finally:
        stop(fw.proc)


# -- the parameter store ------------------------------------------------------------------------
def _texts(c: VehicleClient, seconds: float = 1.0) -> list[str]:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        c.recv(0.05)
    return list(c.statustexts)


def test_bad_store_entries_reach_every_ground_station_that_connects(tmp_path):
    d = tmp_path / "fw"
    d.mkdir()
    (d / STORE).write_text("1\t1\tMAN_C1\t0.35\t9\n1 1 MAN_C4 0.45 9\n1\t1\tMAN_C2\t0.9\t9\n")
    fw = start_fw(d)
    try:
        err = fw.stderr.read_text()
        assert f"{STORE}:2:" in err and "1 bad entry skipped" in err, err
        for _ in range(2):  # each new ground station is told
            with fw.client() as c:
                c.wait_heartbeat(3.0)
                texts = _texts(c)
                assert any("1 bad entry skipped, the sound ones kept" in t for t in texts), texts
                assert any(f"{STORE}:2:" in t and "tab-separated" in t for t in texts), texts
                assert c.param_get("MAN_C1") == pytest.approx(0.35)
                assert c.param_get("MAN_C2") == pytest.approx(0.9)
        assert list(d.glob(f"{STORE}.bad-*"))
    finally:
        stop(fw.proc)


@pytest.mark.parametrize("how", ["a folder as --params", "a file where its folder should be"])
def test_a_failed_save_is_reported_and_retried(tmp_path, how):
    d = tmp_path / "fw"
    d.mkdir()
    if how == "a folder as --params":
        target = d / "store.params"
        target.mkdir()
    else:
        (d / "blocker").write_text("not a folder")
        target = d / "blocker" / "store.params"
    fw = start_fw(d, extra=("--params", str(target)))
    try:
        r = fw.gcs("param", "set", "MAN_C1", "0.35")
        assert r.returncode == 1, r.stdout + r.stderr
        assert "could not save" in r.stderr and str(target) in r.stderr, r.stderr
        with fw.client() as c:
            status = c.request_message(M.MAVLINK_MSG_ID_SYS_STATUS)
            assert status.onboard_control_sensors_present & M.MAV_SYS_STATUS_LOGGING
            assert not status.onboard_control_sensors_health & M.MAV_SYS_STATUS_LOGGING
            assert c.param_get("MAN_C1") == pytest.approx(0.35)  # taken, in memory
        if how == "a file where its folder should be":  # mended: the next change saves it all
            (d / "blocker").unlink()
            r = fw.gcs("param", "set", "MAN_C2", "0.9")
            assert r.returncode == 0, r.stderr
            assert "saved again" in fw.stderr.read_text()
            assert "MAN_C1\t0.3499999940395355" in target.read_text()
    finally:
        stop(fw.proc)


# -- one-line refusals --------------------------------------------------------------------------
@pytest.mark.parametrize("args, names", [
    (["sitl", "paper", "--rate", "0.5"], ["--rate"]),
    (["sitl", "paper", "--rate", "20000"], ["--rate"]),
    (["sitl", "paper", "--gcs-port", "70000"], ["--gcs-port"]),
    (["simulate", "paper", "--rate", "1e9"], ["--rate"]),
    (["simulate", "paper", "--duration", "1_0"], ["--duration"]),
    (["param", "set", "MAN_C1", "1_0"], ["MAN_C1", "number"]),
])
def test_bad_options_are_one_line_exit_2_and_nothing_written(tmp_path, args, names):
    out = tmp_path / "out"
    extra = ["--out", str(out)] if args[0] in ("sitl", "simulate") else []
    r = run_gcs(*args, *extra, timeout=60)
    one_line_error(r, *names)
    assert not out.exists()


def test_an_out_dir_that_cannot_be_made_is_named(tmp_path):
    r = run_gcs("simulate", "paper", "--duration", "0.1", "--out", "/proc/no/such", timeout=60)
    one_line_error(r, "--out /proc/no/such")


# -- a crowd of clients -------------------------------------------------------------------------
def test_a_hundred_clients_asking_for_1_us_intervals_get_at_most_the_link_budget(tmp_path):
    fw = start_fw(tmp_path / "fw", extra=("--mode", "realtime"))  # streams without a plant
    clients: list[VehicleClient] = []
    try:
        for _ in range(100):
            c = VehicleClient("127.0.0.1", fw.port)
            assert c.set_message_interval(M.MAVLINK_MSG_ID_SYS_STATUS, 1) == 0
            clients.append(c)
        socks = [c.link.sock for c in clients]
        for s in socks:  # what was already received does not count
            while select.select([s], [], [], 0)[0]:
                s.recv(65535)
        n, t0 = 0, time.monotonic()
        while time.monotonic() - t0 < 2.0:
            for s in select.select(socks, [], [], 0.05)[0]:
                while select.select([s], [], [], 0)[0]:
                    s.recv(65535)
                    n += 1
        span = time.monotonic() - t0
        # one link's streams at most STREAM_BUDGET datagrams/s (and a burst), however many
        # clients ask; HEARTBEATs (1 Hz per client) come on top
        assert n <= STREAM_BUDGET * span + STREAM_BURST + 100 * 3 * span, n
        assert n > 1000  # and they do stream
    finally:
        for c in clients:
            c.close()
        stop(fw.proc)


def test_clients_beyond_the_crowd_still_get_their_answers(tmp_path):
    fw = start_fw(tmp_path / "fw")
    try:
        links = [UdpLink(("127.0.0.1", 0), remote=("127.0.0.1", fw.port), sysid=255,
                         compid=190) for _ in range(40)]
        for link in links:
            link.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                  0, 3))
        with fw.client() as c:
            assert c.arm() == 0 and "armed" in (c.last_reason or "")
            assert c.disarm() == 0
        for link in links:
            link.close()
    except ClientError as e:
        pytest.fail(str(e))
    finally:
        stop(fw.proc)
