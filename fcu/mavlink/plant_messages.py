"""The plant link's wire messages: what the bridge and the firmware exchange every step.

Plant -> firmware: ODOMETRY (MAVLink common, id 331), full-state feedback
    time_usec        simulated time of this state [us] (the lockstep frame clock)
    frame_id         MAV_FRAME_LOCAL_NED; x, y, z position [m] NED
    child_frame_id   MAV_FRAME_LOCAL_NED; vx, vy, vz velocity [m/s] NED (world frame)
    q                attitude (w, x, y, z), body FRD -> world NED
    rollspeed, pitchspeed, yawspeed   body rates [rad/s] FRD
    reset_counter    incremented by the bridge whenever it resets the plant
    estimator_type   MAV_ESTIMATOR_TYPE_NAIVE (simulated ground truth, no covariance)
    quality          100

Firmware -> plant: HIL_ACTUATOR_CONTROLS (id 93), one per received state in lockstep
    time_usec        the time_usec of the state this answers (the lockstep acknowledgement)
    controls[0]      collective thrust u [N], along body -z FRD (= +z FLU), >= 0
    controls[1..3]   body torque tau [N m] in FRD (roll, pitch, yaw)
    controls[4..15]  0
    mode             MAV_MODE flags as PX4 sends them: MAV_MODE_FLAG_SAFETY_ARMED (128) while
                     armed, MAV_MODE_FLAG_AUTO_ENABLED (4) while the maneuver runs
    flags            bit 0 HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP (1) in lockstep mode

Unlike PX4's normalized actuator values, controls carry physical units: the paper's plant (2.1)
takes force and torque, not motor commands. A rotor plant (a scenario's ``[vehicle] model =
"rotors"``; the firmware's CA_OUT_MODE = 1, uploaded with such a scenario) takes motor
commands instead, as PX4 sends them:

    controls[0..n-1] normalized motor commands [0, 1] of the control allocation
                     (fcu.control.allocation), rotor i in controls[i]; the rest 0
    mode             MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1), as PX4 sets it in every
                     HIL_ACTUATOR_CONTROLS, with ARMED and AUTO as above: the bit that tells a
                     plant the controls are motor commands, not a wrench

The bridge integrates the plant while the firmware reports armed (the ground plane holds a
vehicle without enough thrust); a scenario with a test stand (``[initial] stand = true``) is
held at its initial state until the firmware also reports auto, so t = 0 of a maneuver starts
from the scenario's initial state.

Every frame conversion goes through fcu.frames; inside, everything is ENU/FLU.

Two codecs, one contract. The pymavlink message builders and readers (``odometry_from_state``,
``measurement_from_odometry``, ``actuator_message``, ``actuator_from_message``) serve every
path; the lean codec (``encode_odometry``/``decode_odometry``, ``encode_actuators``/
``decode_actuators``) is the lockstep hot path: struct packing of the same payload layout
(pymavlink's own ``unpacker``), framing and CRC in fcu.mavlink.link, no message objects. It
produces the same bytes and the same decoded values as pymavlink (tests/unit/test_wire.py holds
this over random states); a datagram it does not recognise (signed, several frames, another
message, garbage) goes to the full parser, which counts what it drops.
"""

from __future__ import annotations

import math
import struct

from pymavlink.dialects.v20 import common as mavlink

from fcu import frames
from fcu.contracts import ZERO_WRENCH, ActuatorOutputs, Measurement, VehicleState, Wrench
from fcu.mavlink.link import UdpLink

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # 128
AUTO = mavlink.MAV_MODE_FLAG_AUTO_ENABLED  # 4
MOTORS = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # 1: the controls are motor commands
N_CONTROLS = 16  # HIL_ACTUATOR_CONTROLS.controls
LOCKSTEP = 1  # HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP

_ZERO21 = [float("nan")] + [0.0] * 20  # covariance unknown: first element NaN per the spec

_ODO = mavlink.MAVLink_odometry_message
ODOMETRY_ID: int = _ODO.id
_ODO_CRC: int = _ODO.crc_extra
_ODO_PACK = _ODO.unpacker  # (time_usec, x, y, z, q[4], vx, vy, vz, p, q, r, cov[21], cov[21],
_ODO_SIZE: int = _ODO_PACK.size  # frame_id, child_frame_id, reset_counter, estimator, quality)
_ACT = mavlink.MAVLink_hil_actuator_controls_message
ACTUATORS_ID: int = _ACT.id
_ACT_CRC: int = _ACT.crc_extra
_ACT_PACK = _ACT.unpacker  # (time_usec, flags, controls[16], mode)
_ACT_SIZE: int = _ACT_PACK.size
_ZERO12 = (0.0,) * 12
# ODOMETRY as the lean path packs and reads it: the 14 leading fields (time_usec, x, y, z,
# q[4], vx, vy, vz, rollspeed, pitchspeed, yawspeed), then the 42 covariance floats and the
# five byte fields; offsets from the full layout, so a pymavlink upgrade that moved a field
# would fail tests/unit/test_wire.py rather than mis-read the wire.
_ODO_HEAD = struct.Struct("<Q13f")
_ODO_FRAME_AT = _ODO_HEAD.size + 42 * 4  # frame_id, then child_frame_id
_LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED
_NAIVE = mavlink.MAV_ESTIMATOR_TYPE_NAIVE

