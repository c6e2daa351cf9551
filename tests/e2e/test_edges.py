"""The edges a hostile or careless user found (issue 11), on a flying stack: guards cut in
flight, a real-time plant that restarts, a firmware that stops for seconds."""

from __future__ import annotations

import os
import signal
import time

from pymavlink.dialects.v20 import common as M

from fcu.mavlink.text import f32
from tests.harness.stack import (
    DFA,
    last_line,
    maneuver_row,
    stack,
    start_bridge,
    stop,
)

CONTROL = (M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL)


def test_a_thrust_limit_that_would_drop_the_vehicle_is_refused_in_flight(tmp_path):
    with stack(tmp_path) as (fw, _), fw.client() as c:
        assert c.set_message_interval(DFA, 20000) == 0
        assert c.arm() == 0 and c.start() == 0
        maneuver_row(c, 0.5)
        r = fw.gcs("param", "set", "LIM_THR_MAX", "1")
        assert r.returncode == 1, r.stdout + r.stderr
        assert "holds the vehicle's weight" in r.stderr and "refused in flight" in r.stderr
        # the raw PARAM_SET of the probe: the old value echoed, the reason in a STATUSTEXT
        ok, echoed, reason = c.param_set("LIM_THR_MAX", 1.2e-38)
        assert not ok and echoed == f32(60.0) and "refused in flight" in (reason or "")
        hb = c.wait_heartbeat()
        assert hb.system_status == M.MAV_STATE_ACTIVE  # still flying
        row = maneuver_row(c, 2.0)
        assert row[3] > 0.3  # z [m]: not falling
        assert c.disarm() == 0
        r = fw.gcs("param", "set", "LIM_THR_MAX", "1")  # on the ground the ranges decide
        assert r.returncode == 0, r.stderr


def test_a_realtime_plant_restart_is_a_reset(tmp_path):
    fw_args = ("--mode", "realtime")
    with stack(tmp_path, ("paper", "--realtime"), fw_args) as (fw, bridge), fw.client() as c:
        assert c.set_message_interval(DFA, 20000) == 0
        assert c.arm() == 0 and c.start() == 0
        maneuver_row(c, 1.0)
        os.kill(bridge.pid, signal.SIGKILL)
        bridge.wait(5)
        fresh = start_bridge(tmp_path / "again", fw.plant_port, "paper", "--realtime")
        try:
            end = time.monotonic() + 10.0
            while time.monotonic() < end and not any(
                    t.startswith("plant reset detected") for t in c.statustexts):
                c.recv(0.05)
            assert any(t.startswith("plant reset detected") for t in c.statustexts), \
                c.statustexts
            hb = c.wait_heartbeat()
            assert (hb.custom_mode >> 24) & 0xFF == 3  # AUTO.LOITER: the maneuver stopped
        finally:
            stop(fw.proc)
            stop(fresh)
    line = last_line(fw.stderr)
    assert "resets 1" in line, line


def test_a_firmware_stopped_for_seconds_says_so(tmp_path):
    fw_args = ("--mode", "realtime", "--plant-timeout", "0.5")
    with stack(tmp_path, ("paper", "--realtime"), fw_args) as (fw, _), fw.client() as c:
        assert c.arm() == 0 and c.start() == 0
        time.sleep(0.5)
        os.kill(fw.proc.pid, signal.SIGSTOP)
        time.sleep(2.0)
        os.kill(fw.proc.pid, signal.SIGCONT)
        status = None
        end = time.monotonic() + 5.0
        while time.monotonic() < end and status is None:
            for m in c.recv(0.05):
                if m.get_type() == "SYS_STATUS" and any(
                        t.startswith("firmware stalled") for t in c.statustexts):
                    status = m
        texts = [t for t in c.statustexts if t.startswith("firmware stalled")]
        assert texts and "the plant flew on the last output" in texts[0], c.statustexts
        assert status is not None and status.onboard_control_sensors_health & CONTROL == 0
        assert c.disarm() == 0
    assert "stalls 1" in last_line(fw.stderr)
