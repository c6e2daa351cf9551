"""PX4's flight modes as HEARTBEAT carries them, encoded and decoded in this one place.

PX4 puts its mode in HEARTBEAT.custom_mode as ``main_mode << 16 | sub_mode << 24``
(px4_custom_mode.h) with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in base_mode; the ground stations
(QGroundControl, MAVProxy, pymavlink's interpret_px4_mode, MAVSDK) decode the same table.
No I/O.
"""

from __future__ import annotations

from fcu.contracts import FlightMode

MAIN_MODES: dict[int, str] = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO",
                              6: "OFFBOARD", 7: "STABILIZED", 8: "RATTITUDE", 9: "SIMPLE",
                              10: "TERMINATION"}
AUTO = 4
AUTO_SUB_MODES: dict[int, str] = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL",
                                  6: "LAND", 8: "FOLLOW_TARGET", 9: "PRECLAND", 10: "VTOL_TAKEOFF"}
AUTO_TAKEOFF, AUTO_LOITER, AUTO_MISSION, AUTO_RTL, AUTO_LAND = 2, 3, 4, 5, 6
OFFBOARD = 6
POSCTL = 3

#: The commander's modes as PX4 custom modes (main, sub).
FOR_MODE: dict[FlightMode, tuple[int, int]] = {
    FlightMode.HOLD: (AUTO, AUTO_LOITER),
    FlightMode.MANEUVER: (AUTO, AUTO_MISSION),
    FlightMode.LAND: (AUTO, AUTO_LAND),
    FlightMode.TAKEOFF: (AUTO, AUTO_TAKEOFF),
    FlightMode.RTL: (AUTO, AUTO_RTL),
    FlightMode.OFFBOARD: (OFFBOARD, 0),
}


def custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode of PX4 main mode ``main`` and sub mode ``sub``."""
    return (main & 0xFF) << 16 | (sub & 0xFF) << 24


def custom_mode_of(mode: FlightMode) -> int:
    """HEARTBEAT.custom_mode of a commander mode."""
    return custom_mode(*FOR_MODE[mode])


def split(custom: int) -> tuple[int, int]:
    """(main mode, sub mode) of a HEARTBEAT.custom_mode."""
    return (custom >> 16) & 0xFF, (custom >> 24) & 0xFF


def name(custom: int) -> str:
    """PX4's name of a HEARTBEAT.custom_mode, e.g. ``AUTO.MISSION``, ``OFFBOARD``."""
    main, sub = split(custom)
    text = MAIN_MODES.get(main, f"MODE{main}")
    if main == AUTO:
        text += "." + AUTO_SUB_MODES.get(sub, str(sub))
    return text


def mode_of(main: int, sub: int) -> FlightMode | None:
    """The commander mode a MAV_CMD_DO_SET_MODE with PX4 custom mode (main, sub) asks for, or
    None if the firmware has no such mode (OFFBOARD takes any sub mode, as PX4's)."""
    if main == OFFBOARD:
        return FlightMode.OFFBOARD
    for mode, (m, s) in FOR_MODE.items():
        if (m, s) == (main, sub):
            return mode
    return None


#: Names a user may give a mode (``gcs mode NAME``): the firmware's, MAVSDK's and PX4's.
NAMES: dict[str, FlightMode] = {
    "hold": FlightMode.HOLD, "loiter": FlightMode.HOLD, "auto.loiter": FlightMode.HOLD,
    "mission": FlightMode.MANEUVER, "maneuver": FlightMode.MANEUVER,
    "auto.mission": FlightMode.MANEUVER,
    "land": FlightMode.LAND, "auto.land": FlightMode.LAND,
    "takeoff": FlightMode.TAKEOFF, "auto.takeoff": FlightMode.TAKEOFF,
    "rtl": FlightMode.RTL, "return": FlightMode.RTL, "return_to_launch": FlightMode.RTL,
    "auto.rtl": FlightMode.RTL,
    "offboard": FlightMode.OFFBOARD,
}
