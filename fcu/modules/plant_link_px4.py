"""The PX4 simulator interface: the firmware flies any simulator that speaks PX4's simulator
MAVLink API (RotorPy's PX4Multirotor, jMAVSim, Gazebo Classic, ...), as PX4's simulator_mavlink
module does. A second PlantLink (fcu.modules.plant_link), reusing its FrameClock and answer
cache.

Connection: TCP to the simulator (``--plant HOST:4560``; the simulator listens), retried until
it answers and after it goes away; on connecting, a HEARTBEAT first (the simulator waits for one
before it sends anything) and PX4's request for HIL_STATE_QUATERNION at 200 Hz
(MAV_CMD_SET_MESSAGE_INTERVAL); then HEARTBEAT at 1 Hz.

Simulator -> firmware:
    HIL_SENSOR (id 0)      the lockstep clock, as in PX4: each new time_usec is a frame (its
                           FrameClock: new, duplicate, late, reset), stepped once and answered
                           once; the body rates the controller flies on are its gyro (FRD), as
                           PX4's rate controller reads the IMU, when fields_updated has GYRO
    HIL_STATE_QUATERNION   ground truth, standing in for PX4's estimator (this firmware has
                           none): position lat/lon [1e-7 deg] and alt [mm] about the home
                           point, velocity NED [cm/s], attitude (body FRD -> NED), and body
                           rates (FRD) where HIL_SENSOR carries no gyro. The newest one is used
                           at each frame; its age (frame time - its time_usec) is reported
    HIL_GPS                read and counted (fix type), not flown on
Firmware -> simulator, one per frame, as PX4's SimulatorMavlink::actuator_controls_from_outputs:
    HIL_ACTUATOR_CONTROLS  time_usec of the frame; controls[0..n-1] the normalized motor
                           commands of the control allocation (0 while disarmed); mode
                           MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | SAFETY_ARMED while armed;
                           flags HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP

The home point, the local ENU frame's origin, is the first position fix of a connection (its
first HIL_STATE_QUATERNION, as PX4 references its ground-truth local position); local positions
are fcu.frames.geodetic_to_enu about it. A new connection after one that ran is a reset of the
plant (counted; a running maneuver stops), with a new clock and a new home. A frame that comes
before any usable state (or whose state is older than STALE_STATE_US, or whose gyro is not
finite) is answered with the last outputs held, counted, never stepped. Lockstep only: the
simulator's time is the firmware's clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from fcu import frames
from fcu.contracts import ActuatorOutputs, Measurement, Vec3
from fcu.mavlink.link import Addr, LinkStats
from fcu.mavlink.tcp_link import TcpClientLink
from fcu.modules.plant_link import FrameClock, LockstepAnswer

M = mavlink
GYRO = 0b111000  # HIL_SENSOR fields_updated: xgyro, ygyro, zgyro (PX4's SensorSource::GYRO)
STALE_STATE_US = 100_000  # a ground truth older than this [us] at a frame is not flown on
STATE_INTERVAL_US = 5000  # PX4 asks its simulator for HIL_STATE_QUATERNION at 200 Hz
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # PX4's mode_flag_custom, in every message
LOCKSTEP = M.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
N_CONTROLS = 16


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """One HIL_STATE_QUATERNION, decoded: time_usec [us], geodetic position (lat, lon [deg],
    alt [m]), velocity ENU [m/s], attitude ZYX Euler ENU/FLU [rad], body rates FLU [rad/s]."""

    time_usec: int
    geodetic: Vec3
    v: Vec3
    eta: Vec3
    omega: Vec3


@dataclass
class Px4Counters:
    """What the PX4 link saw beyond the frame clock's counts."""

    states: int = 0  # usable HIL_STATE_QUATERNION
    sensors: int = 0  # HIL_SENSOR of IMU 0
    gps: int = 0  # HIL_GPS
    gps_fix: int = 0  # the last HIL_GPS's fix_type
    unusable: int = 0  # messages with values that cannot be flown on (non-finite, out of range)
    held: int = 0  # frames answered with the last outputs: no usable state yet, or a stale one
    max_state_age_us: int = 0  # the oldest ground truth a frame was stepped with [us]
    ignored: int = 0  # other messages


