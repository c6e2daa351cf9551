"""Hardening against link faults (docs/faults.md), through the whole stack.

Fault injection in the bridge (--loss/--dup/--reorder/--delay, deterministic by --fault-seed);
lockstep flights through faults giving the same onboard log rows as without; the real-time
plant-link failsafe (bridge stopped with SIGSTOP, resumed with SIGCONT); tracking at 10 % loss in
real time; the ground-station link loss actions, in lockstep and in real time. The fault
injector, the frame clock and the failsafes of FirmwareCore in process are in
tests/unit/test_link_faults.py; bad options, --delay and resent frames against one process in
tests/integration/test_link_faults.py.
"""

from __future__ import annotations

import math
import os
import re
import signal
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M

from groundstation.client.vehicle import VehicleClient
from tests.harness.stack import DFA, counters, last_line, maneuver_row, onboard_rows, stack

FAULTS = ("--loss", "0.1", "--dup", "0.05", "--reorder", "0.05", "--delay", "1",
          "--fault-seed", "7", "--resend-timeout", "0.005")


COL_T, COL_RHO, COL_VS = 0, 13, 15


def fly(tmp: Path, bridge_args: tuple[str, ...], fw_args: tuple[str, ...], seconds: float,
        dfa_us: int = 20000) -> tuple[list[tuple[float, ...]], str, str]:
    """Arm, start, fly ``seconds`` of maneuver, disarm; (rows up to t = seconds, fcu exit
    line, bridge exit line)."""
    with stack(tmp, bridge_args, fw_args) as (fw, _):
        with fw.client() as c:
            assert c.set_message_interval(DFA, dfa_us) == 0
            assert c.arm() == 0 and c.start() == 0
            maneuver_row(c, seconds, timeout=60.0)
            assert c.disarm() == 0
    rows = [r for r in onboard_rows(fw) if r[0] <= seconds + 1e-9]
    return rows, last_line(fw.stderr), last_line(tmp / "bridge.stderr")


# -- lockstep: faults cost time only ----------------------------------------------------------
def test_lockstep_flight_through_faults_gives_the_same_rows(tmp_path):
    clean, _, _ = fly(tmp_path / "clean", ("paper",), (), 3.0)
    faulty, fcu_line, bridge_line = fly(tmp_path / "faulty", ("paper", *FAULTS), (), 3.0)
    assert len(clean) > 1400
    assert faulty == clean  # every float of every row
    n = counters(bridge_line)
    assert n["lost_tx"] > 50 and n["lost_rx"] > 50 and n["dup_tx"] > 10 and n["dup_rx"] > 10
    assert n["reordered_tx"] > 10 and n["reordered_rx"] > 10 and n["resends"] > 50
    assert n["delayed"] > 1400
    m = re.search(r"duplicates (\d+), resets (\d+), missed (\d+), late (\d+)", fcu_line)
    assert m and int(m[1]) > 10 and m[2] == "0" and m[3] == "0", fcu_line
    assert "non-finite 0" in fcu_line


