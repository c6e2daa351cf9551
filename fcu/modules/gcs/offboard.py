"""Offboard setpoints: SET_POSITION_TARGET_LOCAL_NED as the navigator takes them (position or
velocity in ENU, yaw in ENU), as PX4 reads them. No I/O.

type_mask bits say what to ignore (POSITION_TARGET_TYPEMASK): x, y, z = 1, 2, 4; vx, vy, vz =
8, 16, 32; the accelerations 64, 128, 256 (and 512: they are forces); yaw 1024, yaw rate 2048.
A setpoint with a position flies to it (its velocity, if also given, is not fed forward); one
with a velocity alone flies along it; yaw turns the heading (NED, radians: 0 north, pi/2 east).
Frames: MAV_FRAME_LOCAL_NED (the local origin, NED) and MAV_FRAME_LOCAL_OFFSET_NED (positions
relative to the vehicle); anything else is refused with a reason. Heights below the ground
(LND_ALT) are raised to it.
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from fcu import frames
from fcu.contracts import Vec3

M = mavlink
IGNORE_POSITION = 1 | 2 | 4
IGNORE_VELOCITY = 8 | 16 | 32
IGNORE_YAW = 1024
FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED)

Setpoint = tuple[Vec3 | None, Vec3 | None, float | None]


def decode(msg: Any, here: Vec3, ground_z: float) -> Setpoint | str:
    """(position [m, ENU], velocity [m/s, ENU], yaw [rad, ENU]) of a SET_POSITION_TARGET_
    LOCAL_NED, each None where ignored, or why it cannot be flown. ``here`` [m, ENU] is where
    the vehicle is (for LOCAL_OFFSET_NED), ``ground_z`` the ground's height (LND_ALT)."""
    frame = int(msg.coordinate_frame)
    if frame not in FRAMES:
        return (f"SET_POSITION_TARGET_LOCAL_NED refused: frame {frame} is not supported "
                "(MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_OFFSET_NED)")
    mask = int(msg.type_mask)
    pos = vel = None
    if mask & IGNORE_POSITION != IGNORE_POSITION:
        p = frames.ned_to_enu((msg.x, msg.y, msg.z))
        if frame == M.MAV_FRAME_LOCAL_OFFSET_NED:
            p = (here[0] + p[0], here[1] + p[1], here[2] + p[2])
        if not all(math.isfinite(c) for c in p):
            return "SET_POSITION_TARGET_LOCAL_NED refused: the position is not finite"
        pos = (p[0], p[1], max(p[2], ground_z))
    if pos is None and mask & IGNORE_VELOCITY != IGNORE_VELOCITY:
        v = frames.ned_to_enu((msg.vx, msg.vy, msg.vz))
        if not all(math.isfinite(c) for c in v):
            return "SET_POSITION_TARGET_LOCAL_NED refused: the velocity is not finite"
        vel = v
    if pos is None and vel is None:
        return ("SET_POSITION_TARGET_LOCAL_NED refused: neither a position nor a velocity "
                "(type_mask ignores both)")
    yaw = None
    if not mask & IGNORE_YAW and math.isfinite(msg.yaw):
        yaw = frames.wrap_pi(math.pi / 2.0 - float(msg.yaw))
    return pos, vel, yaw
