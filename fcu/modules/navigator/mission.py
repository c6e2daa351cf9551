"""Waypoint missions as the controller's path: items -> a checked flight plan. No I/O.

A mission is a list of MAVLink mission items (fcu.modules.gcs.mission_server.MissionItem).
NAV_WAYPOINT items
give the waypoints: in a local frame (MAV_FRAME_LOCAL_ENU or MAV_FRAME_LOCAL_NED; x, y in
metres * 1e4 as MISSION_ITEM_INT defines), or in a global frame (latitude, longitude in
degrees * 1e7; altitude absolute or relative to home), converted to ENU about the home point
HOME_LAT_E7, HOME_LON_E7, HOME_ALT (fcu.frames.geodetic_to_enu), as QGroundControl and MAVProxy
send them; the path
r_d(rho) is the natural cubic spline through them in chord length (fcu.reference.spline:
C2-continuous, bounded r_d^rho rho as Assumption 1 asks, rho in metres of chord). A
MAV_CMD_DO_CHANGE_SPEED item sets the speed along the path (param2, m/s) from the preceding
waypoint on (before the first waypoint: from the start); without one the speed is MIS_SPEED.
The speed assignment is then v_s = s(rho) e(rho) / |r_d^rho| (fcu.reference.spline.MissionSpeed):
it blends smoothly across speed changes and goes smoothly to zero over the last MIS_END_RAMP
metres, so the vehicle comes to a hold at the last waypoint.

``build_plan`` refuses, with a reason, what the controller cannot fly: fewer than two
waypoints, unsupported frames or commands, consecutive duplicate waypoints, a tangent
|r_d^rho| that comes near zero (v_s divides by it), a curvature demand beyond LIM_TILT or a
thrust for it beyond LIM_THR_MAX (with the starting mass 1/MAN_KHAT0), or a
speed beyond MIS_SPEED_MAX.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as M

from fcu.frames import geodetic_to_enu
from fcu.mavlink.mission_item import MissionItem
from fcu.reference.spline import MissionSpeed, SplinePath

MAX_MISSION_ITEMS = 500  # the firmware's mission store holds this many items
NAV_WAYPOINT = M.MAV_CMD_NAV_WAYPOINT
CHANGE_SPEED = M.MAV_CMD_DO_CHANGE_SPEED
LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_NED)
GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
RELATIVE_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


@dataclass(frozen=True)
class MissionPlan:
    """A flyable mission: the spline path, its speed assignment, and which item is which."""

    path: SplinePath
    speed: MissionSpeed
    waypoint_seqs: tuple[int, ...]  # mission seq of each waypoint, in order
    items: tuple[MissionItem, ...]

    @property
    def knots(self) -> tuple[float, ...]:
        """rho of each waypoint [m of chord]."""
        return self.path.knots


@dataclass
class _Items:
    """What the items say: the waypoints (ENU) with their item seqs, the speed changes (after
    waypoint index, speed [m/s]) and the cruise speed before the first change."""

    waypoints: list[tuple[float, float, float]]
    seqs: list[int]
    changes: list[tuple[int, float]]
    cruise: float


def _waypoint_enu(it: MissionItem, values: dict[str, float]) -> tuple[float, float, float] | str:
    """The item's waypoint in ENU metres about the home point, or why it cannot be one."""
    if it.frame in LOCAL_FRAMES:
        return it.enu()
    if it.frame in GLOBAL_FRAMES:
        lat0, lon0 = values["HOME_LAT_E7"] * 1e-7, values["HOME_LON_E7"] * 1e-7
        return geodetic_to_enu(it.x * 1e-7, it.y * 1e-7, it.z, lat0, lon0,
                               0.0 if it.frame in RELATIVE_FRAMES else values["HOME_ALT"])
    return (f"item {it.seq}: frame {it.frame} is not supported (local ENU/NED, "
            "or global with absolute or relative altitude)")


def _read_items(items: list[MissionItem], values: dict[str, float]) -> _Items | str:
    vmax = values["MIS_SPEED_MAX"]
    out = _Items([], [], [], values["MIS_SPEED"])
    for it in items:
        if it.command == NAV_WAYPOINT:
            wp = _waypoint_enu(it, values)
            if isinstance(wp, str):
                return wp
            if not all(math.isfinite(c) for c in wp):
                return f"item {it.seq}: waypoint is not finite"
            if out.waypoints and out.waypoints[-1] == wp:
                return f"item {it.seq}: waypoint repeats the previous one"
            out.waypoints.append(wp)
            out.seqs.append(it.seq)
        elif it.command == CHANGE_SPEED:
            v = it.param2
            if it.param1 in (2.0, 3.0) or v == -1.0:  # climb/descent speed, or "no change"
                continue
            if not math.isfinite(v) or v <= 0.0 or v > vmax:
                return (f"item {it.seq}: speed {v:g} m/s outside (0, {vmax:g}] "
                        "(MIS_SPEED_MAX)")
            if out.waypoints:
                out.changes.append((len(out.waypoints) - 1, v))
            else:
                out.cruise = v
        else:
            return f"item {it.seq}: command {it.command} is not supported (NAV_WAYPOINT, " \
                   "DO_CHANGE_SPEED)"
    return out


def _flyability(path: SplinePath, its: _Items, values: dict[str, float]) -> str | None:
    """Why the spline cannot be flown at its speeds (Assumption 1, tilt, thrust), or None."""
    seqs = its.seqs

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
    smax = max([its.cruise] + [v for _, v in its.changes])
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


def build_plan(items: list[MissionItem], values: dict[str, float]) -> MissionPlan | str:
    """Turn mission items into a MissionPlan, or return the reason it cannot be flown.

    ``values`` are the firmware's parameters (MIS_SPEED, MIS_SPEED_MAX, MIS_BLEND,
    MIS_END_RAMP, PTH_MIN_DRHO, LIM_TILT, LIM_THR_MAX, MAN_G, MAN_KHAT0, HOME_*).
    """
    its = _read_items(items, values)
    if isinstance(its, str):
        return its
    vmax = values["MIS_SPEED_MAX"]
    if len(its.waypoints) < 2:
        return f"a mission needs at least 2 waypoints, got {len(its.waypoints)}"
    if not 0.0 < its.cruise <= vmax:
        return f"speed {its.cruise:g} m/s outside (0, {vmax:g}] (MIS_SPEED_MAX)"
    try:
        path = SplinePath(its.waypoints)
        speed = MissionSpeed.at_waypoints(path, its.cruise, its.changes,
                                          blend=values["MIS_BLEND"],
                                          end_ramp=values["MIS_END_RAMP"])
    except ValueError as e:
        return str(e)
    problem = _flyability(path, its, values)
    if problem:
        return problem
    return MissionPlan(path, speed, tuple(its.seqs), tuple(items))