_RESET_AT = _ODO_FRAME_AT + 2  # reset_counter, after frame_id and child_frame_id

#: A decoded actuator frame: (time_usec, flags, the outputs or None when unusable)
Reply = tuple[int, int, ActuatorOutputs | None]


def odometry_from_state(time_usec: int, s: VehicleState, reset_counter: int = 0
                        ) -> mavlink.MAVLink_odometry_message:
    """Encode a plant state (ENU/FLU, fcu.contracts.VehicleState) as ODOMETRY (NED/FRD)."""
    x, y, z = frames.enu_to_ned(s[0:3])
    vx, vy, vz = frames.enu_to_ned(s[3:6])
    q = frames.quat_enu_flu_to_ned_frd(frames.quat_from_euler(s[6], s[7], s[8]))
    p, qq, r = frames.flu_to_frd(s[9:12])
    return mavlink.MAVLink_odometry_message(
        time_usec, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED, x, y, z, list(q),
        vx, vy, vz, p, qq, r, _ZERO21, _ZERO21, reset_counter & 0xFF,
        mavlink.MAV_ESTIMATOR_TYPE_NAIVE, 100)


def measurement_from_odometry(m: mavlink.MAVLink_odometry_message) -> Measurement | None:
    """Decode ODOMETRY into the controller's ENU/FLU measurement; None if unusable
    (wrong frames, non-finite values, a zero quaternion)."""
    return _measurement(m.frame_id, m.child_frame_id, m.x, m.y, m.z, m.q, m.vx, m.vy, m.vz,
                        m.rollspeed, m.pitchspeed, m.yawspeed)


def _measurement(frame_id: int, child_frame_id: int, x: float, y: float, z: float,
                 q: tuple[float, ...] | list[float], vx: float, vy: float, vz: float,
                 p: float, qq: float, r: float) -> Measurement | None:
    if frame_id != _LOCAL_NED or child_frame_id != _LOCAL_NED:
        return None
    isfinite = math.isfinite
    if not (isfinite(x) and isfinite(y) and isfinite(z) and isfinite(vx) and isfinite(vy)
            and isfinite(vz) and isfinite(p) and isfinite(qq) and isfinite(r)
            and isfinite(q[0]) and isfinite(q[1]) and isfinite(q[2]) and isfinite(q[3])):
        return None
    if sum(c * c for c in q) < 1e-6:
        return None
    return Measurement(
        r=frames.ned_to_enu((x, y, z)),
        v=frames.ned_to_enu((vx, vy, vz)),
        eta=frames.euler_from_quat(frames.quat_ned_frd_to_enu_flu(q)),
        omega=frames.frd_to_flu((p, qq, r)),
    )


# -- the lean codec (the lockstep hot path) --------------------------------------------------
def encode_odometry(link: UdpLink, time_usec: int, s: VehicleState,
                    reset_counter: int = 0) -> bytes:
    """The frame ``link.pack(odometry_from_state(time_usec, s, reset_counter))`` gives, without
    building the message (state: ENU/FLU 12-tuple; on the wire NED/FRD)."""
    if link.signing:
        return link.pack(odometry_from_state(time_usec, s, reset_counter))
    x, y, z = frames.enu_to_ned(s[0:3])
    vx, vy, vz = frames.enu_to_ned(s[3:6])
    qw, qx, qy, qz = frames.quat_enu_flu_to_ned_frd(frames.quat_from_euler(s[6], s[7], s[8]))
    p, qq, r = frames.flu_to_frd(s[9:12])
    payload = _ODO_HEAD.pack(time_usec, x, y, z, qw, qx, qy, qz, vx, vy, vz, p, qq, r) \
        + _odometry_tail(reset_counter & 0xFF)
    return link.pack_payload(ODOMETRY_ID, _ODO_CRC, payload)


_TAILS: dict[int, bytes] = {}


def _odometry_tail(reset_counter: int) -> bytes:
    """The constant part of an ODOMETRY payload after the 14 leading fields (covariances
    unknown, frames LOCAL_NED, the estimator, quality 100), for one reset counter."""
    tail = _TAILS.get(reset_counter)
    if tail is None:
        tail = _ODO_PACK.pack(0, *(0.0,) * 13, *_ZERO21, *_ZERO21, _LOCAL_NED, _LOCAL_NED,
                              reset_counter, _NAIVE, 100)[_ODO_HEAD.size:]
        _TAILS[reset_counter] = tail
    return tail


