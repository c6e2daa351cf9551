"""MAVLink mission items as one small record, shared by the firmware's mission server and
navigator and by the ground station's mission client (https://mavlink.io/en/services/mission.html).

``MissionItem`` holds what MISSION_ITEM_INT carries: x and y are int32 (local frames: metres *
1e4; global frames: degrees * 1e7), z a float32 (metres). ``MissionItem.enu`` decodes the local
ENU and NED frames; global frames are converted about the home point by the navigator. No I/O.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, fields
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from fcu.frames import ned_to_enu
from fcu.mavlink.text import f32 as _f32

M = mavlink
MISSION_TYPE = M.MAV_MISSION_TYPE_MISSION
UINT16_MAX = 65535
_INT32 = (-(2**31), 2**31 - 1)

#: Frames whose x/y are local positions (metres * 1e4 in MISSION_ITEM_INT's int32 fields).
LOCAL_FRAMES = frozenset({
    M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_OFFSET_NED,
    M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_BODY_FRD,
    M.MAV_FRAME_LOCAL_FRD, M.MAV_FRAME_LOCAL_FLU,
})
#: Global frames without the _INT suffix: a legacy MISSION_ITEM carries degrees as floats.
_GLOBAL_FLOAT_FRAMES = frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                  M.MAV_FRAME_GLOBAL_TERRAIN_ALT})
_GLOBAL_INT_FRAMES = frozenset({M.MAV_FRAME_GLOBAL_INT,
                                M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
GLOBAL_FRAMES = _GLOBAL_FLOAT_FRAMES | _GLOBAL_INT_FRAMES


def result_name(result: int) -> str:
    """The MAV_MISSION_RESULT name of ``result``, e.g. ``MAV_MISSION_INVALID``."""
    e = M.enums.get("MAV_MISSION_RESULT", {}).get(result)
    return e.name if e is not None else f"MAV_MISSION_RESULT_{result}"


def frame_name(frame: int) -> str:
    """The MAV_FRAME name of ``frame`` without its prefix, e.g. ``LOCAL_ENU``."""
    e = M.enums.get("MAV_FRAME", {}).get(frame)
    return e.name.removeprefix("MAV_FRAME_") if e is not None else f"frame {frame}"


def command_name(command: int) -> str:
    """The MAV_CMD name of ``command``, e.g. ``MAV_CMD_NAV_WAYPOINT``."""
    e = M.enums.get("MAV_CMD", {}).get(command)
    return e.name if e is not None else f"command {command}"


# -- mission items ---------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class MissionItem:
    """One mission item as MISSION_ITEM_INT carries it (``x``/``y`` are param5/param6 as
    int32, ``z`` is param7).

    Floats are held float32-rounded (what the wire carries) so an item compares equal to itself
    after a round trip; NaN (a mission item's "unset", e.g. yaw) compares equal to NaN here.
    ValueError if an integer field is not an integer or out of its field's range.
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0

    def __post_init__(self) -> None:
        for name, lo, hi in (("seq", 0, UINT16_MAX), ("frame", 0, 255),
                             ("command", 0, UINT16_MAX), ("current", 0, 255),
                             ("autocontinue", 0, 255), ("x", *_INT32), ("y", *_INT32)):
            v = getattr(self, name)
            if isinstance(v, float) and v.is_integer():
                v = int(v)
                object.__setattr__(self, name, v)
            if isinstance(v, bool) or not isinstance(v, int):
                raise ValueError(f"mission item {name} must be an integer, got {v!r}")
            if not lo <= v <= hi:
                raise ValueError(f"mission item {name}={v} is outside [{lo}, {hi}]")
        for name in ("param1", "param2", "param3", "param4", "z"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"mission item {name} must be a number, got {v!r}")
            object.__setattr__(self, name, _f32(float(v)))

    def _key(self) -> tuple:
        return tuple("nan" if isinstance(v, float) and math.isnan(v) else v
                     for v in (getattr(self, f.name) for f in fields(self)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    # -- construction ------------------------------------------------------------------
    @classmethod
    def waypoint(cls, seq: int, east: float, north: float, up: float,
                 frame: int = M.MAV_FRAME_LOCAL_ENU, hold: float = 0.0,
                 acceptance_radius: float = 0.0, yaw: float = math.nan,
                 current: int = 0, autocontinue: int = 1) -> MissionItem:
        """A MAV_CMD_NAV_WAYPOINT at ``(east, north, up)`` metres (ENU), encoded in ``frame``
        (MAV_FRAME_LOCAL_ENU or MAV_FRAME_LOCAL_NED); positions are rounded to 0.1 mm."""
        if frame == M.MAV_FRAME_LOCAL_ENU:
            a, b, z = east, north, up
        elif frame == M.MAV_FRAME_LOCAL_NED:
            a, b, z = north, east, -up
        else:
            raise ValueError(f"waypoint(): frame {frame_name(frame)} is not LOCAL_ENU/LOCAL_NED")
        return cls(seq, frame, M.MAV_CMD_NAV_WAYPOINT, current, autocontinue, hold,
                   acceptance_radius, 0.0, yaw, _scaled(a, 1e4, "x"), _scaled(b, 1e4, "y"), z)

    @classmethod
    def from_msg(cls, msg: Any) -> MissionItem:
        """The item a MISSION_ITEM_INT carries (ValueError for fields out of range)."""
        return cls(int(msg.seq), int(msg.frame), int(msg.command), int(msg.current),
                   int(msg.autocontinue), float(msg.param1), float(msg.param2),
                   float(msg.param3), float(msg.param4), int(msg.x), int(msg.y), float(msg.z))

    @classmethod
    def from_float_msg(cls, msg: Any) -> MissionItem:
        """The item a legacy MISSION_ITEM (float x/y) carries: local frames' metres scaled by
        1e4, global frames' degrees by 1e7, other frames' values rounded as they are.
        ValueError for x/y that are not finite or do not fit an int32."""
        frame = int(msg.frame)
        scale = 1e4 if frame in LOCAL_FRAMES else 1e7 if frame in GLOBAL_FRAMES else 1.0
        return cls(int(msg.seq), frame, int(msg.command), int(msg.current),
                   int(msg.autocontinue), float(msg.param1), float(msg.param2),
                   float(msg.param3), float(msg.param4), _scaled(float(msg.x), scale, "x"),
                   _scaled(float(msg.y), scale, "y"), float(msg.z))

    @classmethod
    def coerce(cls, item: Any, seq: int | None = None) -> MissionItem:
        """A MissionItem from a MissionItem, a mapping of its fields or any object with those
        attributes; ``seq``, if given, replaces the item's own (which may then be missing).
        ValueError if a required field is missing or a value is out of range."""
        names = [f.name for f in fields(cls)]
        if isinstance(item, MissionItem):
            values = {n: getattr(item, n) for n in names}
        elif isinstance(item, dict):
            unknown = set(item) - set(names) - {"mission_type", "target_system",
                                                "target_component", "mavpackettype"}
            if unknown:
                raise ValueError(f"unknown mission item field(s): {', '.join(sorted(unknown))}")
            values = {n: item[n] for n in names if n in item}
        else:
            values = {n: getattr(item, n) for n in names if hasattr(item, n)}
        if seq is not None:
            values["seq"] = seq
        try:
            return cls(**values)
        except TypeError as e:  # a missing required field
            raise ValueError(f"not a mission item: {e}") from None

    def to_msg(self, target_system: int, target_component: int,
               mission_type: int = MISSION_TYPE) -> mavlink.MAVLink_mission_item_int_message:
        """The MISSION_ITEM_INT carrying this item."""
        return M.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x,
            self.y, self.z, mission_type)

    # -- positions ---------------------------------------------------------------------
    @property
    def is_local(self) -> bool:
        """True if x/y/z are a local position (MAV_FRAME_LOCAL_ENU or MAV_FRAME_LOCAL_NED)."""
        return self.frame in (M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_NED)

    def enu(self) -> tuple[float, float, float]:
        """The position ``(east, north, up)`` [m] of a local-frame item: MAV_FRAME_LOCAL_ENU
        (x = east * 1e4, y = north * 1e4, z = up) or MAV_FRAME_LOCAL_NED (x = north * 1e4,
        y = east * 1e4, z = down). ValueError for any other frame."""
        if self.frame == M.MAV_FRAME_LOCAL_ENU:
            return (self.x / 1e4, self.y / 1e4, float(self.z))
        if self.frame == M.MAV_FRAME_LOCAL_NED:
            return ned_to_enu((self.x / 1e4, self.y / 1e4, self.z))
        raise ValueError(f"mission item {self.seq}: frame {frame_name(self.frame)} is not a "
                         "local frame (LOCAL_ENU or LOCAL_NED)")


def _scaled(v: float, scale: float, name: str) -> int:
    """``round(v * scale)`` as an int32; ValueError if not finite or out of range."""
    s = v * scale
    if not math.isfinite(s) or not _INT32[0] <= round(s) <= _INT32[1]:
        raise ValueError(f"mission item {name}={v!r} does not fit MISSION_ITEM_INT's int32 "
                         f"(scaled by {scale:g})")
    return int(round(s))


def describe(items: Iterable[MissionItem]) -> list[str]:
    """One human-readable line per item (for logs and the ground station)."""
    out = []
    for i in items:
        where = ""
        if i.is_local:
            e, n, u = i.enu()
            where = f" E{e:g} N{n:g} U{u:g}"
        out.append(f"{i.seq}: {command_name(i.command)} {frame_name(i.frame)}{where} "
                   f"p=({i.param1:g}, {i.param2:g}, {i.param3:g}, {i.param4:g})")
    return out
