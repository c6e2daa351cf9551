"""Hardening against link faults (docs/faults.md).

Fault injection in the bridge (--loss/--dup/--reorder/--delay, deterministic by --fault-seed);
lockstep flights through faults giving the same onboard log rows as without; the real-time
plant-link failsafe (bridge stopped with SIGSTOP, resumed with SIGCONT); tracking at 10 % loss in
real time; the ground-station link loss actions; the non-finite output failsafe of FirmwareCore.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M

from fcu.contracts import ZERO_WRENCH, ActuatorOutputs, Wrench
from fcu.control import Measurement
from fcu.mavlink import plant_messages as wire
from fcu.mavlink.link import UdpLink
from fcu.modules.core import FirmwareCore
from fcu.modules.logger import read_log
from fcu.modules.plant_link import LATE_WINDOW_US, Frame, FrameClock
from groundstation.client.vehicle import VehicleClient
from sim_bridge.bridge import Bridge, FaultInjector, FaultSpec, FaultStats
from sim_bridge.plant import PlantParams, make_state
from tests.stack import ROOT, Fw, env, free_port, start_bridge, start_fw, stop

DFA = M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY
FAULTS = ("--loss", "0.1", "--dup", "0.05", "--reorder", "0.05", "--delay", "1",
          "--fault-seed", "7", "--resend-timeout", "0.005")
COL_T, COL_RHO, COL_VS = 0, 13, 15


# -- helpers ----------------------------------------------------------------------------------
@contextmanager
def stack(tmp: Path, bridge_args: tuple[str, ...] = ("paper",),
          fw_args: tuple[str, ...] = ()) -> Iterator[tuple[Fw, subprocess.Popen]]:
    """A bridge and a firmware with plant state arriving (tests.stack.flying_stack, but the
    bridge process is handed out too)."""
    plant_port = free_port()
    bridge = start_bridge(tmp, plant_port, *bridge_args)
    fw = None
    try:
        fw = start_fw(tmp / "fw", plant_port, fw_args)
        with fw.client() as c:
            end = time.monotonic() + 5.0
            while not any(m.get_type() == "LOCAL_POSITION_NED" for m in c.recv(0.1)):
                if time.monotonic() > end:
                    pytest.fail(f"no plant state: {fw.stderr.read_text()[-300:]!r}")
        yield fw, bridge
    finally:
        if fw is not None:
            stop(fw.proc)
        if bridge.poll() is None:
            os.kill(bridge.pid, signal.SIGCONT)  # in case a test left it stopped
        stop(bridge)


def maneuver_t(c: VehicleClient, t_min: float, timeout: float = 30.0) -> float:
    """Pump until the streamed telemetry row's t passes ``t_min``; returns that t."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for m in c.recv(0.05):
            if m.get_type() == "DEBUG_FLOAT_ARRAY" and m.data[0] >= t_min:
                return float(m.data[0])
    raise AssertionError(f"the maneuver clock never reached {t_min} s")


def onboard_rows(fw: Fw) -> list[tuple[float, ...]]:
    logs = sorted((fw.dir / "logs").glob("maneuver_*.bin"))
    assert logs, "no onboard log"
    return read_log(logs[-1])[0]


def last_line(path: Path) -> str:
    return path.read_text().strip().splitlines()[-1]


def counters(line: str) -> dict[str, int]:
    return {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)\b(?!\.)", line)}


def fly(tmp: Path, bridge_args: tuple[str, ...], fw_args: tuple[str, ...], seconds: float,
        dfa_us: int = 20000) -> tuple[list[tuple[float, ...]], str, str]:
    """Arm, start, fly ``seconds`` of maneuver, disarm; (rows up to t = seconds, fcu exit
    line, bridge exit line)."""
    with stack(tmp, bridge_args, fw_args) as (fw, _):
        with fw.client() as c:
            assert c.set_message_interval(DFA, dfa_us) == 0
            assert c.arm() == 0 and c.start() == 0
            maneuver_t(c, seconds, timeout=60.0)
            assert c.disarm() == 0
    rows = [r for r in onboard_rows(fw) if r[0] <= seconds + 1e-9]
    return rows, last_line(fw.stderr), last_line(tmp / "bridge.stderr")


