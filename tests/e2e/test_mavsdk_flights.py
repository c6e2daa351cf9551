"""MAVSDK-Python's own flying examples (tests/third_party/mavsdk-python-examples, verbatim) and a
return-to-launch client written as they are (tests/harness/mavsdk_rtl.py) fly a fresh
``gcs sitl ground --realtime --serve`` each (issue 13: takeoff, hold, goto, land, return,
offboard, missions), on PX4 SITL's ports. They run at real time (MAVSDK's examples sleep on the
wall clock), so each test flies what its example flies and no more.

What the vehicle did is read from the served run's own telemetry (``out/run/telemetry.csv``,
ENU metres from home) and from what the example printed.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from pymavlink import mavutil

from fcu.frames import geodetic_to_enu
from groundstation.analysis.telemetry import read_csv
from tests.harness.px4_clients import (
    EXAMPLES,
    HARNESS,
    HOME_LAT,
    HOME_LON,
    QGC_PORT,
    run_mavsdk,
    serve,
)
from tests.harness.stack import ARMED

pytest.importorskip("mavsdk", reason="MAVSDK-Python (pip install 'mavsdk<4'), a test extra")

HOME_AMSL = 488.0  # the ground scenario's home altitude [m]


class Heard:
    """The vehicle as a listener on 14550 hears it (QGroundControl's side, sending nothing):
    armed, and the last GLOBAL_POSITION_INT as ENU metres from home with its ground speed."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:0.0.0.0:{QGC_PORT}", source_system=254)
        self.armed: bool | None = None
        self.r: tuple[float, float, float] | None = None
        self.speed = math.inf  # [m/s] horizontal

    def pump(self) -> None:
        while (m := self.conn.recv_match(blocking=False)) is not None:
            if m.get_srcSystem() != 1:
                continue
            if m.get_type() == "HEARTBEAT":
                self.armed = bool(m.base_mode & ARMED)
            elif m.get_type() == "GLOBAL_POSITION_INT":
                self.r = geodetic_to_enu(m.lat / 1e7, m.lon / 1e7, m.alt / 1e3, HOME_LAT,
                                         HOME_LON, HOME_AMSL)
                self.speed = math.hypot(m.vx, m.vy) / 100.0


def fly(tmp_path: Path, script: Path, done: Callable[[str, Heard], bool] | None = None,
        timeout: float = 90.0, settle: float = 0.0
        ) -> tuple[str, dict[str, list[float]], bool | None]:
    """A fresh served vehicle flown by ``script`` until ``done(printed, heard)`` or it ends;
    then up to ``settle`` s more until the vehicle is heard disarmed (a landing the script
    began goes on without it, as on PX4). What the script printed, the flight's telemetry
    columns and whether the vehicle was last heard armed."""
    with serve(tmp_path):
        heard = Heard()
        try:
            def check(text: str) -> bool:
                heard.pump()
                return done is not None and done(text, heard)

            text = run_mavsdk(script, check, timeout)
            end = time.monotonic() + settle
            while time.monotonic() < end and heard.armed is not False:
                time.sleep(0.1)
                heard.pump()
        finally:
            heard.conn.close()
    return text, read_csv(tmp_path / "run" / "telemetry.csv"), heard.armed


def near(track: dict[str, list[float]], point: tuple[float, float, float]) -> float:
    """The closest the flight came to ``point`` [m, ENU]."""
    return min(math.dist((x, y, z), point)
               for x, y, z in zip(track["x"], track["y"], track["z"]))


def end(track: dict[str, list[float]]) -> tuple[float, float, float]:
    return track["x"][-1], track["y"][-1], track["z"][-1]


def test_takeoff_and_land(tmp_path):
    """takeoff_and_land.py: arm, takeoff (MIS_TAKEOFF_ALT, 2.5 m), 10 s, land; it prints the
    vehicle's STATUSTEXTs and ends 5 s after the land command; the vehicle lands and disarms
    by itself."""
    text, track, armed = fly(tmp_path, EXAMPLES / "takeoff_and_land.py", settle=20.0)
    assert "-- Taking off" in text and "-- Landing" in text, text
    assert "Status: INFO: takeoff to 2.50 m" in text, text
    assert "Status: INFO: landing: descending" in text, text  # it ends 5 s after land()
    assert max(track["z"]) == pytest.approx(2.5, abs=0.2)
    x, y, z = end(track)
    assert z < 0.05 and math.hypot(x, y) < 0.2  # down again where it took off
    assert armed is False  # and disarmed (COM_DISARM_LAND)


def test_telemetry_takeoff_and_land(tmp_path):
    """telemetry_takeoff_and_land.py: set_takeoff_altitude(10) (MIS_TAKEOFF_ALT over
    PARAM_SET), takeoff, land; it prints the altitude and the flight modes, and ends itself
    when MAVSDK sees the vehicle on the ground."""
    text, track, armed = fly(tmp_path, EXAMPLES / "telemetry_takeoff_and_land.py", timeout=90.0,
                             settle=10.0)
    modes = re.findall(r"Flight mode: (\S+)", text)
    for mode in ("TAKEOFF", "HOLD", "LAND"):
        assert mode in modes, modes
    altitudes = [float(a) for a in re.findall(r"Altitude: (\S+)", text)]
    assert max(altitudes) == pytest.approx(10.0, abs=0.5), max(altitudes)
    assert max(track["z"]) == pytest.approx(10.0, abs=0.5) and end(track)[2] < 0.05
    assert armed is False


