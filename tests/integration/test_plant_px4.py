"""``fcu --plant-api px4``: the firmware process against a simulator speaking PX4's simulator API
over real TCP (tests.harness.px4sim): it connects to the listening simulator (retrying until it
listens), greets it with a HEARTBEAT, answers each HIL_SENSOR frame once with PX4's
HIL_ACTUATOR_CONTROLS (motor commands, mode and lockstep flag), takes its home from the first
fix, survives garbage, and starts over with a restarted simulator."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from groundstation.client.vehicle import VehicleClient
from tests.harness.px4sim import FakePx4Sim
from tests.harness.stack import ARMED, free_port, run_fcu, start_fw, stop, wait_for

DT = 4000  # [us] 250 Hz, as RotorPy runs


def test_fcu_px4_refuses_real_time_and_bad_plant_api():
    r = run_fcu("--plant-api", "px4", "--mode", "realtime")
    assert r.returncode == 2 and "--plant-api" in r.stderr and "lockstep" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = run_fcu("--plant-api", "gazebo")
    assert r.returncode == 2 and "--plant-api" in r.stderr


def fly_frames(sim: FakePx4Sim, t0: int, n: int, **state) -> list[M.MAVLink_message]:
    """n lockstep frames from t0, each answered before the next is sent (as a lockstep
    simulator waits); the answers."""
    out = []
    for k in range(n):
        t = t0 + k * DT
        sim.frame(t, **state)
        c = sim.controls()
        assert c.time_usec == t
        out.append(c)
    return out


def test_px4_link_lockstep_answers_home_garbage_and_restart(tmp_path):
    sim_port = free_port()
    fw = start_fw(tmp_path, plant_port=sim_port, extra=("--plant-api", "px4", "--rate", "250"))
    sim = FakePx4Sim(sim_port)  # listening after the firmware started: it must retry
    client = None
    try:
        first = sim.accept()
        assert first.get_type() == "HEARTBEAT"  # PX4 greets its simulator with one first
        sim.wait(lambda m: m.get_type() == "COMMAND_LONG"
                 and m.command == M.MAV_CMD_SET_MESSAGE_INTERVAL
                 and m.param1 == M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION)
        # the first fix is home: a vehicle 3 m east, 4 m north, 1.5 m up of the sim's origin
        here = (3.0, 4.0, 1.5)
        answers = fly_frames(sim, 0, 20, r=here)
        for c in answers:
            assert c.mode == M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # disarmed: no ARMED bit
            assert c.flags == M.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
            assert list(c.controls) == [0.0] * 16
        client = VehicleClient("127.0.0.1", fw.port)
        client.wait_heartbeat(5.0)
        # the local position is about home: a vehicle that moved 1 m north is at y = 1 (ENU)
        client.set_message_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000)
        moved = (3.0, 5.0, 1.5)
        for k in range(20, 80):
            sim.frame(k * DT, r=moved)
            sim.controls()
            lpos = [m for m in client.recv(0.0) if m.get_type() == "LOCAL_POSITION_NED"]
            if lpos:
                break
        assert lpos, "no LOCAL_POSITION_NED"
        p = lpos[-1]
        assert (p.x, p.y, p.z) == pytest.approx((1.0, 0.0, 0.0), abs=0.02)  # NED: 1 m north

        # armed: ARMED joins CUSTOM; the maneuver has not started, so the motors stay at zero
        assert client.arm() == 0
        c = fly_frames(sim, 80 * DT, 3, r=moved)[-1]
        assert c.mode == M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | ARMED
        # a duplicate HIL_SENSOR is answered with the very same message, not stepped again
        sim.send(FakePx4Sim.sensor_msg(82 * DT))
        again = sim.controls()
        assert again.time_usec == c.time_usec and list(again.controls) == list(c.controls)

        # garbage in the stream: dropped and counted; a byte stream loses what a bogus header
        # swallows (bytes(range(256)) ends in a frame start of length 254, a few frames' worth,
        # as in PX4's parser), then the frames after it are answered again, each once
        sim.raw(b"\xfd\x09garbage\x00\xff" * 50 + bytes(range(256)))
        answered = []
        for k in range(83, 93):
            sim.frame(k * DT, r=moved)
            if not sim.no_controls(0.3):
                answered.append(k)
        assert answered == list(range(answered[0], 93)) and len(answered) >= 5, answered
        fly_frames(sim, 93 * DT, 3, r=moved)

        # the maneuver (the parameter path): the motors spin, all four, within [0, 1]
        assert client.start() == 0
        c = fly_frames(sim, 96 * DT, 10, r=moved)[-1]
        assert all(0.0 < x <= 1.0 for x in c.controls[:4]) and list(c.controls[4:]) == [0.0] * 12

        # a restarted simulator: a new connection, time from 0 again, a new home
        sim.drop()
        first = sim.accept()
        assert first.get_type() == "HEARTBEAT"
        fly_frames(sim, 0, 10, r=(0.0, 0.0, 0.0))
        assert wait_for(lambda: client.recv(0.05) is not None and any(
            "plant reset detected" in t for t in client.statustexts), 3.0)
    finally:
        if client is not None:
            client.close()
        rc = stop(fw.proc)  # before the simulator goes: one disconnect, the first one's
        sim.close()
    assert rc == 0
    err = fw.stderr.read_text()
    assert err.count("home from the simulator's first fix") == 2  # one per connection
    line = err.strip().splitlines()[-1]
    assert "duplicates 1" in line and "resets 1" in line, line
    assert "px4 link: connections 2, disconnects 1" in line, line
    assert "dropped 0" not in line  # the garbage was counted


def test_px4_link_flies_on_ground_truth_and_the_gyro():
    """The measurement the controller gets: position about home, NED cm/s velocity as ENU,
    the quaternion as ENU/FLU Euler angles, the rates from HIL_SENSOR's gyro (not from the
    state message), and a stale or missing state held."""
    from fcu.modules.plant_link_px4 import Px4PlantLink, ground_truth, sensor_rates

    eta = (0.1, -0.2, 0.7)
    st = FakePx4Sim.state_msg(1000, r=(1.0, 2.0, 3.0), v=(0.5, -0.25, 0.1), eta=eta,
                              omega=(9.0, 9.0, 9.0))
    truth = ground_truth(st)
    assert truth.v == pytest.approx((0.5, -0.25, 0.1))
    assert truth.eta == pytest.approx(eta, abs=1e-6)
    assert truth.omega == pytest.approx((9.0, 9.0, 9.0), abs=1e-6)
    gyro = sensor_rates(FakePx4Sim.sensor_msg(1000, omega=(0.1, -0.3, 0.2)))
    assert gyro == pytest.approx((0.1, -0.3, 0.2), abs=1e-6)
    assert sensor_rates(FakePx4Sim.sensor_msg(1000, fields=0b111)) is None  # accel only
    bad = FakePx4Sim.state_msg(1000)
    bad.attitude_quaternion = [math.nan, 0.0, 0.0, 0.0]
    assert ground_truth(bad) is None
    bad = FakePx4Sim.state_msg(1000)
    bad.lat = 2_000_000_000  # 200 degrees
    assert ground_truth(bad) is None

    link = Px4PlantLink(("127.0.0.1", 9), 1, DT, step=None, hold=None, on_reset=None)
    try:
        assert link.measurement(1000, None) is None  # no state yet
        link._on_state(FakePx4Sim.state_msg(0))  # the first fix is home
        link._on_state(st)
        m = link.measurement(1000 + 50_000, gyro)
        assert m.r == pytest.approx((1.0, 2.0, 3.0), abs=0.02)
        assert m.omega == gyro and m.v == truth.v
        assert link.measurement(1000 + 200_000, gyro) is None  # older than STALE_STATE_US
        assert link.c.max_state_age_us == 50_000
    finally:
        link.close()


def test_px4_link_survives_whatever_the_simulator_sends(tmp_path):
    """Random field values (NaN, infinities, out-of-range integers, times going back and
    forth) in every message the link reads, and random bytes between them: the firmware keeps
    answering each HIL_SENSOR frame it can decode, and exits 0."""
    import random

    rng = random.Random(14)
    weird = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e38, -1e38, 1e-45, 3.0]

    def f():
        return rng.choice(weird) if rng.random() < 0.5 else rng.uniform(-1e3, 1e3)

    sim_port = free_port()
    sim = FakePx4Sim(sim_port)
    fw = start_fw(tmp_path, plant_port=sim_port, extra=("--plant-api", "px4", "--rate", "250"))
    try:
        sim.accept()
        for k in range(300):
            kind = rng.randrange(4)
            t = rng.choice([k * DT, rng.randrange(2**63), 0, k * DT - 10 * DT])
            if kind == 0:
                sim.send(M.MAVLink_hil_sensor_message(
                    max(t, 0), *(f() for _ in range(12)), f(), rng.randrange(2**32),
                    rng.randrange(3)))
            elif kind == 1:
                sim.send(M.MAVLink_hil_state_quaternion_message(
                    max(t, 0), [f(), f(), f(), f()], f(), f(), f(),
                    rng.randrange(-2**31, 2**31), rng.randrange(-2**31, 2**31),
                    rng.randrange(-2**31, 2**31), *(rng.randrange(-2**15, 2**15) for _ in range(3)),
                    0, 0, 0, 0, 0))
            elif kind == 2:
                sim.send(M.MAVLink_hil_gps_message(max(t, 0), rng.randrange(256), 0, 0, 0, 0, 0,
                                                   0, 0, 0, 0, 0, 0))
            else:
                sim.raw(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80))))
        # and then a sane simulator again (from a new time origin: a reset)
        sim.drop()
        sim.accept()
        fly_frames(sim, 0, 10, r=(0.0, 0.0, 1.0))
    finally:
        rc = stop(fw.proc)
        sim.close()
    assert rc == 0
    line = fw.stderr.read_text().strip().splitlines()[-1]
    assert "unusable" in line and "px4 link: connections 2" in line, line
