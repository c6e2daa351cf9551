"""The flight modes as legs: what each mode flies, written as specifications the navigator turns
into references (fcu.reference.legs.LegReference) when the leg begins, from wherever the
reference is then. No I/O; ENU metres, seconds, radians; PX4's parameter names.

    takeoff   a vertical line from the vehicle up to the takeoff altitude (MIS_TAKEOFF_ALT
              above home, or the command's), at MPC_TKO_SPEED; then hold
    hold      no new path: the reference stops (v_s ramps to zero) where it is
    goto      a straight line to the target at MPC_XY_CRUISE, the climb within
              MPC_Z_VEL_MAX_UP and the sink within MPC_Z_VEL_MAX_DN; then hold there
    land      a vertical line down through the ground (LND_ALT) at MPC_Z_VEL_MAX_DN above
              MPC_LAND_ALT1, blended to MPC_LAND_SPEED by MPC_LAND_ALT2; touchdown ends it
    rtl       climb to RTL_RETURN_ALT above home (if lower), fly home at that height, descend
              to RTL_DESCEND_ALT above home, land
    mission   the mission's steps in order (fcu.modules.navigator.mission.Step), a takeoff
              first if the vehicle is on the ground and the mission does not begin with one
    offboard  a position setpoint is a goto; a velocity setpoint a straight ray at that speed
              (flown until the next setpoint); a zero velocity is a hold

Every leg's speed starts from rest and ramps up within MPC_ACC_HOR (at least SPD_RAMP_T), and
ends at rest within it (the end ramp, at least MIS_END_RAMP).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

from fcu.contracts import FlightMode, Vec3
from fcu.reference import legs as L
from fcu.reference.spline import MissionSpeed, SplinePath

from .mission import MissionPlan, Step

LAND_BELOW_M = 1.0  # a landing leg ends this far under the ground: it touches down at speed
LAT_MARGIN = 0.8  # a leg's turns use at most this share of g tan(LIM_TILT)


@dataclass(frozen=True)
class LegSpec:
    """A leg before it begins (its start is where the reference will be then).

    kind     "line" (to ``target``; a None coordinate keeps the start's), "spline" (through
             ``points``, ``cruise`` and ``changes`` as a mission's), "land", "ray" (along
             ``direction`` at ``cruise``), "hold", "wait" (hold for ``seconds``)
    cruise   [m/s] along the path (line: 0 = MPC_XY_CRUISE with the vertical limits)
    yaw      heading to turn to [rad, ENU] (None: keep)
    mode     the commander's mode while it flies (None: unchanged)
    seqs     mission items reached at ``points`` (spline) or at the end (others)
    label    what the ground station is told when it begins
    """

    kind: str
    target: tuple[float | None, float | None, float | None] = (None, None, None)
    points: tuple[Vec3, ...] = ()
    cruise: float = 0.0
    changes: tuple[tuple[int, float], ...] = ()
    direction: Vec3 = (0.0, 0.0, 0.0)
    seconds: float = 0.0
    yaw: float | None = None
    mode: FlightMode | None = None
    seqs: tuple[int, ...] = ()
    label: str = ""


@dataclass(frozen=True)
class Leg:
    """A leg as the navigator flies it: its path and speed from ``start``, the mission items it
    completes (``knots``: sigma of each point with a seq), and how long to wait (wait legs)."""

    spec: LegSpec
    path: SplinePath | None
    speed: MissionSpeed | None
    knots: tuple[float, ...] = ()


def _v(values: Mapping[str, float], name: str) -> float:
    return float(values[name])


def _target(spec: LegSpec, start: Vec3) -> Vec3:
    return tuple(start[i] if spec.target[i] is None else float(spec.target[i])  # type: ignore
                 for i in range(3))


def _speed(path: SplinePath, cruise: float, values: Mapping[str, float],
           changes: tuple[tuple[int, float], ...] = (), blend: float | None = None
           ) -> MissionSpeed:
    a_lat = LAT_MARGIN * _v(values, "MAN_G") * math.tan(_v(values, "LIM_TILT"))
    cap = L.curvature_speed(path, a_lat)
    cruise = min(cruise, cap)
    changes = tuple((i, min(v, cap)) for i, v in changes)
    levels = [cruise] + [v for _, v in changes]
    acc = _v(values, "MPC_ACC_HOR")
    ramp = L.end_ramp(max(levels), acc, _v(values, "MIS_END_RAMP"))
    # a speed change blends over the length that keeps v dv/ds within about MPC_ACC_HOR (the
    # smoothstep's peak slope is 1.5 / blend)
    dv2 = max((abs(b * b - a * a) for a, b in zip(levels, levels[1:])), default=0.0)
    blend = max(blend or _v(values, "MIS_BLEND"), 0.75 * dv2 / acc)
    return MissionSpeed.at_waypoints(path, cruise, changes, blend=blend,
                                     end_ramp=min(ramp, path.length), tail="linear")


def _land_speed(path: SplinePath, height: float, values: Mapping[str, float]) -> MissionSpeed:
    """MPC_Z_VEL_MAX_DN above MPC_LAND_ALT1, MPC_LAND_SPEED below MPC_LAND_ALT2, blended in
    between (the end ramp lies under the ground)."""
    hi, lo = _v(values, "MPC_Z_VEL_MAX_DN"), _v(values, "MPC_LAND_SPEED")
    a1, a2 = _v(values, "MPC_LAND_ALT1"), _v(values, "MPC_LAND_ALT2")
    a1, a2 = max(a1, a2), min(a1, a2)
    ramp = min(0.5 * LAND_BELOW_M, path.length)
    if height <= a2 or hi <= lo:
        return MissionSpeed(path.length, min(lo, hi) if hi <= lo else lo, end_ramp=ramp)
    if height <= a1:  # start between the two heights: from the blended speed down to lo
        start = lo + (hi - lo) * (height - a2) / max(a1 - a2, 1e-9)
        return MissionSpeed(path.length, start, [(0.0, lo)], blend=max(height - a2, 0.01),
                            end_ramp=ramp)
    return MissionSpeed(path.length, hi, [(height - a1, lo)], blend=max(a1 - a2, 0.01),
                        end_ramp=ramp)


def build_leg(spec: LegSpec, start: Vec3, values: Mapping[str, float]) -> Leg | None:
    """The leg ``spec`` flown from ``start`` [m, ENU]; None when there is no path to fly
    (hold, wait, or a target where the vehicle already is)."""
    if spec.kind in ("hold", "wait"):
        return Leg(spec, None, None)
    if spec.kind == "land":
        ground = _v(values, "LND_ALT")
        path = L.leg_path(start, [(start[0], start[1], ground - LAND_BELOW_M)])
        if path is None:
            return None
        return Leg(spec, path, _land_speed(path, start[2] - ground, values))
    if spec.kind == "ray":
        d = spec.direction
        n = math.sqrt(sum(c * c for c in d))
        if n == 0.0 or spec.cruise <= 0.0:
            return Leg(replace(spec, kind="hold"), None, None)
        end = tuple(start[i] + d[i] / n * L.RAY_LENGTH for i in range(3))
        path = SplinePath([start, end])
        return Leg(spec, path, _speed(path, spec.cruise, values))
    if spec.kind == "line":
        end = _target(spec, start)
        path = L.leg_path(start, [end])
        if path is None:
            return None
        d = tuple(end[i] - start[i] for i in range(3))
        cruise = spec.cruise or L.line_speed(d, _v(values, "MPC_XY_CRUISE"),
                                             _v(values, "MPC_Z_VEL_MAX_UP"),
                                             _v(values, "MPC_Z_VEL_MAX_DN"))
        return Leg(spec, path, _speed(path, cruise, values))
    # a spline through the points, from the start (which may already be the first point:
    # within MIS_REACH, the start stands for it; see ``approach``)
    pts = list(spec.points)
    skip = 1 if pts and math.dist(pts[0], start) <= _v(values, "MIS_REACH") + 1e-3 else 0
    path = L.leg_path(start, pts[skip:])
    if path is None:
        return None
    # point i of the spec is knot i + 1 - skip of the path (skip: the start is point 0)
    changes = tuple((i + 1 - skip, v) for i, v in spec.changes)
    knots = tuple(path.knots[i + 1 - skip] for i in range(len(pts)))
    return Leg(spec, path, _speed(path, spec.cruise, values, changes), knots)


def approach(spec: LegSpec, start: Vec3, values: Mapping[str, float]) -> list[LegSpec]:
    """The legs that fly ``spec`` from ``start``: a spline whose first point is farther than
    MIS_REACH from the start is flown to along a line first (as PX4 flies to a mission's first
    waypoint), so that the spline is the mission's own and not bent by a short first chord."""
    if spec.kind != "spline" or not spec.points \
            or math.dist(spec.points[0], start) <= _v(values, "MIS_REACH") + 1e-3:
        return [spec]
    return [LegSpec("line", target=spec.points[0], cruise=spec.cruise, yaw=spec.yaw,
                    mode=spec.mode, label=f"{spec.label}: to the first waypoint"), spec]