# -- real time: the plant link failsafe --------------------------------------------------------
def test_realtime_plant_blackout_failsafe_and_recovery(tmp_path):
    fw_args = ("--mode", "realtime", "--plant-timeout", "0.3")
    with stack(tmp_path, ("paper", "--realtime"), fw_args) as (fw, bridge):
        with fw.client() as c:
            assert c.set_message_interval(DFA, 20000) == 0
            assert c.arm() == 0 and c.start() == 0
            t_before = maneuver_row(c, 1.5)[0]
            os.kill(bridge.pid, signal.SIGSTOP)
            t_stop = time.monotonic()
            critical = health = t_frozen = None
            while time.monotonic() - t_stop < 1.5:
                for m in c.recv(0.05):
                    if m.get_type() == "HEARTBEAT" and m.system_status == M.MAV_STATE_CRITICAL:
                        critical = critical or time.monotonic() - t_stop
                    elif m.get_type() == "SYS_STATUS" and critical:
                        health = m.onboard_control_sensors_health
                    elif m.get_type() == "DEBUG_FLOAT_ARRAY":
                        t_frozen = m.data[0]
            assert any(t.startswith("plant link lost: failsafe") for t in c.statustexts)
            assert critical is not None and 0.25 < critical < 1.0, critical
            # the control is unhealthy while the plant link is down; the store is fine
            control = (M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                       | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                       | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL)
            assert health is not None and health & control == 0, health
            assert health & M.MAV_SYS_STATUS_LOGGING and t_frozen is not None
            os.kill(bridge.pid, signal.SIGCONT)
            t_back = maneuver_row(c, t_frozen + 1.5, timeout=5.0)[0]
            assert "plant link back: continuing" in c.statustexts
            hb = c.wait_heartbeat()
            while hb.system_status == M.MAV_STATE_CRITICAL:  # one may still be on its way
                hb = c.wait_heartbeat()
            assert hb.system_status == M.MAV_STATE_ACTIVE
            assert c.disarm() == 0
    assert t_before < t_frozen < t_back
    rows = onboard_rows(fw)
    assert all(math.isfinite(x) for r in rows for x in r)
    # the maneuver clock froze over the blackout: no gap in t, the path continued from there
    steps = [b[COL_T] - a[COL_T] for a, b in zip(rows, rows[1:])]
    assert max(steps) < 0.1, max(steps)
    after = [r for r in rows if r[COL_T] > t_frozen]
    assert after and after[-1][COL_RHO] > after[0][COL_RHO]
    assert max(math.dist(r[1:4], r[4:7]) for r in after) < 0.6
    line = last_line(fw.stderr)
    assert "non-finite 0" in line and "failsafes 1" in line, line


@pytest.mark.slow
def test_realtime_tracking_at_ten_percent_loss(tmp_path):
    """|r - r_d| for t >= 10 s of a 20 s real-time paper flight, 10 % loss both directions,
    against the same flight without loss (the bound of docs/faults.md)."""
    rt = ("--mode", "realtime")
    ref, _, _ = fly(tmp_path / "ref", ("paper", "--realtime"), rt, 20.0, dfa_us=200000)
    lossy, fcu_line, bridge_line = fly(tmp_path / "lossy", ("paper", "--realtime", "--loss",
                                                            "0.1", "--fault-seed", "1"),
                                       rt, 20.0, dfa_us=200000)

    def err(rows):
        return [(r[COL_T], math.dist(r[1:4], r[4:7])) for r in rows if r[COL_T] >= 10.0]

    e_ref, e_loss = err(ref), err(lossy)
    max_ref, max_loss = max(e for _, e in e_ref), max(e for _, e in e_loss)
    mean_ref = sum(e for _, e in e_ref) / len(e_ref)
    mean_loss = sum(e for _, e in e_loss) / len(e_loss)
    # pointwise: the error curves at the same maneuver time (nearest row of the reference)
    j, worst = 0, 0.0
    for t, e in e_loss:
        while j + 1 < len(e_ref) and e_ref[j + 1][0] <= t:
            j += 1
        worst = max(worst, abs(e - e_ref[j][1]))
    print(f"\n|r - r_d| for 10 <= t <= 20 s: without loss max {max_ref:.5f} mean {mean_ref:.5f} m;"
          f" 10 % loss max {max_loss:.5f} mean {mean_loss:.5f} m; largest pointwise difference "
          f"{worst:.2e} m")
    n = counters(bridge_line)
    assert 0.07 < n["lost_tx"] / n["frames"] < 0.13 and 0.07 < n["lost_rx"] / n["frames"] < 0.13
    assert "non-finite 0" in fcu_line
    # the bound: on the path within 0.1 m after t = 10 s, and within 1 cm of the loss-free
    # flight at every instant
    assert max_loss < 0.1 and max_loss <= max_ref + 0.01 and mean_loss <= mean_ref + 0.01
    assert worst < 0.01


