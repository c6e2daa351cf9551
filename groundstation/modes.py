"""The ground-station commands that fly the modes of a running vehicle::

    gcs takeoff [ALT]                  MAV_CMD_NAV_TAKEOFF to ALT m above home (default: the
                                       vehicle's MIS_TAKEOFF_ALT)
    gcs goto N E [ALT]                 MAV_CMD_DO_REPOSITION to N m north and E m east of the
    gcs goto --lat LAT --lon LON [ALT]   local origin (or a latitude and longitude), ALT m above
                                       home (default: the current height); --yaw DEG (0 north,
                                       90 east), --speed M/S
    gcs hold                           AUTO.LOITER: stop and hold (MAV_CMD_DO_SET_MODE)
    gcs land                           MAV_CMD_NAV_LAND: descend and disarm after touchdown
    gcs rtl                            MAV_CMD_NAV_RETURN_TO_LAUNCH
    gcs mode NAME                      MAV_CMD_DO_SET_MODE: hold, mission, takeoff, land, rtl,
                                       offboard (or PX4's names, AUTO.LOITER ...)

Each waits for its COMMAND_ACK and prints the result and the vehicle's reason (exit 1 if
refused); the options are groundstation.link_options' (``--connect``, ``--sysid``, ...).
Positions go out as PX4 reads them: DO_REPOSITION in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT with the
yaw in radians; the local origin comes from the vehicle's HOME_LAT_E7, HOME_LON_E7.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from pymavlink.dialects.v20 import common as M

from fcu.frames import enu_to_geodetic
from fcu.mavlink import px4_modes
from fcu.platform.argtypes import number
from groundstation.client.vehicle import VehicleClient, result_name
from groundstation.errors import UsageError
from groundstation.link_options import common_options, connect, per_try

NAN = math.nan


def _report(verb: str, client: VehicleClient, result: int) -> int:
    reason = client.last_reason
    print(f"{verb}: {result_name(result)}" + (f" ({reason})" if reason else ""))
    return 0 if result == M.MAV_RESULT_ACCEPTED else 1


def _number(text: str, what: str) -> float:
    """A finite number of the command line (argtypes.number's check), or a UsageError."""
    try:
        return number(what)(text)
    except argparse.ArgumentTypeError as e:
        raise UsageError(str(e)) from None


def _home_amsl(client: VehicleClient, timeout: float) -> float:
    """The home position's altitude AMSL [m] (HOME_POSITION, asked for)."""
    h = client.request_message(M.MAVLINK_MSG_ID_HOME_POSITION, timeout=timeout)
    return h.altitude / 1000.0


def cmd_takeoff(args: argparse.Namespace) -> int:
    """``gcs takeoff [ALT]``."""
    alt = None if args.alt is None else _number(args.alt, "ALT")
    if alt is not None and alt <= 0.0:
        raise UsageError(f"ALT must be above home (> 0 m), got {args.alt}")
    with connect(args) as client:
        amsl = NAN if alt is None else _home_amsl(client, per_try(args)) + alt
        result = client.command(M.MAV_CMD_NAV_TAKEOFF, NAN, 0, 0, NAN, NAN, NAN, amsl,
                                timeout=per_try(args))
        return _report("takeoff", client, result)


def _goto_target(args: argparse.Namespace) -> tuple[float | None, float | None, float]:
    """(north, east, alt) from N E [ALT] (lat/lon given: (None, None, alt))."""
    nums = [_number(x, "N E [ALT]") for x in args.position]
    if args.lat is not None or args.lon is not None:
        if args.lat is None or args.lon is None:
            raise UsageError("--lat and --lon go together")
        if len(nums) > 1:
            raise UsageError("with --lat/--lon give at most ALT, not N E")
        return None, None, nums[0] if nums else NAN
    if len(nums) not in (2, 3):
        raise UsageError("goto needs N E [ALT] (metres north and east of the local origin, "
                         "metres above home) or --lat LAT --lon LON [ALT]")
    return nums[0], nums[1], nums[2] if len(nums) == 3 else NAN


def cmd_goto(args: argparse.Namespace) -> int:
    """``gcs goto N E [ALT]`` / ``gcs goto --lat LAT --lon LON [ALT]``."""
    north, east, alt = _goto_target(args)
    lat = None if args.lat is None else _number(args.lat, "--lat")
    lon = None if args.lon is None else _number(args.lon, "--lon")
    if lat is not None and not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise UsageError(f"--lat {args.lat} --lon {args.lon} is not a position")
    yaw = NAN if args.yaw is None else math.radians(_number(args.yaw, "--yaw"))
    speed = -1.0 if args.speed is None else _number(args.speed, "--speed")
    if args.speed is not None and speed <= 0.0:
        raise UsageError(f"--speed must be > 0 m/s, got {args.speed}")
    with connect(args) as client:
        if lat is None:
            lat0 = client.param_get("HOME_LAT_E7", timeout=per_try(args)) * 1e-7
            lon0 = client.param_get("HOME_LON_E7", timeout=per_try(args)) * 1e-7
            lat, lon, _ = enu_to_geodetic(east, north, 0.0, lat0, lon0, 0.0)
        result = client.command(M.MAV_CMD_DO_REPOSITION, speed,
                                M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, yaw,
                                round(lat * 1e7), round(lon * 1e7), alt,
                                frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, timeout=per_try(args))
        return _report("goto", client, result)


def _set_mode(args: argparse.Namespace, name: str, verb: str) -> int:
    mode = px4_modes.NAMES.get(name.lower())
    if mode is None:
        raise UsageError(f"unknown mode {name!r}; one of: hold, mission, takeoff, land, rtl, "
                         "offboard (or AUTO.LOITER, AUTO.MISSION, ...)")
    main, sub = px4_modes.FOR_MODE[mode]
    with connect(args) as client:
        result = client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                main, sub, timeout=per_try(args))
        return _report(verb, client, result)


