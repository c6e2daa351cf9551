"""The firmware flies in a simulator nobody here wrote: RotorPy's PX4Multirotor, its class as
shipped (driven by sim_bridge.rotorpy_runner), the plant of ``fcu --plant-api px4`` over PX4's
simulator API on real TCP; a ground station on real UDP takes it up from the ground, along a
short path and down, and RotorPy's own state says what happened.

The flight is the steps a pilot would take, one function each: MAV_CMD_MISSION_START of
rotorpy-quadx's waypoint mission with the vehicle on the ground, which takes off first (to
MIS_TAKEOFF_ALT = the mission's 1.5 m, as PX4 inserts a takeoff), then MAV_CMD_NAV_LAND.

Bounds, measured (``gcs sitl rotorpy-quadx``, docs/robustness.md): RotorPy's position stayed
within 0.375 m of the flown path (0.04 m horizontally): the vertical part is the paper's
sigma-modification offset, g / (c1 g^2 m^2 + 1 + c1 c2) = 0.39 m above the path in a hover of
this 1 kg vehicle with the paper's gains. The test allows 0.45 m and 0.15 m horizontally.
"""

from __future__ import annotations

import json
import time

import numpy as np
from pymavlink.dialects.v20 import common as M

from fcu.modules.navigator.mission import build_plan
from groundstation.client.upload import upload_scenario
from groundstation.client.vehicle import VehicleClient
from sim_bridge.scenario import load_scenario
from tests.harness.rotorpy import read_state, require_rotorpy, start_runner
from tests.harness.stack import (
    ARMED,
    free_port,
    free_ports,
    live_processes,
    port_args,
    run_gcs,
    stack_pids,
    start_fw,
    stop,
)

PATH_BOUND_M = 0.45  # RotorPy's distance to the flown path (measured 0.375 m)
HORIZONTAL_BOUND_M = 0.15  # its horizontal part (measured 0.04 m)
LANDED_Z_M = 0.02  # RotorPy's ground is z = 0; the firmware disarms at LND_ALT + 0.02 m


def take_off(client: VehicleClient) -> None:
    """Leave the ground: arm and MAV_CMD_MISSION_START of the uploaded mission, which takes off
    first (retried until the firmware has the simulator's first state: RotorPy takes seconds
    to import)."""
    assert client.arm() == 0, client.statustexts
    end = time.monotonic() + 60.0
    while client.start() != 0:
        assert time.monotonic() < end, client.statustexts
        time.sleep(0.2)


def fly_the_path(client: VehicleClient, until_t: float, timeout: float = 120.0) -> None:
    """Follow the maneuver clock (the streamed telemetry row) to ``until_t`` [s]."""
    client.set_message_interval(M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY, 100_000)
    end = time.monotonic() + timeout
    t = 0.0
    while t < until_t:
        assert time.monotonic() < end, f"the maneuver clock stopped at {t} s"
        for m in client.recv(0.1):
            if m.get_type() == "DEBUG_FLOAT_ARRAY" and m.name.rstrip("\0") == "maneuver":
                t = max(t, float(m.data[0]))


def land(client: VehicleClient, timeout: float = 120.0) -> None:
    """MAV_CMD_NAV_LAND (the firmware's landing), then wait for it to disarm on touchdown."""
    assert client.command(M.MAV_CMD_NAV_LAND) == 0, client.statustexts
    end = time.monotonic() + timeout
    while True:
        assert time.monotonic() < end, "no touchdown"
        for m in client.recv(0.1):
            if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 \
                    and not m.base_mode & ARMED:
                return


def path_distances(sc, x, y, z):
    """Each position's distance to the flown path (the takeoff's vertical line from the
    ground, then the mission's spline), and its horizontal part."""
    plan = build_plan(sc.mission_items(), sc.params)
    spline = [plan.path.eval(r)[0] for r in np.linspace(0.0, plan.knots[-1], 3000)]
    climb = [(spline[0][0], spline[0][1], h) for h in np.linspace(0.0, spline[0][2], 300)]
    P = np.array(climb + spline)
    X = np.column_stack([x, y, z])
    d = np.array([np.min(np.linalg.norm(P - p, axis=1)) for p in X])
    dh = np.array([np.min(np.linalg.norm(P[:, :2] - p[:2], axis=1)) for p in X])
    return d, dh


