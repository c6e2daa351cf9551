"""Mission items the mission tests share.

- the frames and commands used: ENU, NED, GLOBAL_INT; WP (NAV_WAYPOINT), SPEED (DO_CHANGE_SPEED);
  change_speed (a DO_CHANGE_SPEED item);
- flown missions (test_mission): SQUARE and BACKTRACK (waypoints, LOCAL_ENU), mission() to make
  the items, waypoint_seqs();
- the mission protocol (test_mission_protocol): validate (the test firmware's mission check),
  mission_a (awkward values on every field) and mission_b (three waypoints).
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as M

from fcu.mavlink.mission_item import MissionItem

ENU, NED, GLOBAL_INT = M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_GLOBAL_INT
WP, SPEED = M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_DO_CHANGE_SPEED
SQUARE = [(0.0, 0.0, 1.0), (2.0, 0.0, 1.0), (2.0, 2.0, 1.0), (0.0, 2.0, 1.0), (0.0, 0.0, 1.0)]
BACKTRACK = [(0.0, 0.0, 1.0), (2.0, 0.0, 1.0), (0.0, 0.0, 1.0)]  # out and straight back


def change_speed(seq: int, mps: float) -> MissionItem:
    return MissionItem(seq, M.MAV_FRAME_MISSION, SPEED, param1=1.0, param2=mps, param3=-1.0)


def mission(points, speeds: dict[int, float] | None = None,
            first_seq: int = 0) -> list[MissionItem]:
    """NAV_WAYPOINTs (LOCAL_ENU) through ``points``; ``speeds[i]``: a DO_CHANGE_SPEED after
    waypoint i; seqs from ``first_seq``."""
    items: list[MissionItem] = []
    for i, p in enumerate(points):
        items.append(MissionItem.waypoint(first_seq + len(items), *p))
        if speeds and i in speeds:
            items.append(change_speed(first_seq + len(items), speeds[i]))
    return items


def waypoint_seqs(items) -> list[int]:
    return [it.seq for it in items if it.command == WP]


def validate(items: list[MissionItem]) -> str | tuple[int, str] | None:
    """The test firmware's mission check: local frames only, at least two waypoints."""
    for i in items:
        if i.command == WP and not i.is_local:
            return (M.MAV_MISSION_UNSUPPORTED_FRAME,
                    f"item {i.seq}: frame {i.frame} is not LOCAL_ENU or LOCAL_NED")
    n = sum(i.command == WP for i in items)
    if n < 2:
        return f"a mission needs at least 2 NAV_WAYPOINT items, got {n}"
    return None


def mission_a() -> list[MissionItem]:
    """ENU and NED waypoints and a DO_CHANGE_SPEED; awkward values on every field."""
    return [
        MissionItem(0, ENU, WP, 1, 1, 0.5, 0.25, 0.0, math.pi, 123_456, -987_654, 10.1),
        change_speed(1, 3.3),
        MissionItem(2, ENU, WP, 0, 1, 0.0, 1.5, 0.0, -1.25, -2**31, 2**31 - 1, -0.001),
        MissionItem.waypoint(3, east=5.0, north=-7.25, up=2.5, frame=NED, yaw=0.0),
    ]


def mission_b() -> list[MissionItem]:
    return [MissionItem.waypoint(i, east=float(i), north=2.0 * i, up=3.0) for i in range(3)]