# -- the modes ------------------------------------------------------------------------------
def takeoff_speed(values: Mapping[str, float]) -> float:
    return _v(values, "MPC_TKO_SPEED")


def takeoff_legs(z: float, values: Mapping[str, float], label: str = "") -> list[LegSpec]:
    """Climb to ENU height ``z`` [m] where the vehicle is, at MPC_TKO_SPEED."""
    return [LegSpec("line", target=(None, None, z), cruise=takeoff_speed(values),
                    label=label or f"takeoff to {z:.2f} m", mode=FlightMode.TAKEOFF)]


def goto_legs(target: Vec3, yaw: float | None = None, cruise: float = 0.0) -> list[LegSpec]:
    """Fly straight to ``target`` [m, ENU] and hold there (``cruise`` [m/s] along the line;
    0: MPC_XY_CRUISE within the vertical limits)."""
    return [LegSpec("line", target=target, yaw=yaw, cruise=cruise,
                    label="goto {:.1f}, {:.1f}, {:.1f} m".format(*target))]


def land_legs(mode: FlightMode | None = FlightMode.LAND, seq: int = -1) -> list[LegSpec]:
    return [LegSpec("land", mode=mode, seqs=(seq,) if seq >= 0 else (), label="landing")]


def rtl_legs(start: Vec3, home: Vec3, values: Mapping[str, float], seq: int = -1
             ) -> list[LegSpec]:
    """Return to launch from ``start``: climb to RTL_RETURN_ALT above home if lower, fly home
    at that height, descend to RTL_DESCEND_ALT above home, land."""
    rtl = FlightMode.RTL
    z_ret = max(start[2], home[2] + _v(values, "RTL_RETURN_ALT"))
    z_desc = min(z_ret, home[2] + _v(values, "RTL_DESCEND_ALT"))
    # a mission's return item counts as reached when the return begins, as in PX4
    out = [LegSpec("hold", mode=rtl, seqs=(seq,))] if seq >= 0 else []
    if z_ret > start[2] + 1e-3:
        out.append(LegSpec("line", target=(None, None, z_ret), mode=rtl,
                           label=f"return: climbing to {z_ret - home[2]:.1f} m above home"))
    out.append(LegSpec("line", target=(home[0], home[1], z_ret), mode=rtl,
                       label="return: flying home"))
    if z_desc < z_ret - 1e-3:
        out.append(LegSpec("line", target=(home[0], home[1], z_desc), mode=rtl,
                           label=f"return: descending to {z_desc - home[2]:.1f} m above home"))
    out += land_legs(rtl)
    return out


