"""The plant bridge as a real process on real UDP: protocol, physics, robustness, CLI.

Each test starts ``python -m sim_bridge.bridge`` and plays the firmware with a UdpLink
(tests.harness.bridge: BridgeProc, FakeFirmware): it sends HEARTBEAT, receives ODOMETRY and
answers with HIL_ACTUATOR_CONTROLS (fcu.mavlink.plant_messages). Frames on the
wire are NED/FRD; fcu.mavlink.plant_messages.measurement_from_odometry brings them back to ENU/FLU.
The Bridge class in process is tested in tests/unit/test_bridge.py.
"""

from __future__ import annotations

import math
import random
import signal
import socket
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fcu.contracts import ActuatorOutputs, Wrench
from fcu.mavlink import plant_messages as wire
from fcu.mavlink.link import UdpLink
from tests.harness.bridge import HOVER, INITIAL, Z0, BridgeProc, FakeFirmware, G, state_of
from tests.harness.stack import ROOT, bridge_popen, kill


# -- protocol ---------------------------------------------------------------------------------
def test_silent_until_heartbeat_then_frame_zero_and_own_heartbeat() -> None:
    with BridgeProc("paper", "--rate", "500", quiet=False) as b:
        b.wait_line(r"listening on")
        fw = FakeFirmware(b.port)
        try:
            # the bridge learns our address from these, but must wait for a HEARTBEAT
            t_end = time.monotonic() + 0.3
            while time.monotonic() < t_end:
                fw.answer(0, HOVER)
                fw.link.send(mavlink.MAVLink_param_request_list_message(1, 51))
                assert fw.odometry(0.05) is None
            assert not fw.heartbeats
            m0 = fw.connect()
            assert m0.time_usec == 0
            assert state_of(m0) == pytest.approx(INITIAL, abs=1e-12)
            assert m0.frame_id == mavlink.MAV_FRAME_LOCAL_NED
            fw.odometry(0.1)  # resends while we do not answer; collects the HEARTBEAT
            assert fw.heartbeats, "no HEARTBEAT from the bridge"
            hb = fw.heartbeats[0]
            assert hb.type == mavlink.MAV_TYPE_GENERIC
            assert hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID
            assert hb.get_srcComponent() == 51
        finally:
            fw.close()
        rc, _ = b.terminate()
        assert rc == 0


def test_lockstep_time_hold_hover_and_free_fall() -> None:
    with BridgeProc("paper", "--rate", "500") as b:
        fw = FakeFirmware(b.port)
        try:
            m = fw.connect()
            assert m.time_usec == 0
            # disarmed, or armed without auto: the test stand holds the initial state
            for armed, auto in [(False, True)] * 40 + [(True, False)] * 10 + [(False, False)] * 5:
                t = m.time_usec
                m = fw.step(m, u=0.0, armed=armed, auto=auto)
                assert m.time_usec == t + 2000
                assert state_of(m) == pytest.approx(INITIAL, abs=1e-12)
            # armed & auto with u = m g: hover
            for _ in range(100):
                t = m.time_usec
                m = fw.step(m, u=HOVER)
                assert m.time_usec == t + 2000
            s = state_of(m)
            assert abs(s[2] - Z0) < 1e-6 and abs(s[5]) < 1e-6
            assert max(abs(x) for x in s[6:]) == 0.0
            # u = 0: free fall z0 - g t^2 / 2 (float32 on the wire)
            t_fall = m.time_usec
            for _ in range(100):
                m = fw.step(m, u=0.0)
                t = (m.time_usec - t_fall) / 1e6
                s = state_of(m)
                assert s[2] == pytest.approx(Z0 - 0.5 * G * t * t, abs=2e-6)
                assert s[5] == pytest.approx(-G * t, abs=2e-6)
            assert m.time_usec == 255 * 2000
        finally:
            fw.close()
        rc, dt = b.terminate()
        assert rc == 0 and dt < 2.0
        s = b.summary()
        assert s["frames"] == 255 and s["sim"] == pytest.approx(0.51)
        assert s["bad"] == 0 and s["mismatches"] == 0


def test_resend_stale_and_firmware_switch() -> None:
    with BridgeProc("paper", "--rate", "500", "--resend-timeout", "0.05") as b:
        fw = FakeFirmware(b.port)
        fw2 = FakeFirmware(b.port)
        try:
            m = fw.connect()
            m = fw.step(m, u=HOVER)
            m = fw.step(m, u=HOVER)
            t = m.time_usec
            assert t == 4000
            # silence: the same frame again after the timeout, and again
            t_sent = time.monotonic()
            r = fw.odometry(1.0)
            assert r is not None and r.time_usec == t
            assert time.monotonic() - t_sent > 0.03
            assert r.get_payload() == m.get_payload()
            r = fw.odometry(1.0)
            assert r is not None and r.time_usec == t
            # a stale reply does not advance
            fw.answer(t - 2000, u=HOVER)
            fw.answer(t + 2000, u=HOVER)
            for _ in range(2):
                r = fw.odometry(1.0)
                assert r is not None and r.time_usec == t
            # a new firmware takes over: it gets the pending frame at once, the old one nothing
            fw2.heartbeat()
            r = fw2.odometry(0.04)
            assert r is not None and r.time_usec == t
            fw.answer(t, u=HOVER)  # the old firmware is no longer heard
            r = fw2.odometry(1.0)
            assert r is not None and r.time_usec == t
            m = fw2.step(r, u=HOVER)
            assert m.time_usec == t + 2000
        finally:
            fw.close()
            fw2.close()
        rc, _ = b.terminate()
        assert rc == 0
        s = b.summary()
        assert s["frames"] == 3 and s["resends"] >= 3 and s["stale"] == 2


