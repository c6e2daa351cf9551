"""RotorPy's PX4Multirotor as the plant process: a simulator nobody here wrote, flown by the
firmware over PX4's simulator API (``fcu --plant-api px4``).

    python -m sim_bridge.rotorpy_runner [SCENARIO] [--bind ADDR] [--port 4560] [--rate HZ]
        [--state-log FILE] [--duration S] [--seed N]

RotorPy (``pip install 'rotorpy[px4]'``, this project's extra ``rotorpy``) is used as shipped:
its vehicle class ``rotorpy.vehicles.px4_multirotor.PX4Multirotor`` with its parameters
``rotorpy.vehicles.px4_sihsim_quadx_params.quad_params``. The class listens on TCP
(``tcpin:ADDR:PORT``), waits for the firmware's HEARTBEAT, then each ``step`` sends
HIL_STATE_QUATERNION and HIL_SENSOR, waits up to 10 ms for one HIL_ACTUATOR_CONTROLS, maps its
controls[0..3] to rotor speed commands (c * rotor_speed_max) and integrates 1 / rate seconds.
This runner only builds it and calls ``step`` in a loop, as RotorPy's own examples do; what
it adds is bookkeeping: the scenario's vehicle checked against RotorPy's parameters (a
scenario that describes another vehicle is refused, exit 2, nothing written), RotorPy's own
state of every step written to ``--state-log`` (CSV, RotorPy's ENU world and FLU body, its
quaternion [x, y, z, w]), and the steps on which no reply came within RotorPy's 10 ms (it then
flies the step with every motor commanded to zero) counted by watching the connection's
``recv_match`` results. RotorPy 3.0.0 sends its body rates in HIL_STATE_QUATERNION in FLU
(MAVLink reads FRD); the firmware takes the rates from HIL_SENSOR's gyro, which RotorPy sends
in FRD, so that does not reach the controller.

It runs until SIGTERM/SIGINT (or ``--duration`` simulated seconds), then prints one summary
line on stderr and exits 0. RotorPy itself is imported only here, only when this runs.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any

from fcu import frames
from fcu.platform.argtypes import OneLineParser, int_range, positive, rate_hz, udp_port
from sim_bridge.scenario import Scenario, ScenarioError, load_scenario

REPLY_TIMEOUT_S = 0.01  # RotorPy's PX4Multirotor waits this long for each reply
STATE_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "qx", "qy", "qz", "qw", "wx", "wy", "wz",
                 "w1", "w2", "w3", "w4", "replied")
TOLERANCE = 1e-9  # relative: a scenario value equals RotorPy's


def rotorpy_vehicle_values(quad_params: dict) -> dict[str, Any]:
    """What a scenario's [vehicle] must say to be RotorPy's vehicle, from its parameter dict:
    (scenario key, value) of mass, inertia, rotor layout, coefficients, lag, speeds, drag."""
    pos = quad_params["rotor_pos"]
    d = abs(float(pos["r1"][0]))
    return {"vehicle.m": quad_params["mass"], "vehicle.J": (quad_params["Ixx"],
            quad_params["Iyy"], quad_params["Izz"]), "vehicle.model": "rotors",
            "vehicle.rotor_xy": d, "vehicle.k_eta": quad_params["k_eta"],
            "vehicle.k_m": quad_params["k_m"], "vehicle.tau_m": quad_params["tau_m"],
            "vehicle.rotor_speed_min": quad_params["rotor_speed_min"],
            "vehicle.rotor_speed_max": quad_params["rotor_speed_max"],
            "vehicle.c_d": (quad_params["c_Dx"], quad_params["c_Dy"], quad_params["c_Dz"]),
            "vehicle.g": 9.81}  # RotorPy's Multirotor.g


def _quad_x_of(quad_params: dict) -> str | None:
    """Why RotorPy's rotors are not PX4's quad-X that sim_bridge.rotors models, or None."""
    d = abs(float(quad_params["rotor_pos"]["r1"][0]))
    want = {"r1": (d, -d), "r2": (-d, d), "r3": (d, d), "r4": (-d, -d)}
    for key, (x, y) in want.items():
        p = quad_params["rotor_pos"][key]
        if not (math.isclose(p[0], x) and math.isclose(p[1], y)):
            return f"rotor {key} is not at the quad-X position ({x:g}, {y:g})"
    if [int(s) for s in quad_params["rotor_directions"]] != [-1, -1, 1, 1]:
        return "rotor directions are not the quad-X's (-1, -1, 1, 1)"
    if any(quad_params.get(k, 0.0) for k in ("k_d", "k_z", "k_h", "k_flap", "Ixy", "Ixz", "Iyz")):
        return "rotor drag, inflow, lift, flapping or products of inertia are not modelled here"
    return None


def vehicle_mismatch(sc: Scenario, quad_params: dict) -> tuple[str, str] | None:
    """(scenario key, why) of the first value in which the scenario's vehicle is not RotorPy's,
    or None."""
    why = _quad_x_of(quad_params)
    if why:
        return "vehicle", f"RotorPy's vehicle: {why}"
    v = sc.vehicle
    have = {"vehicle.m": v.params.m, "vehicle.J": v.params.J, "vehicle.model": v.model,
            "vehicle.rotor_xy": v.rotors.d, "vehicle.k_eta": v.rotors.k_eta,
            "vehicle.k_m": v.rotors.k_m, "vehicle.tau_m": v.rotors.tau_m,
            "vehicle.rotor_speed_min": v.rotors.w_min, "vehicle.rotor_speed_max": v.rotors.w_max,
            "vehicle.c_d": v.drag, "vehicle.g": v.params.g}
    for key, want in rotorpy_vehicle_values(quad_params).items():
        got = have[key]
        same = (got == want if isinstance(want, str) else all(
            math.isclose(float(a), float(b), rel_tol=TOLERANCE)
            for a, b in zip(*((got, want) if isinstance(want, tuple) else ((got,), (want,))))))
        if not same:
            return key, f"is {got!r}, RotorPy's px4_sihsim_quadx_params has {want!r}"
    return None


def initial_state(sc: Scenario, num_rotors: int) -> dict:
    """RotorPy's state dict of the scenario's initial state (ENU/FLU, quaternion [x, y, z, w];
    rotors stopped on the ground, at hover speed in the air)."""
    import numpy as np

    s = sc.initial
    w, x, y, z = frames.quat_from_euler(s.phi, s.theta, s.psi)
    spin = sc.vehicle.rotors.hover_speed(sc.plant.m, sc.plant.g) if s.z > 0.0 else 0.0
    return {"x": np.array(s[0:3], dtype=float), "v": np.array(s[3:6], dtype=float),
            "q": np.array([x, y, z, w]), "w": np.array(s[9:12], dtype=float),
            "wind": np.zeros(3), "rotor_speeds": np.full(num_rotors, spin)}


class ReplyCounter:
    """The vehicle's MAVLink connection, passed through; counts the replies its recv_match
    found and missed (observation only: every call and result is the connection's own)."""

    def __init__(self, conn: Any) -> None:
        self._conn = conn
        self.replies = 0
        self.missed = 0
        self.last_replied = False

    def recv_match(self, *args: Any, **kwargs: Any) -> Any:
        msg = self._conn.recv_match(*args, **kwargs)
        if kwargs.get("type") == "HIL_ACTUATOR_CONTROLS":
            self.last_replied = msg is not None
            if msg is None:
                self.missed += 1
            else:
                self.replies += 1
        return msg

    def __getattr__(self, name: str) -> Any:
        return getattr(self._conn, name)


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="rotorpy-runner", description="RotorPy's PX4Multirotor as the plant, "
                      "over PX4's simulator API (TCP)")
    p.add_argument("scenario", nargs="?", default="rotorpy-quadx",
                   help="a scenario whose vehicle is RotorPy's px4_sihsim_quadx (default "
                        "rotorpy-quadx)")
    p.add_argument("--bind", default="127.0.0.1", help="address to listen on")
    p.add_argument("--port", type=udp_port("--port"), default=4560,
                   help="TCP port to listen on (default 4560, PX4's)")
    p.add_argument("--rate", type=rate_hz(), default=None, metavar="HZ",
                   help="steps per simulated second (default: the scenario's run.rate)")
    p.add_argument("--state-log", type=Path, default=None, metavar="FILE",
                   help="RotorPy's state of every step, as CSV")
    p.add_argument("--duration", type=positive("--duration"), default=None, metavar="S",
                   help="stop after S simulated seconds (default: run until stopped)")
    p.add_argument("--seed", type=int_range("--seed", 0, 2**32 - 1), default=0,
                   help="numpy's seed (RotorPy's IMU noise)")
    return p