def decode_odometry(link: UdpLink, data: bytes
                    ) -> tuple[int, int, Measurement | None] | None:
    """(time_usec [us], reset_counter, measurement or None if unusable) when ``data`` is one
    plain ODOMETRY frame; None when it is anything else (hand it to ``link.decode_datagram``).
    The same values as ``measurement_from_odometry`` of pymavlink's decode."""
    payload = link.lean_payload(data, ODOMETRY_ID, _ODO_CRC, _ODO_SIZE)
    if payload is None:
        return None
    f = _ODO_HEAD.unpack_from(payload)
    return f[0], payload[_RESET_AT], _measurement(
        payload[_ODO_FRAME_AT], payload[_ODO_FRAME_AT + 1], f[1], f[2], f[3], f[4:8], f[8],
        f[9], f[10], f[11], f[12], f[13])


def _controls(out: ActuatorOutputs) -> tuple[list[float], int]:
    """The 16 controls and the mode byte of the outputs: the motor commands (mode with MOTORS)
    or the wrench (u [N], torque FRD [N m])."""
    mode = (ARMED if out.armed else 0) | (AUTO if out.auto else 0)
    if out.motors:
        motors = list(out.motors[:N_CONTROLS])
        return motors + [0.0] * (N_CONTROLS - len(motors)), mode | MOTORS
    w = out.wrench
    t1, t2, t3 = frames.flu_to_frd(w.tau)
    return [w.u, t1, t2, t3, *_ZERO12], mode


def actuator_message(out: ActuatorOutputs) -> mavlink.MAVLink_hil_actuator_controls_message:
    """Encode the outputs (thrust u [N], FLU torque tau [N m], or the motor commands; flags) as
    HIL_ACTUATOR_CONTROLS (FRD)."""
    controls, mode = _controls(out)
    return mavlink.MAVLink_hil_actuator_controls_message(out.time_usec, controls, mode,
                                                         LOCKSTEP if out.lockstep else 0)


def actuator_from_message(m: mavlink.MAVLink_hil_actuator_controls_message
                          ) -> ActuatorOutputs | None:
    """Decode HIL_ACTUATOR_CONTROLS into ActuatorOutputs; None if unusable (non-finite)."""
    return _outputs(m.time_usec, m.flags, m.controls, m.mode)


def _outputs(time_usec: int, flags: int, c: tuple[float, ...] | list[float],
             mode: int) -> ActuatorOutputs | None:
    """Decoded outputs: with MOTORS in ``mode`` the 16 controls are motor commands (the wrench
    is zero), else controls[0..3] are u [N] and the FRD torque [N m]; None if non-finite."""
    isfinite = math.isfinite
    armed, auto, lockstep = bool(mode & ARMED), bool(mode & AUTO), bool(flags & LOCKSTEP)
    if mode & MOTORS:
        if not all(isfinite(x) for x in c):
            return None
        return ActuatorOutputs(time_usec, ZERO_WRENCH, armed, auto, lockstep, tuple(c))
    u, t1, t2, t3 = c[0], c[1], c[2], c[3]
    if not (isfinite(u) and isfinite(t1) and isfinite(t2) and isfinite(t3)):
        return None
    return ActuatorOutputs(time_usec, Wrench(max(0.0, u), frames.frd_to_flu((t1, t2, t3))),
                           armed, auto, lockstep)


def encode_actuators(link: UdpLink, out: ActuatorOutputs) -> bytes:
    """The frame ``link.pack(actuator_message(out))`` gives, without building the message."""
    if link.signing:
        return link.pack(actuator_message(out))
    if out.motors:
        controls, mode = _controls(out)
        payload = _ACT_PACK.pack(out.time_usec, LOCKSTEP if out.lockstep else 0, *controls,
                                 mode)
        return link.pack_payload(ACTUATORS_ID, _ACT_CRC, payload)
    w = out.wrench
    t1, t2, t3 = frames.flu_to_frd(w.tau)
    mode = (ARMED if out.armed else 0) | (AUTO if out.auto else 0)
    payload = _ACT_PACK.pack(out.time_usec, LOCKSTEP if out.lockstep else 0, w.u, t1, t2, t3,
                             *_ZERO12, mode)
    return link.pack_payload(ACTUATORS_ID, _ACT_CRC, payload)


def decode_actuators(link: UdpLink, data: bytes) -> Reply | None:
    """(time_usec [us], flags, outputs or None if unusable) when ``data`` is one plain
    HIL_ACTUATOR_CONTROLS frame; None when it is anything else (hand it to
    ``link.decode_datagram``). The same values as ``actuator_from_message``."""
    payload = link.lean_payload(data, ACTUATORS_ID, _ACT_CRC, _ACT_SIZE)
    if payload is None:
        return None
    f = _ACT_PACK.unpack(payload)
    return f[0], f[1], _outputs(f[0], f[1], f[2:18], f[18])