def _run_sequence(b: BridgeProc, n: int, hiccups: bool) -> list[bytes]:
    """Answer ``n`` frames with a fixed pseudo-random command sequence; return the payloads."""
    rng = random.Random(1234)
    fw = FakeFirmware(b.port)
    out = []
    try:
        m = fw.connect()
        out.append(bytes(m.get_payload()))
        for i in range(n):
            u = HOVER + rng.uniform(-2.0, 2.0)
            tau = tuple(rng.uniform(-2e-4, 2e-4) for _ in range(3))
            if hiccups and i in (20, 60):
                time.sleep(0.07)  # > resend timeout: the frame is resent
                fw.answer(m.time_usec + 2000, u=u)  # and a stale reply on top
            m = fw.step(m, u=u, tau=tau, armed=i >= 5)
            out.append(bytes(m.get_payload()))
    finally:
        fw.close()
    return out


def test_lockstep_is_deterministic() -> None:
    with BridgeProc("paper", "--rate", "500") as b1, BridgeProc("paper", "--rate", "500") as b2:
        res: dict[int, list[bytes]] = {}
        th = threading.Thread(target=lambda: res.__setitem__(2, _run_sequence(b2, 200, True)))
        th.start()
        res[1] = _run_sequence(b1, 200, False)
        th.join(10)
        assert len(res[1]) == len(res[2]) == 201
        assert res[1] == res[2]
        assert len(set(res[1])) == 201  # the vehicle moved
        for b in (b1, b2):
            assert b.terminate()[0] == 0
        assert b2.summary()["resends"] >= 2 and b1.summary()["frames"] == 200


# -- lifecycle and robustness ------------------------------------------------------------------
@pytest.mark.parametrize("sig,connected", [(signal.SIGTERM, True), (signal.SIGTERM, False),
                                           (signal.SIGINT, True)])
def test_signal_stops_cleanly_with_summary(sig: int, connected: bool) -> None:
    with BridgeProc("paper", "--rate", "500") as b:
        fw = FakeFirmware(b.port)
        try:
            if connected:
                m = fw.connect()
                for _ in range(10):
                    m = fw.step(m, u=HOVER)
            else:
                time.sleep(0.4)
        finally:
            fw.close()
        rc, dt = b.terminate(sig)
        assert rc == 0 and dt < 2.0
        lines = [s for s in b.lines if s.strip()]
        assert len(lines) == 1, lines  # --quiet: the summary only
        for key in ("frames=", "sim=", "resends=", "stale=", "bad=", "wall="):
            assert key in lines[0]
        assert b.summary()["frames"] == (10 if connected else 0)


def test_bad_command_line_exits_2_with_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "heavy.toml"
    text = (ROOT / "sim_bridge" / "scenarios" / "paper.toml").read_text()
    bad.write_text(text.replace("m = 2.0", "m = -2.0", 1))
    cases = [
        (["--mass", "-1"], "--mass"),
        (["--mass", "nan"], "--mass"),
        (["--rate", "0"], "--rate"),
        (["--rate", "abc"], "--rate"),
        (["--inertia", "0.005", "0", "0.005"], "--inertia"),
        (["--pos", "0", "0", "inf"], "--pos"),
        (["--substeps", "0"], "--substeps"),
        (["--resend-timeout", "-0.1"], "--resend-timeout"),
        (["--cpu", "4096"], "--cpu"),
        (["--cpu", "one"], "--cpu"),
        (["no_such_scenario"], "no_such_scenario"),
        ([str(bad)], "vehicle.m"),
    ]
    procs = [(bridge_popen(*args), name) for args, name in cases]
    try:
        for p, name in procs:
            out, err = p.communicate(timeout=10)
            assert p.returncode == 2, (name, err)
            lines = err.strip().splitlines()
            assert len(lines) == 1 and name in lines[0], (name, err)
            assert out == ""
    finally:
        for p, _ in procs:
            kill(p)


