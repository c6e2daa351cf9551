"""The flight modes through the real stack in lockstep: ``gcs takeoff``, ``goto``, ``hold``,
``mode``, ``rtl`` and ``land`` (real gcs processes) against fcu and sim-bridge flying the ground
scenario; the vehicle's HEARTBEAT mode and LOCAL_POSITION_NED say what it did. In process, mode
by mode: tests/unit/test_modes.py; with MAVSDK's examples: tests/e2e/test_mavsdk_flights.py.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import common as M

from fcu.frames import ned_to_enu
from fcu.mavlink import px4_modes
from groundstation.client.vehicle import VehicleClient
from tests.harness.stack import ARMED, flying_stack

# lockstep paced at 4x real time: free-running, the plant flies a mode's whole leg while one gcs
# process starts (and HEARTBEAT comes at 1 Hz wall)
PACED = ("ground", "--speed-factor", "4")


class Watch:
    """What a listening client last heard: the PX4 mode name, armed, the ENU position."""

    def __init__(self, client: VehicleClient) -> None:
        self.c = client
        self.mode = ""
        self.armed = False
        self.r = (math.nan, math.nan, math.nan)

    def pump(self) -> None:
        for m in self.c.recv(0.05):
            if m.get_srcSystem() != 1:
                continue
            if m.get_type() == "HEARTBEAT":
                self.mode = px4_modes.name(m.custom_mode)
                self.armed = bool(m.base_mode & ARMED)
            elif m.get_type() == "LOCAL_POSITION_NED":
                self.r = ned_to_enu((m.x, m.y, m.z))

    def until(self, cond: Callable[[], bool], timeout: float = 60.0) -> None:
        end = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < end, (self.mode, self.armed, self.r)
            self.pump()


def ok(r) -> str:
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout


def refused(r) -> str:
    assert r.returncode == 1, r.stdout + r.stderr
    return r.stdout


def test_gcs_flies_the_modes_in_lockstep(tmp_path):
    with flying_stack(tmp_path, PACED) as fw, fw.client() as c:
        ok(fw.gcs("upload", "ground"))
        w = Watch(c)
        assert "not armed" in refused(fw.gcs("takeoff", "4"))
        assert "not armed" in refused(fw.gcs("goto", "1", "1"))
        ok(fw.gcs("arm"))
        assert ok(fw.gcs("takeoff", "4")).startswith("takeoff: ACCEPTED")
        w.until(lambda: w.mode == "AUTO.LOITER" and abs(w.r[2] - 4.0) < 0.2)
        assert "takeoff refused" in refused(fw.gcs("takeoff", "6"))

        ok(fw.gcs("goto", "10", "-5", "6", "--yaw", "90"))  # 10 m north, 5 m west
        w.until(lambda: math.dist(w.r, (-5.0, 10.0, 6.0)) < 0.3)
        ok(fw.gcs("goto", "-200", "0"))  # far south, keeping the height ...
        w.until(lambda: w.r[1] < 5.0)
        ok(fw.gcs("hold"))  # ... stopped on the way (a goto is AUTO.LOITER too)
        stop_t = time.monotonic()
        while time.monotonic() - stop_t < 1.0:  # lockstep: several simulated seconds
            w.pump()
        y = w.r[1]
        stop_t = time.monotonic()
        while time.monotonic() - stop_t < 1.0:
            w.pump()
        assert abs(w.r[1] - y) < 0.5 and w.r[1] > -150.0  # it holds, far from the target
        assert abs(w.r[2] - 6.0) < 0.3

        ok(fw.gcs("mode", "rtl"))
        w.until(lambda: w.mode == "AUTO.RTL")
        w.until(lambda: not w.armed, timeout=120.0)
        assert math.hypot(w.r[0], w.r[1]) < 0.3 and w.r[2] < 0.05  # home, on the ground

        assert "unknown mode" in fw.gcs("mode", "acro").stderr
        r = fw.gcs("land")
        assert "not flying" in refused(r)


def test_gcs_land_from_a_takeoff_disarms_after_touchdown(tmp_path):
    with flying_stack(tmp_path, PACED) as fw, fw.client() as c:
        ok(fw.gcs("upload", "ground"))
        ok(fw.gcs("param", "set", "COM_DISARM_LAND", "1"))
        w = Watch(c)
        ok(fw.gcs("arm"))
        ok(fw.gcs("takeoff"))  # MIS_TAKEOFF_ALT: 2.5 m
        w.until(lambda: w.mode == "AUTO.LOITER" and w.r[2] > 2.3)
        ok(fw.gcs("land"))
        w.until(lambda: not w.armed)
        assert w.r[2] < 0.05
        texts = c.statustexts
        assert any(t.startswith("landed at") for t in texts), texts
        assert any("disarmed 1 s after landing" in t for t in texts), texts
        hb = fw.heartbeat()
        assert not hb.base_mode & ARMED and hb.system_status == M.MAV_STATE_STANDBY
