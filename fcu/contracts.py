"""The typed contracts between the firmware's modules, the plant and the ground station.

Each is a small immutable record; every module that hands something to another hands one of
these, so a reader finds what crosses a boundary here and nowhere else:

    plant --VehicleState--> wire --Measurement--> controller       (sim_bridge.plant, fcu.mavlink)
    navigator --Reference (ReferenceSample at rho, t)--> controller  (fcu.modules.navigator)
    controller --Wrench--> plant link --ActuatorOutputs--> plant     (fcu.modules.controller)
    Wrench --control allocation--> ActuatorOutputs.motors            (fcu.modules.control_allocator)
    commander --VehicleStatus--> streams, plant link, HEARTBEAT      (fcu.modules.commander)

Frames: world ENU (x east, y north, z up), body FLU, SI units, radians. NED/FRD exist only at
the MAVLink edge (fcu.frames, fcu.mavlink.plant_messages).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple, Protocol

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


class VehicleState(NamedTuple):
    """The plant's full rigid-body state: position [m] and velocity [m/s] in ENU, ZYX Euler
    angles [rad] (phi roll, theta pitch, psi yaw), body rates [rad/s] in FLU (p, q, r).

    A NamedTuple, so it is also the flat 12-vector that integrators (RK4, solve_ivp) work on.
    """

    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float
    phi: float
    theta: float
    psi: float
    p: float
    q: float
    r: float

    @classmethod
    def of(cls, r: Vec3 = ZERO3, v: Vec3 = ZERO3, eta: Vec3 = ZERO3,
           omega: Vec3 = ZERO3) -> VehicleState:
        """Pack position r, velocity v, Euler angles eta and body rates omega."""
        return cls(*map(float, r), *map(float, v), *map(float, eta), *map(float, omega))

    def measurement(self) -> Measurement:
        """The controller's full-state feedback of this state."""
        return Measurement(self[0:3], self[3:6], self[6:9], self[9:12])


@dataclass(frozen=True, slots=True)
class Measurement:
    """Full-state feedback for the controller: r [m], v [m/s] in ENU; eta [rad] ZYX Euler;
    omega [rad/s] FLU body rates."""

    r: Vec3
    v: Vec3
    eta: Vec3
    omega: Vec3


@dataclass(frozen=True, slots=True)
class Wrench:
    """The controller's output: collective thrust u [N] along body +z (FLU) and body torque
    tau [N m] (FLU). Held by the plant until the next frame (zero-order hold)."""

    u: float
    tau: Vec3


ZERO_WRENCH = Wrench(0.0, ZERO3)


@dataclass(frozen=True, slots=True)
class ActuatorOutputs:
    """What the firmware sends the plant for one frame: the wrench, and the flags the plant
    gates its integration on (``armed``; ``auto``: a maneuver runs, which a scenario's test
    stand waits for). ``time_usec`` is the frame this answers (lockstep) or the firmware
    clock (real time) [us]. ``motors``: normalized motor commands [0, 1], one per rotor, when
    the plant takes motor commands (the control allocation's output, fcu.control.allocation);
    empty when it takes the wrench itself (the paper's plant (2.1))."""

    time_usec: int
    wrench: Wrench
    armed: bool
    auto: bool
    lockstep: bool
    motors: tuple[float, ...] = ()


class ReferenceSample(NamedTuple):
    """A reference at one (rho, t): the path point r_d [m] with its derivatives r_d^rho and
    r_d^rho rho (ENU), the speed assignment v_s [1/s] with v_s^rho and v_s^t, and the yaw
    reference psi_d [rad]."""

    r_d: Vec3
    r_d_rho: Vec3
    r_d_rhorho: Vec3
    v_s: float
    v_s_rho: float
    v_s_t: float
    psi_d: float


class Reference(Protocol):
    """The task the controller flies (the maneuvering problem of Section 2): a path r_d(rho)
    with a speed assignment v_s(rho, t) and a yaw reference psi_d(t). t [s] is maneuver time."""

    def eval(self, rho: float, t: float) -> ReferenceSample: ...


class FlightMode(enum.Enum):
    """The commander's modes (PX4's custom modes on the wire, fcu.mavlink.px4_modes)."""

    HOLD = "hold"  # holding a point, or flying to one (goto); idle on the ground (AUTO.LOITER)
    MANEUVER = "maneuver"  # the paper's maneuver or a waypoint mission (PX4 AUTO.MISSION)
    LAND = "land"  # descending to touchdown, then disarm (PX4 AUTO.LAND)
    TAKEOFF = "takeoff"  # climbing to the takeoff altitude, then HOLD (PX4 AUTO.TAKEOFF)
    RTL = "rtl"  # climb, fly home, descend, land (PX4 AUTO.RTL)
    OFFBOARD = "offboard"  # following SET_POSITION_TARGET_LOCAL_NED setpoints (PX4 OFFBOARD)


class Severity(enum.IntEnum):
    """How serious a notice is (MAV_SEVERITY values, as STATUSTEXT carries them)."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE values."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    """What the commander says of the vehicle: its mode, whether it is armed, whether a
    maneuver runs (and is paused), whether the plant-link failsafe holds it, and its landed
    state."""

    mode: FlightMode
    armed: bool
    running: bool
    paused: bool = False
    failsafe: bool = False
    landed: LandedState = LandedState.UNDEFINED
