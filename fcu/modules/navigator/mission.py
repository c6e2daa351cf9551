"""Missions as the controller's paths: items -> a checked flight plan. No I/O.

A mission is a list of MAVLink mission items (fcu.mavlink.mission_item.MissionItem), read into
steps the navigator flies one leg each (fcu.modules.navigator.modes):

    MAV_CMD_NAV_WAYPOINT          a waypoint; consecutive ones are one leg, the natural cubic
                                  spline through them in chord length (fcu.reference.spline:
                                  C2, bounded r_d^rho rho as Assumption 1 asks); param1 > 0
                                  holds there that many seconds
    MAV_CMD_DO_CHANGE_SPEED       the speed along the path (param2, m/s) from the preceding
                                  waypoint on; above MIS_SPEED_MAX it is limited to it (with a
                                  note), as PX4 limits it to its maximum
    MAV_CMD_NAV_TAKEOFF           climb to its altitude at the current point
    MAV_CMD_NAV_LOITER_TIME       fly to its point (or stay, without one), hold param1 seconds
    MAV_CMD_NAV_LAND              fly to its point at the current altitude, land and disarm
    MAV_CMD_NAV_RETURN_TO_LAUNCH  return to launch (fcu.modules.navigator.modes.rtl_legs)

anything else is refused, by name. Positions are in a local frame (MAV_FRAME_LOCAL_ENU or
MAV_FRAME_LOCAL_NED; x, y in metres * 1e4 as MISSION_ITEM_INT defines), or in a global frame
(latitude, longitude in degrees * 1e7; altitude absolute or relative to home), converted to ENU
about the home point HOME_LAT_E7, HOME_LON_E7, HOME_ALT (fcu.frames.geodetic_to_enu), as
QGroundControl, MAVSDK and MAVProxy send them. Without a DO_CHANGE_SPEED the speed is
MIS_SPEED; the speed assignment of a waypoint leg is v_s = s(rho) e(rho) / |r_d^rho|
(fcu.reference.spline.MissionSpeed): it blends across speed changes and goes smoothly to zero
at the leg's end.

A mission of waypoints (and speed changes) alone, two or more, is also one spline from its
first waypoint (``MissionPlan.path``, ``speed``): what a vehicle held in the air on a test
stand flies from a start, as before the flight modes existed. ``build_plan`` refuses, with a
reason, what the controller cannot fly: unsupported frames or commands, consecutive duplicate
waypoints, nothing to fly, a waypoint leg whose tangent |r_d^rho| comes near zero (v_s divides
by it), a curvature demand beyond LIM_TILT or a thrust for it beyond LIM_THR_MAX (with the
starting mass 1/MAN_KHAT0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as M

from fcu.frames import geodetic_to_enu
from fcu.mavlink.mission_item import MissionItem, command_name
from fcu.reference.spline import MissionSpeed, SplinePath

MAX_MISSION_ITEMS = 500  # the firmware's mission store holds this many items
NAV_WAYPOINT = M.MAV_CMD_NAV_WAYPOINT
CHANGE_SPEED = M.MAV_CMD_DO_CHANGE_SPEED
NAV_TAKEOFF = M.MAV_CMD_NAV_TAKEOFF
NAV_LAND = M.MAV_CMD_NAV_LAND
NAV_RTL = M.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LOITER_TIME = M.MAV_CMD_NAV_LOITER_TIME
SUPPORTED = (NAV_WAYPOINT, CHANGE_SPEED, NAV_TAKEOFF, NAV_LOITER_TIME, NAV_LAND, NAV_RTL)
LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_NED)
GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
RELATIVE_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Step:
    """One thing a mission does, flown as one leg (fcu.modules.navigator.modes.mission_legs).

    kind    "waypoints" (``points`` with their item ``seqs``, the along-path ``cruise`` speed
            and its ``changes`` (point index, speed)), "takeoff" (climb to ``z``), "wait"
            (hold ``seconds``), "land" (at ``points[0]``'s x, y if given), "rtl"
    seq     the item this step completes (takeoff, wait, land, rtl)
    """

    kind: str
    points: tuple[Vec3, ...] = ()
    seqs: tuple[int, ...] = ()
    cruise: float = 0.0
    changes: tuple[tuple[int, float], ...] = ()
    z: float | None = None
    seconds: float = 0.0
    seq: int = -1


@dataclass(frozen=True)
class MissionPlan:
    """A flyable mission: its steps, and for a mission of waypoints alone the one spline path
    and speed assignment through them (None otherwise); which item is which; notes for the
    ground station (a speed limited)."""

    path: SplinePath | None
    speed: MissionSpeed | None
    waypoint_seqs: tuple[int, ...]  # mission seq of each waypoint, in order
    items: tuple[MissionItem, ...]
    steps: tuple[Step, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def knots(self) -> tuple[float, ...]:
        """rho of each waypoint of the one spline [m of chord] (empty without one)."""
        return self.path.knots if self.path is not None else ()

    def describe(self) -> str:
        """A line for the ground station: what the mission flies."""
        n = len(self.waypoint_seqs)
        other = [s.kind for s in self.steps if s.kind not in ("waypoints",)]
        text = f"{n} waypoint{'s' if n != 1 else ''}"
        if self.path is not None:
            text += f", {self.path.length:.1f} m of path"
        if other:
            text += ", " + ", ".join(other)
        return text


def _position(it: MissionItem, values: dict[str, float]) -> Vec3 | str:
    """The item's position in ENU metres about the home point, or why it cannot be one."""
    if it.frame in LOCAL_FRAMES:
        return it.enu()
    if it.frame in GLOBAL_FRAMES:
        lat0, lon0 = values["HOME_LAT_E7"] * 1e-7, values["HOME_LON_E7"] * 1e-7
        return geodetic_to_enu(it.x * 1e-7, it.y * 1e-7, it.z, lat0, lon0,
                               0.0 if it.frame in RELATIVE_FRAMES else values["HOME_ALT"])
    return (f"item {it.seq}: frame {it.frame} is not supported (local ENU/NED, "
            "or global with absolute or relative altitude)")


def _has_xy(it: MissionItem) -> bool:
    """Whether a takeoff, loiter or land item gives a horizontal position (0, 0 in a global
    frame means "here", as QGroundControl and MAVSDK send it)."""
    return not (it.frame in GLOBAL_FRAMES and it.x == 0 and it.y == 0)


class _Reader:
    """Reads items into steps: the waypoint group being collected, the speed in force."""

    def __init__(self, values: dict[str, float]) -> None:
        self.values = values
        self.steps: list[Step] = []
        self.points: list[Vec3] = []
        self.seqs: list[int] = []
        self.changes: list[tuple[int, float]] = []
        self.group_cruise = values["MIS_SPEED"]
        self.speed = values["MIS_SPEED"]
        self.all_seqs: list[int] = []
        self.notes: list[str] = []
        self.last: Vec3 | None = None

    def flush(self) -> None:
        if self.points:
            self.steps.append(Step("waypoints", tuple(self.points), tuple(self.seqs),
                                   self.group_cruise, tuple(self.changes)))
        self.points, self.seqs, self.changes = [], [], []
        self.group_cruise = self.speed

    def waypoint(self, it: MissionItem, wp: Vec3) -> str | None:
        if not all(math.isfinite(c) for c in wp):
            return f"item {it.seq}: waypoint is not finite"
        if self.last is not None and self.last == wp and self.points:
            return f"item {it.seq}: waypoint repeats the previous one"
        self.points.append(wp)
        self.seqs.append(it.seq)
        self.all_seqs.append(it.seq)
        self.last = wp
        return None

    def change_speed(self, it: MissionItem) -> str | None:
        v = it.param2
        if it.param1 in (2.0, 3.0) or v == -1.0:  # climb/descent speed, or "no change"
            return None
        if not math.isfinite(v) or v <= 0.0:
            return f"item {it.seq}: speed {v:g} m/s is not a speed (> 0)"
        vmax = self.values["MIS_SPEED_MAX"]
        if v > vmax:
            self.notes.append(f"item {it.seq}: speed {v:g} m/s limited to MIS_SPEED_MAX = "
                              f"{vmax:g} m/s")
            v = vmax
        self.speed = v
        if self.points:
            self.changes.append((len(self.points) - 1, v))
        else:
            self.group_cruise = v
        return None

    def item(self, it: MissionItem) -> str | None:  # noqa: C901 - one branch per command
        cmd = it.command
        if cmd == CHANGE_SPEED:
            return self.change_speed(it)
        if cmd not in SUPPORTED:
            return (f"item {it.seq}: {command_name(cmd)} is not supported (NAV_WAYPOINT, "
                    "NAV_TAKEOFF, NAV_LOITER_TIME, NAV_LAND, NAV_RETURN_TO_LAUNCH, "
                    "DO_CHANGE_SPEED)")
        if cmd == NAV_RTL:
            self.flush()
            self.steps.append(Step("rtl", seq=it.seq))
            self.all_seqs.append(it.seq)
            return None
        pos = _position(it, self.values)
        if isinstance(pos, str):
            return pos
        if cmd == NAV_WAYPOINT:
            problem = self.waypoint(it, pos)
            if problem or not it.param1 > 0.0:
                return problem
            self.flush()
            self.steps.append(Step("wait", seconds=min(float(it.param1), 3600.0), seq=it.seq))
            return None
        if cmd == NAV_TAKEOFF:
            self.flush()
            if not math.isfinite(pos[2]):
                return f"item {it.seq}: takeoff altitude is not finite"
            self.steps.append(Step("takeoff", z=pos[2], seq=it.seq))
            self.all_seqs.append(it.seq)
            self.last = None
            return None
        if cmd == NAV_LOITER_TIME:
            if _has_xy(it):
                problem = self.waypoint(it, pos)
                if problem:
                    return problem
                self.all_seqs.pop()
            self.flush()
            if not (math.isfinite(it.param1) and it.param1 >= 0.0):
                return f"item {it.seq}: loiter time {it.param1:g} s is not a time"
            self.steps.append(Step("wait", seconds=min(float(it.param1), 3600.0), seq=it.seq))
            self.all_seqs.append(it.seq)
            return None
        # NAV_LAND: at its point (flown to at the current altitude), or here
        self.flush()
        where = (pos,) if _has_xy(it) and all(math.isfinite(c) for c in pos[:2]) else ()
        self.steps.append(Step("land", points=where, seq=it.seq))
        self.all_seqs.append(it.seq)
        self.last = None
        return None


def _flyability(path: SplinePath, seqs: tuple[int, ...], speeds: list[float],
                values: dict[str, float]) -> str | None:
    """Why the spline cannot be flown at its speeds (Assumption 1, tilt, thrust), or None."""

    def near(rho: float) -> str:  # the mission item of the waypoint closest along the path
        k = min(range(len(seqs)), key=lambda i: abs(path.knots[i] - rho))
        return f"near item {seqs[k]} (waypoint {k}, rho = {rho:.3g} m)"

    # Assumption 1: v_s divides by |r_d^rho|, which must stay away from zero
    bound, where = path.min_tangent_norm()
    if bound < values["PTH_MIN_DRHO"] or bound < 0.05:
        return (f"the spline's tangent |r_d^rho| falls to {max(bound, 0.0):.3g} "
                f"{near(where)}: the waypoints turn back too sharply")
    # centripetal demand s^2 |r''| / |r'|^2 against the tilt limit g tan(LIM_TILT); |r''| is
    # largest at a knot (it is linear on each segment)
    smax = max(speeds)
    curv = [math.sqrt(sum(c * c for c in path.eval(k)[2])) for k in path.knots]
    worst = max(range(len(curv)), key=curv.__getitem__)
    accel = smax * smax * curv[worst] / (bound * bound)
    g = values["MAN_G"]
    amax = g * math.tan(values["LIM_TILT"])
    if accel > amax:
        return (f"turns need up to {accel:.3g} m/s^2 of lateral acceleration at "
                f"{smax:g} m/s {near(path.knots[worst])}, more than g tan(LIM_TILT) = "
                f"{amax:.3g}: slow down or smooth the path")
    # thrust for that turn with the mass the firmware starts from (1 / MAN_KHAT0)
    u = math.sqrt(g * g + accel * accel) / values["MAN_KHAT0"]
    if u > values["LIM_THR_MAX"]:
        return (f"turns need about {u:.3g} N of thrust {near(path.knots[worst])} (mass "
                f"1/MAN_KHAT0), more than LIM_THR_MAX = {values['LIM_THR_MAX']:g} N: slow down "
                "or smooth the path")
    return None


def _group(step: Step, values: dict[str, float]) -> tuple[SplinePath, MissionSpeed] | str:
    """The spline and speed of a waypoint step, or why it cannot be flown."""
    try:
        path = SplinePath(step.points)
        speed = MissionSpeed.at_waypoints(path, step.cruise, step.changes,
                                          blend=values["MIS_BLEND"],
                                          end_ramp=values["MIS_END_RAMP"])
    except ValueError as e:
        return str(e)
    problem = _flyability(path, step.seqs, [step.cruise] + [v for _, v in step.changes], values)
    return problem or (path, speed)


def build_plan(items: list[MissionItem], values: dict[str, float]) -> MissionPlan | str:
    """Turn mission items into a MissionPlan, or return the reason it cannot be flown.

    ``values`` are the firmware's parameters (MIS_SPEED, MIS_SPEED_MAX, MIS_BLEND,
    MIS_END_RAMP, PTH_MIN_DRHO, LIM_TILT, LIM_THR_MAX, MAN_G, MAN_KHAT0, HOME_*).
    """
    rd = _Reader(values)
    for it in items:
        problem = rd.item(it)
        if problem:
            return problem
    rd.flush()
    if not rd.steps:
        return "the mission has nothing to fly (no waypoint, takeoff, land or return item)"
    if not 0.0 < values["MIS_SPEED"]:
        return f"speed {values['MIS_SPEED']:g} m/s is not a speed (MIS_SPEED)"
    whole: tuple[SplinePath, MissionSpeed] | None = None
    for step in rd.steps:
        if step.kind == "waypoints" and len(step.points) >= 2:
            built = _group(step, values)
            if isinstance(built, str):
                return built
            if len(rd.steps) == 1:
                whole = built
    seqs = tuple(s for st in rd.steps if st.kind == "waypoints" for s in st.seqs)
    return MissionPlan(whole[0] if whole else None, whole[1] if whole else None, seqs,
                       tuple(items), tuple(rd.steps), tuple(rd.notes))