# -- ground-station link loss ------------------------------------------------------------------
def gcs_silence_flight(tmp: Path, action: str) -> tuple[list[str], list[tuple[float, ...]],
                                                        float]:
    """Lockstep flight with --gcs-timeout 2 (simulated seconds): the client stops talking for
    1.5 s wall after the start, then talks again (heartbeats at 20 Hz wall, so a 7x lockstep
    does not see silence between them); for hold it then sends continue."""
    fw_args = ("--gcs-timeout", "2", "--gcs-loss-action", action)
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                     M.MAV_STATE_ACTIVE, 3)
    with stack(tmp, ("paper",), fw_args) as (fw, _):
        with fw.client() as c:
            assert c.set_message_interval(DFA, 200000) == 0
            assert c.arm() == 0 and c.start() == 0
            # silence (nothing sent; the streamed rows are only read) until 6 s of simulated
            # time have passed, however fast or slow the machine runs the lockstep
            end, t_silent = time.monotonic() + 60.0, 0.0
            while t_silent < 6.0 and time.monotonic() < end:
                for m in c.recv(0.05):
                    if m.get_type() == "DEBUG_FLOAT_ARRAY":
                        t_silent = max(t_silent, m.data[0])
            assert t_silent >= 6.0, t_silent

            def talk(seconds: float) -> float:
                end, t = time.monotonic() + seconds, 0.0
                while time.monotonic() < end:
                    c.send(hb)
                    for m in c.recv(0.05):
                        if m.get_type() == "DEBUG_FLOAT_ARRAY":
                            t = max(t, m.data[0])
                return t

            t_talk = talk(0.5)
            if action == "hold":
                assert c.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 1) == 0
                t_cont = talk(0.5)
                assert t_cont > t_talk
            assert c.disarm() == 0
            texts = list(c.statustexts)
    return texts, onboard_rows(fw), t_talk


def _lost_at(texts: list[str], what: str) -> float:
    hits = [t for t in texts if t.startswith(f"ground station link lost: {what}")]
    assert len(hits) == 1, texts
    return float(re.search(r"t = ([\d.]+) s", hits[0])[1])


def test_gcs_loss_hold_pauses_on_the_path_until_continue(tmp_path):
    texts, rows, t_talk = gcs_silence_flight(tmp_path, "hold")
    t_lost = _lost_at(texts, "holding on the path")
    assert 2.0 <= t_lost < 3.0, t_lost  # 2 s of simulated silence after the start
    assert any(t.startswith("ground station link back: still holding") for t in texts), texts
    assert "continuing" in texts
    ramp = 2.0  # SPD_RAMP_T
    held = [r for r in rows if t_lost + ramp + 0.01 <= r[COL_T] <= t_talk]
    assert len(held) > 500
    assert all(r[COL_VS] == 0.0 for r in held)
    # held on the path: rho moves only by the path-following correction (w_s), not by v_s,
    # and the vehicle stays near r_d (a flight covers rho 0 .. 0.85 in its first 10 s)
    rhos = [r[COL_RHO] for r in held]
    assert max(rhos) - min(rhos) < 0.1, (min(rhos), max(rhos))
    assert math.dist(held[0][1:4], held[-1][1:4]) < 0.3
    assert max(math.dist(r[1:4], r[4:7]) for r in held) < 0.3
    assert rows[-1][COL_VS] > 0.0 and rows[-1][COL_RHO] > held[-1][COL_RHO]


def test_gcs_loss_continue_keeps_flying(tmp_path):
    texts, rows, t_talk = gcs_silence_flight(tmp_path, "continue")
    t_lost = _lost_at(texts, "continuing the maneuver")
    assert 2.0 <= t_lost < 3.0, t_lost
    assert "ground station link back" in texts, texts
    later = [r for r in rows if r[COL_T] > t_lost + 3.0]
    assert later and all(r[COL_VS] > 0.0 for r in later)
    assert later[-1][COL_RHO] > later[0][COL_RHO] + 0.1


# -- ground-station link loss in real time (wall-clock timeout) --------------------------------
GCS_HB = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                     M.MAV_STATE_ACTIVE, 3)


def rows_for(c: VehicleClient, seconds: float) -> list[tuple[float, float, float, float]]:
    """(wall, t, rho, v_s) of every streamed telemetry row within ``seconds`` of wall time;
    unless the client is silent (``heartbeats`` off) it sends a HEARTBEAT every 0.1 s."""
    out = []
    end = time.monotonic() + seconds
    next_hb = 0.0
    while time.monotonic() < end:
        if c.heartbeats and time.monotonic() >= next_hb:
            c.send(GCS_HB)
            next_hb = time.monotonic() + 0.1
        for m in c.recv(0.02):
            if m.get_type() == "DEBUG_FLOAT_ARRAY":
                out.append((time.monotonic(), m.data[COL_T], m.data[COL_RHO], m.data[COL_VS]))
    return out