def mission_legs(plan: MissionPlan, start: Vec3, home: Vec3, landed: bool,
                 values: Mapping[str, float]) -> list[LegSpec]:
    """The mission's steps as legs from ``start``; a takeoff first if ``landed`` and the
    mission does not begin with one (to the first point's height, at least MIS_TAKEOFF_ALT
    above home)."""
    out: list[LegSpec] = []
    steps = list(plan.steps)
    if landed and steps and steps[0].kind != "takeoff":
        first = next((s.points[0] for s in steps if s.points), None)
        z = home[2] + _v(values, "MIS_TAKEOFF_ALT")
        if first is not None:
            z = max(z, first[2])
        out.append(LegSpec("line", target=(None, None, z), cruise=takeoff_speed(values),
                           label=f"mission: takeoff to {z - home[2]:.1f} m"))
    pos = start
    for s in steps:
        out += _step_legs(s, pos, home, values)
        pos = _step_end(s, pos, home, values)
    return out


def _step_legs(s: Step, pos: Vec3, home: Vec3, values: Mapping[str, float]) -> list[LegSpec]:
    seqs = (s.seq,) if s.seq >= 0 else ()
    if s.kind == "takeoff":
        return [LegSpec("line", target=(None, None, s.z), cruise=takeoff_speed(values),
                        seqs=seqs, label=f"mission: takeoff (item {s.seq})")]
    if s.kind == "waypoints":
        return [LegSpec("spline", points=s.points, cruise=s.cruise, changes=s.changes,
                        seqs=s.seqs, label=f"mission: {len(s.points)} waypoint"
                        + ("s" if len(s.points) != 1 else ""))]
    if s.kind == "wait":
        return [LegSpec("wait", seconds=s.seconds, seqs=seqs,
                        label=f"mission: holding {s.seconds:g} s (item {s.seq})")]
    if s.kind == "land":
        out = []
        if s.points:
            p = s.points[0]
            out.append(LegSpec("line", target=(p[0], p[1], None),
                               label=f"mission: to the landing point (item {s.seq})"))
        return out + [LegSpec("land", seqs=seqs, label=f"mission: landing (item {s.seq})")]
    return rtl_legs(pos, home, values, s.seq)  # rtl


def _step_end(s: Step, pos: Vec3, home: Vec3, values: Mapping[str, float]) -> Vec3:
    """Where the vehicle is after a step (for the next step's legs)."""
    if s.kind == "takeoff" and s.z is not None:
        return (pos[0], pos[1], s.z)
    if s.kind == "waypoints":
        return s.points[-1]
    if s.kind == "land":
        p = s.points[0] if s.points else pos
        return (p[0], p[1], _v(values, "LND_ALT"))
    if s.kind == "rtl":
        return (home[0], home[1], _v(values, "LND_ALT"))
    return pos


def offboard_legs(position: Vec3 | None, velocity: Vec3 | None, yaw: float | None
                  ) -> list[LegSpec]:
    """The leg of an offboard setpoint: a goto to ``position``, else a ray along
    ``velocity`` (a hold when it is zero), turning to ``yaw``."""
    if position is not None:
        return [LegSpec("line", target=position, yaw=yaw,
                        label="offboard: to {:.1f}, {:.1f}, {:.1f} m".format(*position))]
    v = velocity or (0.0, 0.0, 0.0)
    speed = math.sqrt(sum(c * c for c in v))
    if speed == 0.0:
        return [LegSpec("hold", yaw=yaw, label="offboard: holding")]
    return [LegSpec("ray", direction=v, cruise=speed, yaw=yaw,
                    label=f"offboard: {speed:.2f} m/s")]
