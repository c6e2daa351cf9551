"""The clients PX4 users reach for, in their default settings, against ``gcs sitl ground
--realtime --serve`` on PX4 SITL's ports (issue 12).

- a listener bound on UDP 14550, as QGroundControl's auto-connect, hears the vehicle without
  sending anything first;
- MAVSDK-Python's own examples (tests/third_party/mavsdk-python-examples, verbatim, checked
  against their SHA256SUMS) connect with ``udpin://0.0.0.0:14540`` and print what a PX4 SITL
  shows: position, GPS, in-air state, battery, version, parameters, flight mode, armed state;
- MAVSDK's ``telemetry.health()`` reports local and global position, home and armable;
- ``gcs`` commands talk to the vehicle's local port while those clients hold 14550 and 14540.

MAVProxy in its ``udpin`` form is tested in tests/e2e/test_mavproxy.py.

These tests need the real ports 14550 and 14540 free on this machine; they say so if not.
"""

from __future__ import annotations

import hashlib
import re
import socket
import time
from collections.abc import Iterator

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from tests.harness.px4_clients import (
    EXAMPLES,
    HARNESS,
    HOME_LAT,
    HOME_LON,
    QGC_PORT,
    Served,
    printed_all,
    run_mavsdk,
    serve,
)

pytest.importorskip("mavsdk", reason="MAVSDK-Python (pip install 'mavsdk<4'), a test extra")

HEALTH = HARNESS / "mavsdk_health.py"


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    with serve(tmp_path_factory.mktemp("served")) as s:
        yield s


# -- QGroundControl's side: listen on 14550, send nothing ------------------------------------
def test_listener_on_14550_hears_the_vehicle_unasked(served: Served) -> None:
    want = {"HEARTBEAT", "GLOBAL_POSITION_INT", "HOME_POSITION", "GPS_RAW_INT",
            "EXTENDED_SYS_STATE", "SYS_STATUS", "ATTITUDE", "BATTERY_STATUS", "VFR_HUD",
            "ALTITUDE"}
    conn = mavutil.mavlink_connection(f"udpin:0.0.0.0:{QGC_PORT}", source_system=255)
    heard: dict[str, object] = {}
    try:
        deadline = time.monotonic() + 15.0  # HOME_POSITION comes every 2 s
        while time.monotonic() < deadline and not want <= heard.keys():
            m = conn.recv_match(blocking=True, timeout=0.5)
            if m is not None and m.get_srcSystem() == 1:
                heard.setdefault(m.get_type(), m)
    finally:
        conn.close()
    assert want <= heard.keys(), f"not heard: {sorted(want - heard.keys())}"
    hb = heard["HEARTBEAT"]
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
    g = heard["GLOBAL_POSITION_INT"]
    assert abs(g.lat / 1e7 - HOME_LAT) < 1e-6 and abs(g.lon / 1e7 - HOME_LON) < 1e-6
    assert abs(g.relative_alt) < 50  # mm: at rest on the ground at home
    h = heard["HOME_POSITION"]
    assert (h.latitude, h.longitude) == (g.lat, g.lon)
    gps = heard["GPS_RAW_INT"]
    assert gps.fix_type == M.GPS_FIX_TYPE_3D_FIX and gps.satellites_visible >= 6
    assert heard["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_ON_GROUND
    s = heard["SYS_STATUS"]
    need = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_GPS
            | M.MAV_SYS_STATUS_PREARM_CHECK | M.MAV_SYS_STATUS_SENSOR_BATTERY)
    assert s.onboard_control_sensors_present & need == need
    assert s.onboard_control_sensors_health & need == need
    assert 15.0 < s.voltage_battery / 1000.0 < 17.0 and s.battery_remaining == 100
    b = heard["BATTERY_STATUS"]
    assert b.battery_remaining == 100 and b.voltages[0] != 65535


# -- MAVSDK's side: its own examples on 14540 --------------------------------------------------
def test_examples_are_verbatim() -> None:
    sums = (EXAMPLES / "SHA256SUMS").read_text().split("\n")
    for line in filter(None, sums):
        digest, name = line.split()
        assert hashlib.sha256((EXAMPLES / name).read_bytes()).hexdigest() == digest, name


def test_mavsdk_telemetry(served: Served) -> None:
    """telemetry.py: position at home on the ground, a 3D fix, not in the air, a full battery
    (PX4 SITL shows the same; before issue 12 it printed only ``Battery: -1.0``)."""
    text = run_mavsdk(EXAMPLES / "telemetry.py",
                   printed_all(r"Battery: \S+", r"GPS info: .*FIX_3D", r"In air: \S+",
                        r"Position: \[latitude_deg: \S+"))
    batt = [float(x) for x in re.findall(r"Battery: (\S+)", text)]
    assert batt and all(99.0 <= b <= 100.0 for b in batt), text
    assert re.search(r"GPS info: GpsInfo: \[num_satellites: (1[0-9]|[6-9]), "
                     r"fix_type: FIX_3D\]", text)
    assert "In air: False" in text and "In air: True" not in text
    pos = re.search(r"Position: \[latitude_deg: (\S+), longitude_deg: (\S+), "
                    r"absolute_altitude_m: (\S+), relative_altitude_m: (\S+)\]", text)
    assert pos, text
    lat, lon, amsl, rel = (float(pos.group(i)) for i in range(1, 5))
    assert abs(lat - HOME_LAT) < 1e-6 and abs(lon - HOME_LON) < 1e-6
    assert abs(amsl - 488.0) < 0.1 and abs(rel) < 0.05