def test_garbage_and_odd_messages_do_not_break_lockstep() -> None:
    rng = random.Random(7)
    with BridgeProc("paper", "--rate", "500") as b:
        fw = FakeFirmware(b.port)
        intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            m = fw.connect()
            for _ in range(5):
                m = fw.step(m)
            # random bytes, MAVLink-looking prefixes and truncated frames, from two sockets
            valid = fw.link.pack(wire.actuator_message(ActuatorOutputs(
                m.time_usec, Wrench(5.0, (0, 0, 0)), True, True, True)))
            for i in range(300):
                n = rng.randrange(0, 300)
                data = bytes(rng.randrange(256) for _ in range(n))
                if i % 3 == 0:
                    data = b"\xfd" + data
                if i % 10 == 0:
                    data = valid[: rng.randrange(1, len(valid))]
                sender = intruder if i % 2 else fw.link.sock
                sender.sendto(data, ("127.0.0.1", b.port))
            intruder.sendto(b"", ("127.0.0.1", b.port))
            # valid but unexpected messages, and an actuator reply from a stranger
            fw.link.send(mavlink.MAVLink_param_request_list_message(1, 51))
            fw.link.send(mavlink.MAVLink_command_long_message(1, 51, 400, 0, 1, 0, 0, 0, 0, 0,
                                                              0))
            stranger = UdpLink(bind=("127.0.0.1", 0), remote=("127.0.0.1", b.port))
            stranger.send(wire.actuator_message(ActuatorOutputs(
                m.time_usec, Wrench(5.0, (0, 0, 0)), True, True, True)))
            stranger.close()
            r = fw.odometry(1.0)  # the stranger's reply did not count: a resend
            assert r is not None and r.time_usec == m.time_usec
            # an unusable command (NaN) counts as bad: idle, the state holds, time advances
            z = state_of(m)[2]
            fw.answer(m.time_usec, u=math.nan)
            m2 = fw.next_frame(m.time_usec)
            assert m2.time_usec == m.time_usec + 2000 and state_of(m2)[2] == z
            # a reply without the LOCKSTEP flag is a mismatch, but still used
            m = fw.step(m2, u=HOVER, lockstep=False)
            for _ in range(20):
                t = m.time_usec
                m = fw.step(m, u=HOVER)
                assert m.time_usec == t + 2000
            assert m.time_usec == 27 * 2000
        finally:
            fw.close()
            intruder.close()
        rc, _ = b.terminate()
        assert rc == 0
        s = b.summary()
        assert s["bad"] == 1 and s["mismatches"] == 1 and s["frames"] == 27
        assert s["ignored"] >= 3 and s["dropped"] >= 100


def test_realtime_free_runs_on_the_wall_clock() -> None:
    rate, dt_us = 200.0, 5000
    with BridgeProc("paper", "--rate", str(rate), "--realtime") as b:
        fw = FakeFirmware(b.port)
        try:
            m = fw.connect()
            frames = [m]
            t_start = time.monotonic()
            switch_t = None
            fw.answer(m.time_usec, u=HOVER, lockstep=False)
            while time.monotonic() - t_start < 0.5:
                r = fw.odometry(0.5)
                assert r is not None
                frames.append(r)
                hover = time.monotonic() - t_start < 0.2
                if not hover and switch_t is None:
                    switch_t = r.time_usec  # the first u = 0 answers this frame
                fw.answer(r.time_usec, u=HOVER if hover else 0.0, lockstep=False)
        finally:
            fw.close()
        assert 80 <= len(frames) <= 120, len(frames)
        times = [f.time_usec for f in frames]
        assert times[0] == 0
        assert all(b_ - a_ == dt_us for a_, b_ in zip(times, times[1:]))
        # hover while commanded m g, then free fall from (about) the switching frame
        assert switch_t is not None
        for f in frames:
            if f.time_usec <= switch_t:
                assert abs(state_of(f)[2] - Z0) < 1e-6
        last = frames[-1]
        fall = (last.time_usec - switch_t) / 1e6
        z = state_of(last)[2]
        # the command reaches the plant a tick or two late, more when the 2-core machine is
        # busy (seen: 12 ticks with a benchmark running beside the suite)
        late = 20 * dt_us / 1e6
        assert Z0 - 0.5 * G * fall**2 - 1e-6 <= z <= Z0 - 0.5 * G * (fall - late) ** 2 + 1e-6
        assert z < Z0 - 0.01
        rc, _ = b.terminate()
        assert rc == 0
        s = b.summary()
        assert s["mismatches"] == 0 and s["resends"] == 0


def test_lockstep_throughput() -> None:
    """A firmware answering as fast as it can: every answer advances exactly one frame (no
    stale reply); the round-trip rate is printed for the record (speed is measured
    by gcs bench, not asserted here)."""
    with BridgeProc("paper", "--rate", "500") as b:
        fw = FakeFirmware(b.port)
        try:
            m = fw.connect()
            t_first = m.time_usec
            n, t0 = 0, time.monotonic()
            while time.monotonic() - t0 < 1.0:
                m = fw.step(m, u=HOVER)
                n += 1
            rate = n / (time.monotonic() - t0)
        finally:
            fw.close()
        print(f"lockstep round trips: {rate:.0f} frames/s")
        assert n > 0 and m.time_usec == t_first + n * 2000
        rc, _ = b.terminate()
        assert rc == 0
        s = b.summary()
        assert s["stale"] == 0 and s["frames"] == n
        assert b.terminate()[0] == 0
        assert b.summary()["frames"] == n
