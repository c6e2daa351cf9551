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
takes force and torque, not motor commands. The bridge integrates the plant only while the
firmware reports armed and auto; otherwise the vehicle is held where it is (a test stand),
so t = 0 of a maneuver starts from the scenario's initial state.

Every frame conversion goes through fcu.frames; inside, everything is ENU/FLU.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from fcu import frames
from fcu.control import Measurement

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # 128
AUTO = mavlink.MAV_MODE_FLAG_AUTO_ENABLED  # 4
LOCKSTEP = 1  # HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP

_ZERO21 = [float("nan")] + [0.0] * 20  # covariance unknown: first element NaN per the spec


def odometry_from_state(time_usec: int, s: tuple[float, ...], reset_counter: int = 0
                        ) -> mavlink.MAVLink_odometry_message:
    """Encode a plant state (ENU/FLU 12-tuple, see sim_bridge.plant) as ODOMETRY (NED/FRD)."""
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
    if m.frame_id != mavlink.MAV_FRAME_LOCAL_NED or m.child_frame_id != mavlink.MAV_FRAME_LOCAL_NED:
        return None
    vals = (m.x, m.y, m.z, m.vx, m.vy, m.vz, m.rollspeed, m.pitchspeed, m.yawspeed, *m.q)
    if not all(math.isfinite(v) for v in vals):
        return None
    if sum(c * c for c in m.q) < 1e-6:
        return None
    q = frames.quat_ned_frd_to_enu_flu(m.q)
    return Measurement(
        r=frames.ned_to_enu((m.x, m.y, m.z)),
        v=frames.ned_to_enu((m.vx, m.vy, m.vz)),
        eta=frames.euler_from_quat(q),
        omega=frames.frd_to_flu((m.rollspeed, m.pitchspeed, m.yawspeed)),
    )


def actuator_message(time_usec: int, u: float, tau: tuple[float, float, float], armed: bool,
                     auto: bool, lockstep: bool) -> mavlink.MAVLink_hil_actuator_controls_message:
    """Encode thrust u [N] and FLU torque tau [N m] as HIL_ACTUATOR_CONTROLS (FRD)."""
    t1, t2, t3 = frames.flu_to_frd(tau)
    controls = [u, t1, t2, t3] + [0.0] * 12
    mode = (ARMED if armed else 0) | (AUTO if auto else 0)
    return mavlink.MAVLink_hil_actuator_controls_message(time_usec, controls, mode,
                                                         LOCKSTEP if lockstep else 0)


def actuator_from_message(m: mavlink.MAVLink_hil_actuator_controls_message
                          ) -> tuple[float, tuple[float, float, float], bool, bool] | None:
    """Decode HIL_ACTUATOR_CONTROLS into (u [N], tau FLU [N m], armed, auto); None if unusable."""
    c = m.controls
    if not all(math.isfinite(v) for v in c[:4]):
        return None
    tau = frames.frd_to_flu((c[1], c[2], c[3]))
    return max(0.0, c[0]), tau, bool(m.mode & ARMED), bool(m.mode & AUTO)