def cmd_hold(args: argparse.Namespace) -> int:
    """``gcs hold``."""
    return _set_mode(args, "hold", "hold")


def cmd_mode(args: argparse.Namespace) -> int:
    """``gcs mode NAME``."""
    return _set_mode(args, args.name, f"mode {args.name}")


def cmd_land(args: argparse.Namespace) -> int:
    """``gcs land``: MAV_CMD_NAV_LAND (stop, descend, disarm COM_DISARM_LAND after
    touchdown)."""
    with connect(args) as client:
        return _report("land", client, client.command(M.MAV_CMD_NAV_LAND, timeout=per_try(args)))


def cmd_rtl(args: argparse.Namespace) -> int:
    """``gcs rtl``: MAV_CMD_NAV_RETURN_TO_LAUNCH."""
    with connect(args) as client:
        return _report("rtl", client, client.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                                                     timeout=per_try(args)))


def add_parsers(sub: Any) -> None:
    common = common_options()
    p = sub.add_parser("takeoff", parents=[common],
                       help="take off to ALT m above home (MAV_CMD_NAV_TAKEOFF)")
    p.add_argument("alt", nargs="?", metavar="ALT",
                   help="metres above home (default: the vehicle's MIS_TAKEOFF_ALT)")
    p.set_defaults(func=cmd_takeoff)
    p = sub.add_parser("goto", parents=[common],
                       help="fly to a point and hold there (MAV_CMD_DO_REPOSITION)")
    p.add_argument("position", nargs="*", metavar="N E [ALT]",
                   help="metres north and east of the local origin, metres above home "
                        "(default: the current height)")
    p.add_argument("--lat", metavar="DEG", help="latitude instead of N E")
    p.add_argument("--lon", metavar="DEG", help="longitude instead of N E")
    p.add_argument("--yaw", metavar="DEG", help="heading to turn to (0 north, 90 east; "
                   "default: keep)")
    p.add_argument("--speed", metavar="M/S", help="speed along the way (default: the "
                   "vehicle's MPC_XY_CRUISE)")
    p.set_defaults(func=cmd_goto)
    for name, func, text in (("hold", cmd_hold, "stop and hold where the vehicle is"),
                             ("land", cmd_land, "land: descend, disarm after touchdown "
                              "(MAV_CMD_NAV_LAND)"),
                             ("rtl", cmd_rtl, "return to launch and land "
                              "(MAV_CMD_NAV_RETURN_TO_LAUNCH)")):
        p = sub.add_parser(name, parents=[common], help=text)
        p.set_defaults(func=func)
    p = sub.add_parser("mode", parents=[common], help="switch the flight mode "
                       "(MAV_CMD_DO_SET_MODE)")
    p.add_argument("name", help="hold, mission, takeoff, land, rtl, offboard")
    p.set_defaults(func=cmd_mode)
