"""COMMAND_LONG on the real firmware process: each command accepted or refused with the right
COMMAND_ACK result and a STATUSTEXT reason; pause holds the vehicle on the path, continue
resumes; reboot re-reads the persisted parameters."""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import common as M

from fcu.mavlink.params_file import read_params, write_params
from groundstation.client.vehicle import VehicleClient, f32
from tests.harness.stack import DFA, flying_stack, maneuver_row

RHO = 13  # index of rho in the telemetry row


def rows_for(c: VehicleClient, seconds: float) -> list[list[float]]:
    """Telemetry rows (DEBUG_FLOAT_ARRAY 'maneuver') received over ``seconds`` of wall time."""
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for m in c.recv(0.05):
            if m.get_type() == "DEBUG_FLOAT_ARRAY" and m.name.rstrip("\0") == "maneuver":
                out.append(list(m.data[:21]))
    return out


def test_commands_accepted_and_refused(tmp_path):
    with flying_stack(tmp_path) as fw, fw.client() as c:
        ok, denied = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED
        assert c.command(M.MAV_CMD_MISSION_START) == denied  # not armed
        assert "not armed" in c.statustexts[-1]
        assert c.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 0) == denied  # not running
        assert "not running" in c.statustexts[-1]
        assert c.command(M.MAV_CMD_NAV_TAKEOFF) == denied  # not armed
        assert c.command(M.MAV_CMD_DO_SET_SERVO) == M.MAV_RESULT_UNSUPPORTED
        assert c.arm() == ok
        assert c.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == denied  # armed
        assert "disarm first" in c.statustexts[-1]
        assert c.start() == ok
        assert c.start() == denied  # already running
        assert c.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 1) == denied  # not paused
        assert c.set_message_interval(DFA, 20000) == ok
        assert c.set_message_interval(M.MAVLINK_MSG_ID_POWER_STATUS, 20000) == denied

        # pause: v_s ramps to zero over SPD_RAMP_T = 2 s, then rho stops; continue: it moves
        maneuver_row(c, 25.0)  # v_s = 0.2 sin(0.05 t) / |r_d^rho| is well away from zero here
        assert c.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 0) == ok
        r0 = maneuver_row(c, rows_for(c, 0.1)[-1][0] + 4.0)
        r1 = maneuver_row(c, r0[0] + 4.0)
        assert abs(r1[RHO] - r0[RHO]) < 0.02, (r0[RHO], r1[RHO])  # holding (w_s decays)
        assert abs(r1[14]) < 0.01  # rho_dot
        assert c.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 1) == ok
        r2 = maneuver_row(c, r1[0] + 4.0)
        assert r2[RHO] - r1[RHO] > 0.5, (r1[RHO], r2[RHO])
        assert c.disarm() == ok
        texts = " | ".join(c.statustexts)
        for word in ("armed", "maneuver started", "paused", "continuing", "disarmed"):
            assert word in texts


def test_reboot_rereads_persisted_parameters(tmp_path):
    with flying_stack(tmp_path) as fw, fw.client() as c:
        ok, _, _ = c.param_set("MAN_C3", 0.7)
        assert ok
        stored = read_params(fw.dir / "p.params")
        assert stored["MAN_C3"] == f32(0.7)
        # change the persisted file behind the firmware's back: reboot must read it
        stored["MAN_C3"] = 0.55
        write_params(fw.dir / "p.params", stored)
        assert c.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == M.MAV_RESULT_ACCEPTED
        time.sleep(0.2)
        assert abs(c.param_get("MAN_C3") - 0.55) < 1e-6
        assert any("rebooting" in t for t in c.statustexts)
        assert c.arm() == M.MAV_RESULT_ACCEPTED  # the firmware works after the reboot
        assert c.start() == M.MAV_RESULT_ACCEPTED


def test_gcs_watch_shows_the_flight(tmp_path):
    """gcs watch, with stdout not a terminal, prints one plain line per second."""
    with flying_stack(tmp_path) as fw, fw.client() as c:
        r = fw.gcs("upload", "square")
        assert r.returncode == 0, r.stderr
        assert c.arm() == M.MAV_RESULT_ACCEPTED and c.start() == M.MAV_RESULT_ACCEPTED
        r = fw.gcs("watch", "--duration", "2.5")
        assert r.returncode == 0, r.stderr
        lines = r.stdout.strip().splitlines()
        assert len(lines) >= 2
        last = lines[-1]
        for part in ("state ARMED AUTO.MISSION", "r (ENU) [m] (", "m_hat [kg] ", "mission item",
                     "|eta - eta_d| [rad] 0.", "link heartbeat"):
            assert part in last, last


def test_saturations_are_counted_and_streamed(tmp_path):
    """A thrust limit below hover saturates u; the count reaches the ground station."""
    with flying_stack(tmp_path) as fw, fw.client() as c:
        ok, _, reason = c.param_set("LIM_THR_MAX", 15.0)
        assert ok, reason
        assert c.arm() == M.MAV_RESULT_ACCEPTED and c.start() == M.MAV_RESULT_ACCEPTED
        sat = 0.0
        end = time.monotonic() + 15.0
        while time.monotonic() < end and sat <= 0.0:
            for m in c.recv(0.05):
                if m.get_type() == "NAMED_VALUE_FLOAT" and m.name.rstrip("\0") == "sat_count":
                    sat = m.value
        assert sat > 0.0
        assert c.disarm() == M.MAV_RESULT_ACCEPTED
    assert "saturations: thrust" in fw.stderr.read_text()