def test_mavsdk_firmware_version(served: Served) -> None:
    from importlib.metadata import version
    text = run_mavsdk(EXAMPLES / "firmware_version.py", lambda t: "flight_sw_major" in t)
    assert "-- Connected to drone!" in text
    major, minor, patch = (int(x) for x in version("maneuver-sitl").split(".")[:3])
    assert (f"flight_sw_major: {major}, flight_sw_minor: {minor}, flight_sw_patch: {patch}"
            in text), text
    assert "flight_sw_version_type: RELEASE" in text


def test_mavsdk_all_params(served: Served) -> None:
    from fcu import params as ptable
    text = run_mavsdk(EXAMPLES / "all_params.py", lambda t: False, timeout=90.0)  # it ends itself
    printed = dict(re.findall(r"^([A-Z][A-Z0-9_]+): (\S+)$", text, re.M))
    assert set(printed) == set(ptable.BY_NAME), set(ptable.BY_NAME) ^ set(printed)
    assert int(printed["BAT1_N_CELLS"]) == 4  # an INT32 parameter, as an int


def test_mavsdk_flight_mode(served: Served) -> None:
    text = run_mavsdk(EXAMPLES / "telemetry_flight_mode.py", printed_all(r"FlightMode: \S+"))
    assert "-- Connected to drone!" in text
    assert re.findall(r"FlightMode: (\S+)", text)[0] == "HOLD", text


def test_mavsdk_armed_and_in_air_while_gcs_arms(served: Served) -> None:
    """telemetry_is_armed_is_in_air.py, and the gcs CLI arming the vehicle on its local port
    while MAVSDK holds 14540: MAVSDK sees the arming."""
    def armed_after_arming(text: str) -> bool:
        if "Is_armed: False" in text and "Is_in_air: False" in text and not armed[0]:
            r = served.gcs_cmd("arm")
            assert r.returncode == 0, r.stdout + r.stderr
            armed[0] = True
        return armed[0] and "Is_armed: True" in text

    armed = [False]
    try:
        text = run_mavsdk(EXAMPLES / "telemetry_is_armed_is_in_air.py", armed_after_arming)
    finally:
        r = served.gcs_cmd("disarm")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Is_armed: True" in text.split("Is_armed: False", 1)[1], text


def test_mavsdk_health(served: Served) -> None:
    """MAVSDK's health(): global and local position, home position and armable, as PX4 SITL."""
    text = run_mavsdk(HEALTH, lambda t: "HEALTH OK" in t)
    assert "HEALTH OK" in text, text


def test_gcs_watch_beside_the_clients(served: Served) -> None:
    """While something holds 14550 (QGroundControl) the gcs CLI still reads the vehicle."""
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(("0.0.0.0", QGC_PORT))
    try:
        r = served.gcs_cmd("param", "get", "MAN_C1")
        assert r.returncode == 0 and "MAN_C1" in r.stdout, r.stdout + r.stderr
        r = served.gcs_cmd("watch", "--duration", "2")
        assert r.returncode == 0, r.stdout + r.stderr
    finally:
        holder.close()


def test_command_int_and_set_home(served: Served) -> None:
    """COMMAND_INT where COMMAND_LONG is accepted; MAV_CMD_DO_SET_HOME moves HOME_POSITION
    (answered on request) and GLOBAL_POSITION_INT's relative altitude; param1 = 1 puts it back
    at the vehicle. Last in this file: it moves home."""
    from groundstation.client.vehicle import VehicleClient

    hp = M.MAVLINK_MSG_ID_HOME_POSITION
    with VehicleClient("127.0.0.1", served.gcs) as c:
        h0 = c.request_message(hp)
        assert (h0.latitude, h0.longitude) == (round(HOME_LAT * 1e7), round(HOME_LON * 1e7))
        lat, lon = h0.latitude + 900, h0.longitude - 1300  # about 10 m north, 10 m west
        ok = c.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, lon, 490.0,
                       frame=M.MAV_FRAME_GLOBAL)
        assert ok == M.MAV_RESULT_ACCEPTED, c.last_reason
        h1 = c.request_message(hp)
        assert abs(h1.latitude - lat) <= 1 and abs(h1.longitude - lon) <= 1
        assert abs(h1.altitude - 490_000) <= 1 and h1.x == pytest.approx(10.0, abs=0.1)
        g = c.request_message(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
        assert g.relative_alt == pytest.approx(-2000, abs=50)  # 2 m below the new home [mm]
        bad = c.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 95 * 10**7, lon, 490.0,
                        frame=M.MAV_FRAME_GLOBAL)
        assert bad == M.MAV_RESULT_DENIED and "not a position" in (c.last_reason or "")
        assert c.command(M.MAV_CMD_DO_SET_HOME, 1, frame=M.MAV_FRAME_GLOBAL) == \
            M.MAV_RESULT_ACCEPTED
        h2 = c.request_message(hp)
        assert (h2.latitude, h2.longitude) == (h0.latitude, h0.longitude)
        arm = c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, frame=M.MAV_FRAME_GLOBAL)
        assert arm == M.MAV_RESULT_ACCEPTED
        assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, frame=M.MAV_FRAME_GLOBAL) == \
            M.MAV_RESULT_ACCEPTED