def test_goto(tmp_path):
    """goto.py: takeoff, then goto_location about 191 m west and 15 m south, 20 m above home
    (MAV_CMD_DO_REPOSITION); it stays connected until stopped, here once the vehicle holds
    at the target (heard as QGroundControl hears it, on 14550)."""
    target = geodetic_to_enu(47.397606, 8.543060, HOME_AMSL + 20.0, HOME_LAT, HOME_LON,
                             HOME_AMSL)

    def arrived(_: str, heard: Heard) -> bool:
        return heard.r is not None and math.dist(heard.r, target) < 1.0 and heard.speed < 0.2

    text, track, armed = fly(tmp_path, EXAMPLES / "goto.py", arrived, timeout=120.0)
    assert "Staying connected" in text, text
    assert math.dist(end(track), target) < 1.0, (end(track), target)
    assert armed is True  # holding there
    assert max(track["z"]) < 21.0  # it did not climb past the target height


def test_mission(tmp_path):
    """mission.py: three waypoints 25 m up at 10 m/s, return to launch after the mission; it
    prints the progress and ends itself when the vehicle is on the ground again."""
    text, track, armed = fly(tmp_path, EXAMPLES / "mission.py", timeout=200.0, settle=10.0)
    assert "Mission progress: 3/3" in text, text
    for lat, lon in ((47.398039859999997, 8.5455725400000002),
                     (47.398036222362471, 8.5450146439425509),
                     (47.397825620791885, 8.5450092830163271)):
        wp = geodetic_to_enu(lat, lon, HOME_AMSL + 25.0, HOME_LAT, HOME_LON, HOME_AMSL)
        assert near(track, wp) < 1.5, wp
    x, y, z = end(track)
    assert math.hypot(x, y) < 0.5 and z < 0.05 and armed is False  # landed at home, disarmed
    assert max(track["z"]) == pytest.approx(30.0, abs=0.5)  # RTL_RETURN_ALT of ground.toml


def test_offboard_position_ned(tmp_path):
    """offboard_position_ned.py: position setpoints (NED, with yaw) 5 m up, 5 m north, 10 m
    east, then down to the ground; it stops offboard at the end (the vehicle has landed
    there, as PX4's land detector would say)."""
    text, track, armed = fly(tmp_path, EXAMPLES / "offboard_position_ned.py", timeout=90.0)
    assert "-- Starting offboard" in text and "-- Stopping offboard" in text, text
    assert "failed" not in text, text
    for p in ((0.0, 0.0, 5.0), (0.0, 5.0, 5.0), (10.0, 5.0, 5.0)):  # ENU of its NED setpoints
        assert near(track, p) < 0.5, p
    x, y, z = end(track)
    assert math.hypot(x - 10.0, y) < 0.5 and z < 0.1  # set down there (the land detector)


def test_offboard_velocity_ned(tmp_path):
    """offboard_velocity_ned.py: velocity setpoints (NED, with yaw): up 2 m/s for 4 s, north,
    south, west, east 2 m/s, turn, down 1 m/s; then it stops offboard (the vehicle holds)."""
    text, track, armed = fly(tmp_path, EXAMPLES / "offboard_velocity_ned.py", timeout=90.0)
    assert "-- Starting offboard" in text and "-- Stopping offboard" in text, text
    assert "failed" not in text, text
    assert 6.0 < max(track["z"]) < 9.5  # up about 8 m (2 m/s for 4 s, less the ramps)
    assert max(track["y"]) > 4.0  # north
    assert min(track["x"]) < -4.0  # west
    assert track["z"][-1] < max(track["z"]) - 2.0  # and down at 1 m/s at the end
    assert armed is True  # hovering where the example leaves it


def test_return_to_launch(tmp_path):
    """action.return_to_launch() after a goto 15 m north, 4 m up, with RTL_RETURN_ALT = 6 m
    set over MAVSDK's param plugin: climb to 6 m, home, land, disarm."""
    text, track, armed = fly(tmp_path, HARNESS / "mavsdk_rtl.py",
                         lambda text, _: "-- Landed, disarmed" in text, timeout=150.0,
                         settle=5.0)
    modes = re.findall(r"Flight mode: (\S+)", text)
    assert "RETURN_TO_LAUNCH" in modes and modes[-1] in ("LAND", "RETURN_TO_LAUNCH", "HOLD"), \
        modes
    landed = re.search(r"-- Landed, disarmed, (\S+) m north of home, (\S+) m above it", text)
    assert landed and armed is False, text
    assert abs(float(landed.group(1))) < 0.5 and abs(float(landed.group(2))) < 0.1
    assert near(track, (0.0, 15.0, 4.0)) < 1.0
    assert max(track["z"]) == pytest.approx(6.0, abs=0.3)