def hover_meas(z: float = 0.5) -> Measurement:
    return Measurement((0.0, 0.0, z), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


# -- the fault injector ------------------------------------------------------------------------
def test_fault_pattern_is_deterministic_per_seed_and_direction():
    def pattern(seed: int, direction: str, n: int = 2000) -> list[list[int]]:
        inj = FaultInjector(FaultSpec(0.1, 0.05, 0.05, 0.0, seed), FaultStats())
        return [inj.route(direction, i) for i in range(n)]

    a = pattern(3, "tx")
    assert a == pattern(3, "tx")
    assert a != pattern(4, "tx") and a != pattern(3, "rx")
    # what goes out: every datagram not lost, exactly once more if duplicated, none invented
    out = [x for group in a for x in group]
    lost = sum(1 for g in a if not g)
    assert set(out) <= set(range(2000)) and 0.05 < (2000 - len(set(out))) / 2000 < 0.15, lost
    # reorder = hold one and deliver it after the next
    inj = FaultInjector(FaultSpec(reorder=1.0), FaultStats())
    assert [inj.route("tx", i) for i in range(4)] == [[], [1, 0], [], [3, 2]]
    st = FaultStats()
    inj = FaultInjector(FaultSpec(loss=1.0, dup=1.0), st)
    assert all(inj.route("rx", i) == [] for i in range(10)) and st.lost_rx == 10
    inj = FaultInjector(FaultSpec(dup=1.0), st)
    assert inj.route("tx", 1) == [1, 1] and st.dup_tx == 1
    with pytest.raises(ValueError, match="loss"):
        FaultSpec(loss=1.5)


def test_bad_fault_options_exit_2_naming_the_option():
    cases = [("--loss", "1.5"), ("--loss", "nan"), ("--dup", "-0.1"), ("--reorder", "x"),
             ("--delay", "-1"), ("--delay", "inf"), ("--fault-seed", "-1"),
             ("--fault-seed", "1.5")]
    procs = [(subprocess.Popen([sys.executable, "-m", "sim_bridge.bridge", opt, val, "--port",
                                "0"], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, env=env(), cwd=ROOT), opt)
             for opt, val in cases]
    try:
        for p, opt in procs:
            out, err = p.communicate(timeout=20)
            lines = err.strip().splitlines()
            assert p.returncode == 2 and len(lines) == 1 and opt in lines[0], (opt, err)
    finally:
        for p, _ in procs:
            if p.poll() is None:
                p.kill()
                p.wait()


def test_delay_holds_each_state_frame_without_stalling_the_loop():
    """--delay in lockstep: every frame reaches the firmware DELAY after its reply (a queue,
    not a sleep: the bridge still answers heartbeats and replies meanwhile)."""
    delay = 0.03
    blink = UdpLink(bind=("127.0.0.1", 0))
    fwl = UdpLink(bind=("127.0.0.1", 0), remote=blink.address)
    b = Bridge(PlantParams(2.0, 9.8, (0.005, 0.005, 0.005)), make_state((0.0, 0.0, 0.5)),
               500.0, "lockstep", blink, quiet=True, faults=FaultSpec(delay=delay))
    th = threading.Thread(target=b.run, kwargs={"max_frames": 3}, daemon=True)
    th.start()
    try:
        t_reply = time.monotonic()
        fwl.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0,
                                             0, 3))
        gaps = []
        end = time.monotonic() + 5.0
        while len(gaps) < 3 and time.monotonic() < end:
            for msg, _ in fwl.recv(time.monotonic()):
                if msg.get_type() != "ODOMETRY" or msg.time_usec // 2000 != len(gaps):
                    continue
                now = time.monotonic()
                gaps.append(now - t_reply)
                fwl.send(wire.actuator_message(ActuatorOutputs(
                    msg.time_usec, Wrench(19.6, (0.0, 0.0, 0.0)), True, True, True)))
                t_reply = now
            time.sleep(0.001)
        th.join(2.0)
    finally:
        b.stop()
        blink.close()
        fwl.close()
    assert len(gaps) == 3 and all(delay <= g < delay + 0.05 for g in gaps), gaps
    assert b.fault_stats.delayed >= 3 and "delayed=" in b.summary()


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
            t_before = maneuver_t(c, 1.5)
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
            assert health == 0 and t_frozen is not None
            os.kill(bridge.pid, signal.SIGCONT)
            t_back = maneuver_t(c, t_frozen + 1.5, timeout=5.0)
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


def test_bad_failsafe_options_exit_2():
    for args, name in ((("--plant-timeout", "0"), "--plant-timeout"),
                       (("--gcs-timeout", "-1"), "--gcs-timeout"),
                       (("--gcs-timeout", "nan"), "--gcs-timeout"),
                       (("--gcs-loss-action", "rtl"), "--gcs-loss-action")):
        r = subprocess.run([sys.executable, "-m", "fcu.app", *args], capture_output=True,
                           text=True, timeout=20, cwd=ROOT, env=env())
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and name in lines[-1], (args, r.stderr)


# -- the core and the frame clock: non-finite output, late frames, failsafe, resets ---------
def test_non_finite_measurement_zeroes_outputs_and_stops_the_maneuver():
    texts, rows = [], []
    core = FirmwareCore(notify=texts.append, log_row=rows.append)
    assert core.arm() is None and core.start() is None
    w = core.step(0, hover_meas())
    assert w.u > 0 and core.running
    nan = float("nan")
    out = core.step(2000, Measurement((nan, 0.0, 0.5), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                      (0.0, 0.0, 0.0)))
    assert out == ZERO_WRENCH and not core.running and core.controller.c.nonfinite == 1
    assert texts == ["non-finite controller output: maneuver stopped, outputs zeroed"]
    assert len(rows) == 1  # the bad step is not logged
    assert core.step(4000, hover_meas()) == ZERO_WRENCH  # stays stopped