def realtime_gcs_silence(tmp: Path, action: str, timeout: float = 0.8):
    """Real-time stack with --gcs-timeout TIMEOUT (wall) and SPD_RAMP_T 0.5 s: fly 1 s talking,
    then a silent ground station (it still listens: the firmware streams to a peer for 10 s) for
    2.5 s, then talk again; yields the client and the rows of each phase."""
    fw_args = ("--mode", "realtime", "--gcs-timeout", f"{timeout:g}", "--gcs-loss-action", action)
    with stack(tmp, ("paper", "--realtime"), fw_args) as (fw, _), fw.client() as c:
        assert c.param_set("SPD_RAMP_T", 0.5)[0]  # (replies: the link is not silent yet)
        assert c.set_message_interval(DFA, 20000) == 0
        assert c.arm() == 0 and c.start() == 0
        before = rows_for(c, 1.0)
        c.heartbeats = False
        c.send(GCS_HB)  # the last word before the silence
        t_quiet = time.monotonic()
        silent = rows_for(c, 2.5)
        texts_silent = list(c.statustexts)
        c.heartbeats = True
        c.send(GCS_HB)
        yield c, before, silent, texts_silent, t_quiet
        assert c.disarm() == 0
    assert "non-finite 0" in last_line(fw.stderr)


def _lost_wall(c: VehicleClient, silent, texts: list[str], what: str) -> tuple[float, float]:
    t_lost = _lost_at(texts, what)  # maneuver time in the STATUSTEXT
    wall = next(w for w, t, _, _ in silent if t >= t_lost)
    return t_lost, wall


def test_realtime_gcs_loss_hold_pauses_and_holds_until_continue(tmp_path):
    run = realtime_gcs_silence(tmp_path, "hold")
    c, before, silent, texts, t_quiet = next(run)
    t_lost, wall_lost = _lost_wall(c, silent, texts, "holding on the path")
    # the timeout is wall time: 0.8 s after the last message (a row every 20 ms, so +-0.05)
    assert 0.75 < wall_lost - t_quiet < 1.3, wall_lost - t_quiet
    assert before[-1][3] > 0.0 and all(r[3] > 0.0 for r in silent if r[1] < t_lost)
    held = [r for r in silent if r[1] > t_lost + 0.5 + 0.05]  # after the SPD_RAMP_T ramp
    assert len(held) > 30 and all(r[3] == 0.0 for r in held)
    # held on the path: rho moves only by the path-following correction w_s (as in lockstep)
    assert max(r[2] for r in held) - min(r[2] for r in held) < 0.1
    assert held[-1][1] > held[0][1] + 0.5  # the maneuver clock runs on (it is a pause)
    # talking again: reported, still holding; MAV_CMD_DO_PAUSE_CONTINUE continues
    still = rows_for(c, 0.5)
    assert any(t.startswith("ground station link back: still holding") for t in c.statustexts)
    assert still and all(r[3] == 0.0 for r in still)
    assert c.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 1) == 0
    resumed = rows_for(c, 1.0)
    assert resumed[-1][3] > 0.0 and resumed[-1][1] > still[-1][1]
    next(run, None)


def test_realtime_gcs_loss_continue_keeps_flying(tmp_path):
    run = realtime_gcs_silence(tmp_path, "continue")
    c, _, silent, texts, t_quiet = next(run)
    t_lost, wall_lost = _lost_wall(c, silent, texts, "continuing the maneuver")
    assert 0.75 < wall_lost - t_quiet < 1.3, wall_lost - t_quiet
    after = [r for r in silent if r[1] > t_lost]
    assert len(after) > 50 and all(r[3] > 0.0 for r in after)
    assert after[-1][2] > after[0][2]  # rho keeps moving
    rows_for(c, 0.3)
    assert "ground station link back" in c.statustexts
    next(run, None)
