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
from groundstation.analysis.telemetry import read_csv
from groundstation.client.vehicle import VehicleClient
from tests.harness.stack import ARMED, ROOT, flying_stack, free_ports, port_args, run_gcs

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

        ok(fw.gcs("param", "set", "RTL_RETURN_ALT", "8"))  # (the ground scenario's: 30 m)
        ok(fw.gcs("param", "set", "RTL_DESCEND_ALT", "8"))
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


GROUND_MISSION = """
[mission]
speed = 5.0
speed_max = 12.0
waypoints = [{ x = 0.0, y = 0.0, z = 3.0 }, { x = 15.0, y = 0.0, z = 3.0 },
             { x = 15.0, y = 15.0, z = 5.0 }]

[run]
end = "land"
duration = 25.0
rate = 250.0
"""


def test_a_mission_from_the_ground_in_lockstep_is_deterministic(tmp_path):
    """``gcs sitl`` of the ground vehicle with a mission, free-running lockstep, twice: the
    inserted takeoff, the waypoints, the hold at the last one, the landing after the duration
    and the disarm; the same telemetry rows both times until the landing command, and r_d(t)
    with bounded jerk
    through every switch (from the onboard log, one row per 4 ms step)."""
    ground = (ROOT / "sim_bridge" / "scenarios" / "ground.toml").read_text()
    head = ground[:ground.index("[mission]")].replace('name = "ground"', 'name = "ground-mission"')
    scenario = tmp_path / "ground-mission.toml"
    scenario.write_text(head + GROUND_MISSION)
    outs = []
    for run in ("a", "b"):
        out = tmp_path / run
        r = run_gcs("sitl", str(scenario), "--out", str(out), *port_args(free_ports(3)),
                    timeout=240)
        assert r.returncode == 0, r.stdout + r.stderr
        outs.append(out)
        assert "sitl: landed at" in r.stdout, r.stdout
    # deterministic up to the duration (the landing then begins when the ground station,
    # which runs on the wall clock, sees the maneuver time pass it)
    a, b = ([ln for ln in (o / "telemetry.csv").read_text().splitlines()[1:]
             if float(ln.split(",", 1)[0]) <= 25.0] for o in outs)
    assert len(a) == 25 * 250 + 1 and a == b
    cols = read_csv(outs[0] / "telemetry.csv")
    t, x, y, z = cols["t"], cols["x"], cols["y"], cols["z"]
    pts, rd = list(zip(x, y, z)), list(zip(cols["x_d"], cols["y_d"], cols["z_d"]))
    for wp in ((0.0, 0.0, 3.0), (15.0, 0.0, 3.0), (15.0, 15.0, 5.0)):
        assert min(math.dist(p, wp) for p in rd) <= 0.1, wp  # the reference: within MIS_REACH
        assert min(math.dist(p, wp) for p in pts) < 0.5, wp  # the vehicle, at 5 m/s
    assert math.hypot(x[-1] - 15.0, y[-1] - 15.0) < 0.3 and z[-1] < 0.05  # landed there
    dt, jerk = 0.004, 0.0
    for k in range(len(t) - 3):
        if abs(t[k + 3] - t[k] - 3 * dt) > 1e-6:  # a gap in the rows
            continue
        j = [(rd[k + 3][i] - 3 * rd[k + 2][i] + 3 * rd[k + 1][i] - rd[k][i]) / dt ** 3
             for i in range(3)]
        jerk = max(jerk, math.hypot(*j))
    assert jerk < 30.0, jerk
