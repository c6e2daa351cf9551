"""Landing through the real stack (fcu and sim-bridge processes in lockstep): a silent ground
station with --gcs-loss-action land brings the vehicle down and disarms it; MAV_CMD_NAV_LAND does
the same on request (disarmed COM_DISARM_LAND = 2 s after touchdown). FirmwareCore.land and
the plant's ground plane in one process:
tests/unit/test_landing.py.
"""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import common as M

from tests.harness.stack import onboard_rows, stack


def _until_landed(c, timeout: float = 60.0) -> list[str]:
    """STATUSTEXTs until the touchdown and the disarm COM_DISARM_LAND (2 s) later."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and not any(t.startswith("disarmed 2 s after landing")
                                             for t in c.statustexts):
        c.recv(0.05)
    return list(c.statustexts)


def _armed(c) -> bool:
    hb = c.wait_heartbeat(3.0)
    return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def test_silent_ground_station_with_land_action_lands_the_vehicle(tmp_path):
    fw_args = ("--gcs-timeout", "2", "--gcs-loss-action", "land")
    with stack(tmp_path, ("paper",), fw_args) as (fw, _), fw.client() as c:
        assert c.arm() == 0 and c.start() == 0
        c.heartbeats = False  # a silent ground station that still listens
        texts = _until_landed(c)
        c.heartbeats = True
        assert any(t.startswith("ground station link lost: landing: descending at 0.7 m/s")
                   for t in texts), texts
        assert any(t.startswith("landed at t = ") for t in texts), texts
        assert not _armed(c)
        rows = onboard_rows(fw)
    assert rows[-1][3] < 0.1  # z [m] at the last logged step: on the ground


def test_nav_land_command_lands_the_vehicle(tmp_path):
    with stack(tmp_path, ("paper",)) as (fw, _), fw.client() as c:
        r = fw.gcs("land")  # gcs land: MAV_CMD_NAV_LAND; nothing is flying
        assert r.returncode != 0 and "not flying" in r.stdout + r.stderr, r
        assert c.arm() == 0 and c.start() == 0
        time.sleep(0.5)
        r = fw.gcs("land")
        assert r.returncode == 0, r.stdout + r.stderr
        texts = _until_landed(c)
        assert any(t.startswith("landing: descending") for t in texts), texts
        assert any(t.startswith("landed at t = ") for t in texts), texts
        assert not _armed(c)