def test_frame_clock_tells_new_duplicate_late_missed_and_reset_frames():
    clock = FrameClock(2000)
    t0 = 1_000_000
    assert [clock.classify(t0 + k * 2000) for k in range(5)] == [Frame.NEW] * 5
    assert clock.classify(t0 + 8000) is Frame.DUPLICATE  # a resend of the newest
    assert clock.classify(t0 + 6000) is Frame.LATE  # a reordered datagram: the newer is in use
    assert clock.classify(t0 + 14000) is Frame.NEW and clock.c.missed == 2
    assert clock.classify(t0 + 14000 - LATE_WINDOW_US) is Frame.LATE  # at the window's edge
    restart = t0 + 14000 - LATE_WINDOW_US - 2000
    assert clock.classify(restart) is Frame.RESET  # beyond it
    assert clock.classify(restart + 2000) is Frame.NEW  # the new clock goes on
    c = clock.c
    assert (c.frames, c.duplicates, c.late, c.resets, c.missed) == (11, 1, 2, 1, 2)
    # a changed reset counter is a restarted plant whatever its time says
    clock = FrameClock(2000)
    assert clock.classify(0, 3) is Frame.NEW and clock.classify(2000, 3) is Frame.NEW
    assert clock.classify(4000, 4) is Frame.RESET and clock.c.resets == 1


def test_failsafe_freezes_the_maneuver_clock_and_the_controller():
    core = FirmwareCore()
    assert core.arm() is None and core.start() is None
    for k in range(5):
        core.step(k * 2000, hover_meas())
    # failsafe: hover thrust of the estimated mass, no torque, nothing advances
    w = core.failsafe_hold()
    assert w.u == pytest.approx(9.8 / core.st.k_hat) and w.tau == (0.0, 0.0, 0.0)
    assert core.failsafes == 1 and core.failsafe_hold() == w and core.failsafes == 1
    assert core.status().failsafe
    t_frozen = core.t
    core.failsafe_clear()
    assert not core.status().failsafe
    core.step(8000 + 2_000_000, hover_meas())  # 2 s later
    assert core.t == pytest.approx(t_frozen + 0.002)
    core.step(8000 + 2_002_000, hover_meas())
    assert core.t == pytest.approx(t_frozen + 0.004)


def test_a_plant_reset_stops_the_maneuver():
    texts = []
    core = FirmwareCore(notify=texts.append)
    assert core.arm() is None and core.start() is None
    for k in range(100):
        core.step(1_000_000 + k * 2000, hover_meas())
    core.plant_reset()
    assert core.step(0, hover_meas()) == ZERO_WRENCH and not core.running and core.armed
    assert texts == ["plant reset detected (time went backwards): maneuver stopped"]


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


def test_a_resent_frame_gets_the_answer_it_had_even_after_arming(tmp_path):
    """Lockstep: the firmware answers frame k disarmed, the answer is lost, the vehicle is
    armed and started, the bridge resends frame k: the firmware must answer it exactly as
    before (disarmed), or the plant would integrate frame k with the old zero output and the
    maneuver would start from a fallen state (seen as a rare hash change of a lossy flight)."""
    plant = UdpLink(bind=("127.0.0.1", 0))
    try:
        fw = start_fw(tmp_path / "fw", plant.address[1])
        try:
            state = make_state((0.0, 0.0, 0.5))

            def frame(k: int) -> bytes:
                plant.send_bytes(wire.encode_odometry(plant, k * 2000, state), fw_addr)
                end = time.monotonic() + 5.0
                while time.monotonic() < end:
                    for data, _ in plant.recv_datagrams():
                        got = wire.decode_actuators(plant, data)
                        if got is not None and got[0] == k * 2000:
                            return data
                    time.sleep(0.001)
                pytest.fail(f"no answer to frame {k}")

            end = time.monotonic() + 5.0  # the firmware's HEARTBEAT gives its plant address
            fw_addr = None
            while fw_addr is None and time.monotonic() < end:
                for _, addr in plant.recv(0.0):
                    fw_addr = addr
                time.sleep(0.01)
            assert fw_addr is not None
            for k in range(3):
                frame(k)
            first = frame(3)
            assert not wire.decode_actuators(plant, first)[2].armed
            with fw.client() as c:
                assert c.arm() == 0 and c.start() == 0
            again = frame(3)  # the resend: the same answer, byte for byte
            assert again == first
            nxt = wire.decode_actuators(plant, frame(4))[2]
            assert nxt.armed and nxt.auto  # the next new frame: armed and flying
        finally:
            stop(fw.proc)
    finally:
        plant.close()