def _write_row(f: Any, t: float, s: dict, replied: bool) -> None:
    vals = [t, *s["x"], *s["v"], *s["q"], *s["w"], *s["rotor_speeds"], 1.0 if replied else 0.0]
    f.write(",".join(repr(float(x)) for x in vals) + "\n")


def run(vehicle: Any, state: dict, dt: float, log: Any, stop: list[bool],
        duration: float | None) -> tuple[int, float]:
    """Step the vehicle until asked to stop (or ``duration`` [s]); returns (steps, sim time)."""
    import numpy as np

    counter = vehicle.conn
    steps = 0
    t = 0.0
    while not stop[0] and (duration is None or t < duration - 1e-9):
        # RotorPy's step computes the IMU's acceleration from the control it is handed (the
        # autopilot's replaces it for the integration): the rotors' own speeds, so the IMU
        # reads the vehicle's actual acceleration
        state = vehicle.step(state, {"cmd_motor_speeds": np.array(state["rotor_speeds"])}, dt)
        steps += 1
        t = vehicle.t
        if log is not None:
            _write_row(log, t, state, counter.last_replied)
    return steps, t


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    err = sys.stderr
    try:
        sc = load_scenario(a.scenario)
    except ScenarioError as e:
        print(f"rotorpy-runner: {e}", file=err)
        return 2
    try:
        import numpy as np
        from rotorpy.vehicles.px4_multirotor import PX4Multirotor
        from rotorpy.vehicles.px4_sihsim_quadx_params import quad_params
    except ImportError as e:
        print(f"rotorpy-runner: error: RotorPy is not installed ({e}): pip install "
              "'maneuver-sitl[rotorpy]'", file=err)
        return 2
    bad = vehicle_mismatch(sc, quad_params)
    if bad:
        print(f"rotorpy-runner: scenario {sc.source}: {bad[0]}: {bad[1]}", file=err)
        return 2
    np.random.seed(a.seed)
    rate = a.rate if a.rate is not None else sc.rate
    stop = [False]

    def on_signal(signum: int, frame: object) -> None:
        stop[0] = True
        if vehicle_box[0] is None:  # still waiting for the firmware: nothing to close
            raise SystemExit(0)

    vehicle_box: list[Any] = [None]
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    print(f"rotorpy-runner: {sc.name}: RotorPy's PX4Multirotor (px4_sihsim_quadx_params) at "
          f"{rate:g} Hz, listening on tcp {a.bind}:{a.port} for the firmware", file=err,
          flush=True)
    t_wall = time.monotonic()
    vehicle = PX4Multirotor(quad_params, initial_state=initial_state(sc, 4),
                            mavlink_url=f"tcpin:{a.bind}:{a.port}", lockstep=True)
    vehicle_box[0] = vehicle
    vehicle.conn = ReplyCounter(vehicle.conn)
    log = None
    if a.state_log is not None:
        log = open(a.state_log, "w", buffering=1)
        log.write(",".join(STATE_COLUMNS) + "\n")
    try:
        steps, t = run(vehicle, vehicle.initial_state, 1.0 / rate, log, stop, a.duration)
    finally:
        if log is not None:
            log.close()
    c = vehicle.conn
    wall = time.monotonic() - t_wall
    print(f"rotorpy-runner: stopped: steps={steps} sim={t:.3f} s replies={c.replies} "
          f"missed={c.missed} wall={wall:.3f} s", file=err, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