def ground_truth(m: M.MAVLink_hil_state_quaternion_message) -> GroundTruth | None:
    """Decode HIL_STATE_QUATERNION (NED/FRD on the wire) into ENU/FLU; None if unusable."""
    lat, lon, alt = m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3
    q = m.attitude_quaternion
    rates = (m.rollspeed, m.pitchspeed, m.yawspeed)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        return None
    if not all(math.isfinite(x) for x in (*q, *rates)) or sum(c * c for c in q) < 1e-6:
        return None
    v = frames.ned_to_enu((m.vx * 0.01, m.vy * 0.01, m.vz * 0.01))
    eta = frames.euler_from_quat(frames.quat_ned_frd_to_enu_flu(q))
    return GroundTruth(m.time_usec, (lat, lon, alt), v, eta, frames.frd_to_flu(rates))


def sensor_rates(m: M.MAVLink_hil_sensor_message) -> Vec3 | None:
    """The gyro of HIL_SENSOR as FLU body rates [rad/s], or None (no gyro, non-finite)."""
    if (m.fields_updated & GYRO) != GYRO:
        return None
    g = (m.xgyro, m.ygyro, m.zgyro)
    if not all(math.isfinite(x) for x in g):
        return None
    return frames.frd_to_flu(g)


class Px4PlantLink:
    """The PX4 simulator API over TCP to ``remote`` (see the module docstring). ``step`` runs a
    control step of a new frame and returns its outputs; ``hold`` gives the outputs of a frame
    that cannot be stepped (the last ones held); ``on_reset`` is called when the simulator's
    time goes back (a restarted simulator)."""

    motors = True  # PX4's simulators take motor commands only

    def __init__(self, remote: Addr, sysid: int, expected_dt_us: int,
                 step: Callable[[int, Measurement], ActuatorOutputs],
                 hold: Callable[[int], ActuatorOutputs], on_reset: Callable[[], None],
                 heartbeat: Callable[[], M.MAVLink_heartbeat_message] | None = None) -> None:
        self.link = TcpClientLink(remote, sysid=sysid, compid=1)
        self.lockstep = True
        self.clock = FrameClock(expected_dt_us)
        self.step = step
        self.hold = hold
        self.on_reset = on_reset
        self.make_heartbeat = heartbeat
        self.seen = -math.inf
        self.newest: tuple[int, Measurement] | None = None
        self.home: Vec3 | None = None  # (lat [deg], lon [deg], alt [m]) of the local origin
        self.truth: GroundTruth | None = None
        self.c = Px4Counters()
        self.answer = LockstepAnswer(self.link.send_bytes)  # the newest HIL_SENSOR's answer
        self.notices: list[str] = []  # for the firmware to report (home point, connections)

    @property
    def stats(self) -> LinkStats:
        return self.link.stats

    def fileno(self) -> int:
        return self.link.fileno()

    def describe(self) -> str:
        host, port = self.link.remote
        return f"PX4 simulator API over TCP to {host}:{port}"

    def close(self) -> None:
        self.link.close()

    def service(self, now: float) -> None:
        """Connect while there is no simulator; on a new connection, greet it as PX4 does."""
        if not self.link.poll(now):
            return
        self.home = None  # a new simulator: a new home from its first fix, a new clock
        self.truth = None
        self.newest = None
        self.answer.clear()
        if self.clock.last is not None:  # it replaces one that ran: the plant was reset
            self.clock.last = None
            self.clock.c.resets += 1
            self.on_reset()
        if self.make_heartbeat is not None:
            self.link.send(self.make_heartbeat())
        self.link.send(M.MAVLink_command_long_message(
            0, 0, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
            STATE_INTERVAL_US, 0, 0, 0, 0, 0))
        host, port = self.link.remote
        self.notices.append(f"simulator connected at {host}:{port} (PX4 simulator API)")

    def heartbeat(self, msg: M.MAVLink_heartbeat_message) -> None:
        self.link.send(msg)

    def send(self, out: ActuatorOutputs) -> None:
        self.link.send_bytes(self._encode(out))

    def summary(self) -> str:
        """The link's counts for the firmware's exit line."""
        c, link = self.c, self.link
        return (f"px4 link: connections {link.connections}, disconnects {link.disconnects}, "
                f"states {c.states}, sensors {c.sensors}, gps {c.gps}, unusable {c.unusable}, "
                f"held {c.held}, state age max {c.max_state_age_us} us")

    # -- receiving ------------------------------------------------------------------------
    def receive(self, now: float) -> bool:
        fresh = False
        for msg in self.link.recv():
            mid = msg.get_msgId()
            if mid == M.MAVLINK_MSG_ID_HIL_SENSOR:
                if getattr(msg, "id", 0) == 0:  # IMU 0 drives lockstep, as in PX4
                    fresh |= self._on_sensor(msg, now)
            elif mid == M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
                self._on_state(msg)
            elif mid == M.MAVLINK_MSG_ID_HIL_GPS:
                self.c.gps += 1
                self.c.gps_fix = int(msg.fix_type)
            elif mid != M.MAVLINK_MSG_ID_HEARTBEAT:
                self.c.ignored += 1
        return fresh

    def _on_state(self, msg: M.MAVLink_hil_state_quaternion_message) -> None:
        truth = ground_truth(msg)
        if truth is None:
            self.c.unusable += 1
            return
        self.c.states += 1
        self.truth = truth
        if self.home is None:
            self.home = truth.geodetic
            lat, lon, alt = truth.geodetic
            self.notices.append(f"home from the simulator's first fix: lat {lat:.7f} lon "
                                f"{lon:.7f} alt {alt:.3f} m (the local ENU origin)")

    def measurement(self, time_usec: int, rates: Vec3 | None) -> Measurement | None:
        """The controller's measurement at frame ``time_usec``: the newest ground truth (if
        not stale) about the home point, with the gyro's rates where there are some."""
        t = self.truth
        if t is None or self.home is None:
            return None
        age = time_usec - t.time_usec
        if abs(age) > STALE_STATE_US:
            return None
        self.c.max_state_age_us = max(self.c.max_state_age_us, abs(age))
        r = frames.geodetic_to_enu(*t.geodetic, *self.home)
        return Measurement(r, t.v, t.eta, rates if rates is not None else t.omega)

    def _on_sensor(self, msg: M.MAVLink_hil_sensor_message, now: float) -> bool:
        self.c.sensors += 1
        time_usec = int(msg.time_usec)
        kind = self.clock.classify(time_usec)
        self.seen = now
        if not self.answer.admit(kind, self.on_reset):
            return False
        rates = sensor_rates(msg)
        if rates is None and (msg.fields_updated & GYRO) == GYRO:
            self.c.unusable += 1  # a gyro that says it is there but is not finite: held
            meas = None
        else:
            meas = self.measurement(time_usec, rates)
        if meas is None:
            self.c.held += 1
            out = self.hold(time_usec)
        else:
            self.newest = (time_usec, meas)
            out = self.step(time_usec, meas)
        self.answer.send(self._encode(out))
        return meas is not None

    def _encode(self, out: ActuatorOutputs) -> bytes:
        controls = [0.0] * N_CONTROLS
        if out.armed:
            for i, c in enumerate(out.motors[:N_CONTROLS]):
                controls[i] = c
        mode = CUSTOM | (ARMED if out.armed else 0)
        return self.link.pack(M.MAVLink_hil_actuator_controls_message(
            out.time_usec, controls, mode, LOCKSTEP))