def test_firmware_flies_in_rotorpy_up_along_a_path_and_down(tmp_path):
    require_rotorpy()
    sc = load_scenario("rotorpy-quadx")
    port = free_port()
    runner = start_runner(tmp_path, port, "rotorpy-quadx")
    fw = start_fw(tmp_path / "fw", plant_port=port,
                  extra=("--plant-api", "px4", "--rate", f"{sc.rate:g}"))
    try:
        with fw.client() as client:
            res, items = upload_scenario(client, sc)
            assert res.ok and items == len(sc.mission_items()), res.refusals()
            take_off(client)
            fly_the_path(client, sc.duration)
            land(client)
            texts = list(client.statustexts)
    finally:
        stop(fw.proc)
        stop(runner)
    assert runner.returncode == 0 and fw.proc.returncode == 0
    summary = (tmp_path / "rotorpy.log").read_text().strip().splitlines()[-1]
    assert summary.startswith("rotorpy-runner: stopped:"), summary
    assert any(t.startswith("landed at") for t in texts), texts

    s = read_state(tmp_path / "state.csv")  # RotorPy's own state, every step
    t, x, y, z = (np.array(s[k]) for k in ("t", "x", "y", "z"))
    assert z[0] == 0.0 and z.max() > 1.4, z.max()  # it climbed (the path is at 1.5 m)
    start = np.argmax(z > 0.05)  # off the ground
    flying = (t >= t[start]) & (t <= t[start] + sc.duration - 1.0)
    d, dh = path_distances(sc, x[flying], y[flying], z[flying])
    assert d.max() < PATH_BOUND_M and dh.max() < HORIZONTAL_BOUND_M, (d.max(), dh.max())
    assert x.max() > 1.9 and y.max() > 1.6  # it flew the path: east, then north
    speed = np.linalg.norm([s["vx"][-1], s["vy"][-1], s["vz"][-1]])
    assert z[-1] <= LANDED_Z_M and speed < 0.05, (z[-1], speed)  # on the ground, at rest
    # disarmed: the firmware commands every motor to zero, RotorPy's rotors run down
    w_end = [s[f"w{i}"][-1] for i in range(1, 5)]
    assert max(w_end) < 0.5 * max(s["w1"]), w_end
    # and RotorPy had its replies: a step without one flies on zero motor commands
    replied = np.array(s["replied"])
    assert replied[:-1].mean() > 0.99, f"{int((replied == 0).sum())} steps without a reply"


def test_gcs_sitl_rotorpy_quadx_end_to_end(tmp_path):
    """The launcher path: ``gcs sitl rotorpy-quadx`` starts RotorPy's runner and fcu, flies the
    mission, lands, stops both, and writes the outputs and RotorPy's state."""
    require_rotorpy()
    ports = free_ports(3)
    out = tmp_path / "out"
    r = run_gcs("sitl", "rotorpy-quadx", "--out", str(out), "--duration", "6", *port_args(ports),
                timeout=280)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "sitl: landed at" in r.stdout and "rotorpy-runner: stopped" in r.stdout, r.stdout
    for f in ("telemetry.csv", "summary.json", "flight.tlog", "rotorpy_state.csv",
              "rotorpy.log", "fcu.log"):
        assert (out / f).stat().st_size > 0, f
    assert "PX4 simulator API over TCP" in (out / "fcu.log").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["simulator"] == "rotorpy" and summary["until"] == 6.0
    assert summary["t_end"] > 6.0  # the rows go on through the landing
    s = read_state(out / "rotorpy_state.csv")
    assert max(s["z"]) > 1.0 and s["z"][-1] <= LANDED_Z_M
    assert stack_pids(ports) == []
    assert not [cmd for _, cmd in live_processes()
                if "rotorpy_runner" in cmd and str(ports[0]) in cmd], "the runner outlived gcs"
