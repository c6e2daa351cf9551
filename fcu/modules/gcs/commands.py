"""COMMAND_LONG and COMMAND_INT from the ground stations, dispatched through one table of
small handlers (a command is accepted in either form, as PX4 accepts them).

Each handler takes the command (``Command``, decoded once from either message) and the link it
came on, acts on the firmware through the narrow ``CommandTarget`` interface, and returns an
``Outcome``: the MAV_RESULT for the COMMAND_ACK, an optional STATUSTEXT (the reason of a
refusal, or what was done), messages to send the requester after the ack, and an optional
action to run after the ack (a reboot). A command for another system or component is ignored;
one without a handler is answered MAV_RESULT_UNSUPPORTED.

    MAV_CMD_COMPONENT_ARM_DISARM          param1 1 arm, 0 disarm (ends a running maneuver)
    MAV_CMD_MISSION_START                 start the maneuver (the mission, or the PTH_ path)
    MAV_CMD_DO_PAUSE_CONTINUE             param1 0 pause (hold on the path), 1 continue
    MAV_CMD_NAV_LAND                      land: stop, descend, disarm after touchdown
    MAV_CMD_NAV_TAKEOFF                   param7 altitude AMSL (NaN: MIS_TAKEOFF_ALT above home)
    MAV_CMD_NAV_RETURN_TO_LAUNCH          return to launch
    MAV_CMD_DO_REPOSITION                 goto: params 5-7 lat, lon, alt (NaN: where it is),
                                          param4 yaw [rad, NED as PX4 reads it; NaN: keep],
                                          param1 ground speed [m/s] (-1: MPC_XY_CRUISE)
    MAV_CMD_DO_SET_MODE                   param1 MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, params 2-3
                                          PX4 main and sub mode (fcu.mavlink.px4_modes)
    MAV_CMD_DO_SET_HOME                   param1 1: home here; else the position of params 5-7
    MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN     param1 1: reboot (disarmed only)
    MAV_CMD_SET_MESSAGE_INTERVAL          param1 message id, param2 interval [us] (-1 off,
                                          0 default)
    MAV_CMD_REQUEST_MESSAGE               param1 message id: sent once
    MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES   AUTOPILOT_VERSION
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mavlink

from fcu.contracts import FlightMode, Severity
from fcu.mavlink import px4_modes
from fcu.modules.core import FirmwareCore
from fcu.modules.gcs.streams import StreamSchedule

M = mavlink
ACCEPTED, DENIED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED


def param_int(x: float) -> int:
    """A command float parameter that carries an integer; -1 for NaN, inf or a fraction (no
    command takes -1 where an id or an option is meant, so it is refused downstream)."""
    if not math.isfinite(x) or x != int(x):
        return -1
    return int(x)


@dataclass(frozen=True, slots=True)
class Command:
    """One command: its MAV_CMD id, params 1..7, and who sent it to whom. From COMMAND_INT,
    params 5 and 6 are its x and y (int32: degrees * 1e7 in global frames) and ``frame`` its
    frame; from COMMAND_LONG ``frame`` is None and params 5 and 6 are floats (degrees)."""

    command: int
    params: tuple[float, ...]
    target_system: int
    target_component: int
    source_system: int
    source_component: int
    frame: int | None = None

    @classmethod
    def from_long(cls, msg: Any) -> Command:
        return cls(int(msg.command), (msg.param1, msg.param2, msg.param3, msg.param4,
                                      msg.param5, msg.param6, msg.param7),
                   int(msg.target_system), int(msg.target_component), msg.get_srcSystem(),
                   msg.get_srcComponent())

    @classmethod
    def from_int(cls, msg: Any) -> Command:
        return cls(int(msg.command), (msg.param1, msg.param2, msg.param3, msg.param4,
                                      float(msg.x), float(msg.y), msg.z),
                   int(msg.target_system), int(msg.target_component), msg.get_srcSystem(),
                   msg.get_srcComponent(), int(msg.frame))

    @classmethod
    def of(cls, msg: Any) -> Command:
        return cls.from_int(msg) if msg.get_type() == "COMMAND_INT" else cls.from_long(msg)

    def position(self) -> tuple[float, float, float]:
        """(latitude, longitude [deg], altitude [m]) of params 5-7."""
        scale = 1e-7 if self.frame is not None else 1.0
        return self.params[4] * scale, self.params[5] * scale, self.params[6]

    @property
    def param1(self) -> float:
        return self.params[0]

    @property
    def param2(self) -> float:
        return self.params[1]


@dataclass
class Outcome:
    """What a handler decided: the COMMAND_ACK result, a STATUSTEXT, replies, a later action."""

    result: int
    text: str | None = None
    severity: Severity = Severity.WARNING
    replies: list[M.MAVLink_message] = field(default_factory=list)
    then: Callable[[], None] | None = None

    @classmethod
    def ok(cls, text: str | None = None) -> Outcome:
        return cls(ACCEPTED, text, Severity.INFO)

    @classmethod
    def refused(cls, text: str, result: int = DENIED) -> Outcome:
        return cls(result, text, Severity.WARNING)


class CommandTarget(Protocol):
    """What the commands act on: the firmware process (fcu.app.Firmware)."""

    core: FirmwareCore
    lockstep: bool

    def plant_alive(self) -> bool: ...

    def maneuver_started(self) -> None: ...

    def maneuver_ended(self) -> None: ...

    def reboot(self) -> None: ...

    def one_shot(self, mid: int) -> list[M.MAVLink_message]: ...

    def enu_of(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]: ...

    def statustext(self, text: str, severity: int = ...) -> None: ...


class Link(Protocol):
    """The ground-station link a command came on (fcu.modules.gcs.links.GcsLink)."""

    sched: StreamSchedule

    def send(self, msg: M.MAVLink_message, addr: Any) -> bool: ...


class CommandDispatcher:
    """COMMAND_LONG -> handler -> COMMAND_ACK (+ STATUSTEXT, replies, action)."""

    def __init__(self, sysid: int, target: CommandTarget, compid: int = 1) -> None:
        self.sysid = sysid
        self.compid = compid
        self.target = target
        self.table: dict[int, Callable[[Command, Link], Outcome]] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            M.MAV_CMD_MISSION_START: self._mission_start,
            M.MAV_CMD_DO_PAUSE_CONTINUE: self._pause_continue,
            M.MAV_CMD_NAV_LAND: self._land,
            M.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._rtl,
            M.MAV_CMD_DO_REPOSITION: self._reposition,
            M.MAV_CMD_DO_SET_MODE: self._set_mode,
            M.MAV_CMD_DO_SET_HOME: self._set_home,
            M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: self._reboot,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_interval,
            M.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._request_capabilities,
        }

    def handle(self, msg: Any, link: Link, addr: Any) -> None:
        """Answer one COMMAND_LONG or COMMAND_INT received on ``link`` from ``addr``."""
        if msg.target_system not in (0, self.sysid) or msg.target_component not in (0, self.compid):
            return
        cmd = Command.of(msg)
        handler = self.table.get(cmd.command)
        out = handler(cmd, link) if handler is not None else Outcome(M.MAV_RESULT_UNSUPPORTED)
        if out.text:
            self.target.statustext(out.text, out.severity)
        link.send(M.MAVLink_command_ack_message(cmd.command, out.result, 0, 0,
                                                cmd.source_system, cmd.source_component), addr)
        for m in out.replies:
            link.send(m, addr)
        if out.then is not None:
            out.then()

    # -- the vehicle ----------------------------------------------------------------------
    def _arm_disarm(self, cmd: Command, link: Link) -> Outcome:
        core = self.target.core
        if cmd.param1 not in (0.0, 1.0):
            return Outcome.refused(f"arm/disarm refused: param1 must be 1 or 0, got "
                                   f"{cmd.param1:g}")
        if cmd.param1 == 1.0:
            reason = core.arm()
            return Outcome.refused(reason) if reason else Outcome.ok("armed")
        was = core.running
        core.disarm()
        self.target.maneuver_ended()
        return Outcome.ok("disarmed" + (": maneuver stopped" if was else ""))

    def _mission_start(self, cmd: Command, link: Link) -> Outcome:
        t = self.target
        if t.lockstep and not t.plant_alive():
            return Outcome.refused("start refused: no state from the plant",
                                   M.MAV_RESULT_TEMPORARILY_REJECTED)
        reason = t.core.start()
        if reason:
            return Outcome.refused(reason)
        t.maneuver_started()
        return Outcome.ok("maneuver started")

    def _pause_continue(self, cmd: Command, link: Link) -> Outcome:
        core = self.target.core
        if cmd.param1 not in (0.0, 1.0):
            return Outcome.refused(f"pause/continue refused: param1 must be 0 or 1, got "
                                   f"{cmd.param1:g}")
        pause = cmd.param1 == 0.0
        reason = core.pause() if pause else core.resume()
        if reason:
            return Outcome.refused(reason)
        return Outcome.ok("paused: holding on the path" if pause else "continuing")

    def _land(self, cmd: Command, link: Link) -> Outcome:
        core = self.target.core
        reason = core.land()
        return Outcome.refused(reason) if reason else Outcome.ok(core.landing_text())

    # -- the flight modes ---------------------------------------------------------------
    def _flying(self, act: Callable[[], str | None], done: str) -> Outcome:
        """Run a mode command; a flight that begins with it starts the onboard log."""
        t = self.target
        if t.lockstep and not t.plant_alive():
            return Outcome.refused(f"{done} refused: no state from the plant",
                                   M.MAV_RESULT_TEMPORARILY_REJECTED)
        was = t.core.running
        reason = act()
        if reason:
            return Outcome.refused(reason)
        if t.core.running and not was:
            t.maneuver_started()
        return Outcome.ok(done)

    def _takeoff(self, cmd: Command, link: Link) -> Outcome:
        alt = cmd.params[6]
        z = None if not math.isfinite(alt) else self.target.enu_of(
            *self._lat_lon_here(), alt)[2]
        return self._flying(lambda: self.target.core.takeoff(z), "taking off")

    def _rtl(self, cmd: Command, link: Link) -> Outcome:
        return self._flying(self.target.core.rtl, "returning to launch")

    def _lat_lon_here(self) -> tuple[float, float]:
        """The origin's latitude and longitude [deg] (altitudes convert about it)."""
        v = self.target.core.values
        return v["HOME_LAT_E7"] * 1e-7, v["HOME_LON_E7"] * 1e-7

    def _reposition(self, cmd: Command, link: Link) -> Outcome:
        core = self.target.core
        lat, lon, alt = cmd.position()
        here = core.meas.r if core.meas is not None else (0.0, 0.0, 0.0)
        if core.running:
            here = core.navigator.reference.geometry(core.controller.st.rho, core.t)[0]
        if math.isfinite(lat) and math.isfinite(lon) and not (lat == 0.0 and lon == 0.0):
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
                return Outcome.refused(f"goto refused: lat {lat:g}, lon {lon:g} is not a "
                                       "position")
            e, n, _ = self.target.enu_of(lat, lon, 0.0)
        else:
            e, n = here[0], here[1]
        if not math.isfinite(alt):
            z = here[2]
        elif cmd.frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            z = (core.home[2] if core.home is not None else 0.0) + alt
        else:
            z = self.target.enu_of(*self._lat_lon_here(), alt)[2]
        yaw = cmd.params[3]
        psi = None if not math.isfinite(yaw) else math.pi / 2.0 - yaw  # NED heading -> ENU
        speed = cmd.params[0] if math.isfinite(cmd.params[0]) and cmd.params[0] > 0 else None
        return self._flying(lambda: core.goto((e, n, z), psi, speed),
                            f"goto {e:.1f} m east, {n:.1f} m north, {z:.1f} m up")

    def _set_mode(self, cmd: Command, link: Link) -> Outcome:
        base, main, sub = param_int(cmd.params[0]), param_int(cmd.params[1]), \
            param_int(cmd.params[2])
        if base < 0 or not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return Outcome.refused("set mode refused: only PX4 custom modes are supported "
                                   "(param1 with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)",
                                   M.MAV_RESULT_UNSUPPORTED)
        mode = px4_modes.mode_of(main, sub)
        name = px4_modes.name(px4_modes.custom_mode(max(main, 0), max(sub, 0)))
        if mode is None:
            return Outcome.refused(f"set mode refused: {name} is not a mode of this firmware "
                                   "(AUTO.LOITER, AUTO.MISSION, AUTO.TAKEOFF, AUTO.LAND, "
                                   "AUTO.RTL, OFFBOARD)", M.MAV_RESULT_UNSUPPORTED)
        core = self.target.core
        # already there: a flight in that mode; for HOLD also at rest (a goto is AUTO.LOITER
        # too: HOLD during one stops it)
        if mode is FlightMode.HOLD:
            already = not core.running or core.navigator.holding
        else:
            already = core.running
        if mode is core.mode and already:
            return Outcome.ok(f"already in {name}")
        return self._flying(lambda: core.set_mode(mode), f"mode {name}")

    def _set_home(self, cmd: Command, link: Link) -> Outcome:
        t = self.target
        if cmd.param1 == 1.0:
            here = t.core.meas
            if here is None:
                return Outcome.refused("set home refused: no position yet",
                                       M.MAV_RESULT_TEMPORARILY_REJECTED)
            t.core.set_home(here.r)
            return Outcome.ok("home set at the current position")
        lat, lon, alt = cmd.position()
        if not (all(math.isfinite(x) for x in (lat, lon, alt)) and -90.0 <= lat <= 90.0
                and -180.0 <= lon <= 180.0):
            return Outcome.refused(f"set home refused: lat {lat:g}, lon {lon:g}, alt {alt:g} is "
                                   "not a position")
        t.core.set_home(t.enu_of(lat, lon, alt))
        return Outcome.ok(f"home set at lat {lat:.7f}, lon {lon:.7f}, alt {alt:.2f} m")

    def _reboot(self, cmd: Command, link: Link) -> Outcome:
        if param_int(cmd.param1) != 1:
            return Outcome.refused("only reboot (param1 = 1) is supported",
                                   M.MAV_RESULT_UNSUPPORTED)
        if self.target.core.armed:
            return Outcome.refused("reboot refused: disarm first")
        return Outcome(ACCEPTED, then=self.target.reboot)

    # -- the MAVLink module ---------------------------------------------------------------
    def _set_interval(self, cmd: Command, link: Link) -> Outcome:
        iv = cmd.param2 if math.isfinite(cmd.param2) else None
        good = iv is not None and link.sched.set_interval(param_int(cmd.param1), iv)
        return Outcome(ACCEPTED if good else DENIED)

    def _one_shot(self, mid: int) -> Outcome:
        out = self.target.one_shot(mid)
        return Outcome(ACCEPTED if out else DENIED, replies=out)

    def _request_message(self, cmd: Command, link: Link) -> Outcome:
        return self._one_shot(param_int(cmd.param1))

    def _request_capabilities(self, cmd: Command, link: Link) -> Outcome:
        return self._one_shot(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
