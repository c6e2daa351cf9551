"""Hardening against link faults (docs/faults.md), one process or component at a time: bad fault
options of sim-bridge and bad failsafe options of fcu (exit 2 naming the option), --delay on an
in-process bridge over real UDP, and a firmware alone on a raw plant link answering a resent
frame as it did before arming. Flights through faults: tests/e2e/test_link_faults.py.
"""

from __future__ import annotations

import threading
import time

import pytest
from pymavlink.dialects.v20 import common as M

from fcu.contracts import ActuatorOutputs, Wrench
from fcu.mavlink import plant_messages as wire
from fcu.mavlink.link import UdpLink
from sim_bridge.bridge import Bridge, FaultSpec
from sim_bridge.plant import PlantParams, make_state
from tests.harness.stack import bridge_popen, kill, run_fcu, start_fw, stop


def test_bad_fault_options_exit_2_naming_the_option():
    cases = [("--loss", "1.5"), ("--loss", "nan"), ("--dup", "-0.1"), ("--reorder", "x"),
             ("--delay", "-1"), ("--delay", "inf"), ("--fault-seed", "-1"),
             ("--fault-seed", "1.5")]
    procs = [(bridge_popen(opt, val), opt) for opt, val in cases]
    try:
        for p, opt in procs:
            out, err = p.communicate(timeout=20)
            lines = err.strip().splitlines()
            assert p.returncode == 2 and len(lines) == 1 and opt in lines[0], (opt, err)
    finally:
        for p, _ in procs:
            kill(p)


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


def test_bad_failsafe_options_exit_2():
    for args, name in ((("--plant-timeout", "0"), "--plant-timeout"),
                       (("--gcs-timeout", "-1"), "--gcs-timeout"),
                       (("--gcs-timeout", "nan"), "--gcs-timeout"),
                       (("--gcs-loss-action", "rtl"), "--gcs-loss-action")):
        r = run_fcu(*args)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and name in lines[-1], (args, r.stderr)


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
