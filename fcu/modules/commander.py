"""The commander: arming, the flight mode and its transitions, the failsafe flags, the landed
state and auto-disarm, reported as fcu.contracts.VehicleStatus. No I/O.

Modes (PX4's custom modes on the wire, fcu.mavlink.px4_modes):

    HOLD      idle (armed on the ground or on a stand, motors off), or holding a point in the
              air, or flying to one (goto, as PX4's reposition does in hold)
    MANEUVER  the paper's maneuver or a mission (AUTO.MISSION); pause/continue inside it
    TAKEOFF   climbing to the takeoff altitude, then HOLD
    LAND      descending to touchdown; disarmed COM_DISARM_LAND later
    RTL       climb, fly home, descend, land
    OFFBOARD  following SET_POSITION_TARGET_LOCAL_NED setpoints

``running``: the controller flies a reference (every mode in the air; MANEUVER and the others
once started from the ground). Transitions are refused with a reason the ground station sees
in STATUSTEXT: takeoff while flying, a mode change while disarmed, offboard without a setpoint
stream, land on the ground. Any mode --disarm / plant reset / non-finite output--> HOLD, not
running.

Auto-disarm, as PX4's commander: COM_DISARM_LAND seconds after a touchdown, and
COM_DISARM_PRFLT seconds after arming on the ground without taking off (-1 disables either).
Arming checks the whole parameter table (fcu.params.validate). The failsafe flags:
``failsafe`` (the plant link is lost in real time: the controller is frozen at hover thrust),
``gcs_lost`` (no ground station for --gcs-timeout) with ``gcs_held`` (that loss paused the
maneuver).
"""

from __future__ import annotations

from collections.abc import Mapping

from fcu import params as ptable
from fcu.contracts import FlightMode, LandedState, VehicleStatus

ON_GROUND_MARGIN_M = 0.1  # within this of LND_ALT [m]: on the ground
TAKEN_OFF_M = 0.5  # above the ground by this much [m]: the vehicle has taken off


class Commander:
    """The vehicle's mode state machine."""

    def __init__(self) -> None:
        self.armed = False
        self.mode = FlightMode.HOLD
        self.running = False  # the controller flies a reference
        self.paused = False
        self.failsafe = False  # real time, plant link lost while running
        self.gcs_lost = False
        self.gcs_held = False  # the hold of the current ground-station loss paused the maneuver
        self.landed_at: float | None = None  # maneuver time [s] of the last touchdown
        self.touchdown_s: float | None = None  # firmware time [s] of that touchdown
        self.armed_s: float | None = None  # firmware time [s] of arming
        self.took_off = False  # since arming

    def status(self, z: float | None = None, ground_z: float = 0.0,
               landing: bool = False) -> VehicleStatus:
        """The vehicle status; ``z`` [m, ENU up] is the measured height, ``ground_z`` the
        ground's (LND_ALT), ``landing`` whether a landing leg flies, for the landed state."""
        on_ground = z is not None and z <= ground_z + ON_GROUND_MARGIN_M
        if not self.armed or self.touchdown_s is not None:  # disarmed is landed, as in PX4
            landed = LandedState.ON_GROUND
        elif self.running and (landing or self.mode is FlightMode.LAND):
            landed = LandedState.LANDING
        elif self.running and self.mode is FlightMode.TAKEOFF:
            landed = LandedState.TAKEOFF
        elif self.running:
            landed = LandedState.ON_GROUND if on_ground and not self.took_off \
                else LandedState.IN_AIR
        elif z is None:
            landed = LandedState.UNDEFINED
        else:
            landed = LandedState.ON_GROUND if on_ground else LandedState.IN_AIR
        return VehicleStatus(self.mode, self.armed, self.running, self.paused, self.failsafe,
                             landed)

    # -- arming ---------------------------------------------------------------------------
    def arm(self, values: Mapping[str, float], now_s: float) -> str | None:
        """Arm at firmware time ``now_s`` [s]; returns a refusal reason or None."""
        errs = ptable.validate(dict(values))
        if errs:
            return f"arming refused: {errs[0]}"
        if not self.armed:
            self.armed_s = now_s
            self.took_off = False
            self.touchdown_s = None
        self.armed = True
        return None

    def disarm(self) -> None:
        """Disarm; ends a flight."""
        self.stop()
        self.armed = False
        self.armed_s = None
        self.touchdown_s = None

    def auto_disarm_due(self, now_s: float, on_ground: bool, values: Mapping[str, float]
                        ) -> str | None:
        """Why the vehicle disarms itself now (COM_DISARM_LAND after a touchdown,
        COM_DISARM_PRFLT on the ground without a takeoff), or None."""
        if not self.armed:
            return None
        after_land = values["COM_DISARM_LAND"]
        if self.touchdown_s is not None and after_land >= 0.0 \
                and now_s - self.touchdown_s >= after_land:
            return f"disarmed {after_land:g} s after landing (COM_DISARM_LAND)"
        preflight = values["COM_DISARM_PRFLT"]
        if (not self.running and not self.took_off and on_ground and preflight >= 0.0
                and self.armed_s is not None and now_s - self.armed_s >= preflight):
            return f"disarmed: no takeoff within {preflight:g} s of arming (COM_DISARM_PRFLT)"
        return None

    # -- the maneuver ---------------------------------------------------------------------
    def start_refusal(self) -> str | None:
        if not self.armed:
            return "start refused: not armed"
        if self.running and self.mode is FlightMode.MANEUVER:
            return "start refused: the maneuver is already running"
        return None

    def start(self, mode: FlightMode = FlightMode.MANEUVER) -> None:
        """The controller starts (or goes on) flying, in ``mode``."""
        self.mode = mode
        self.running = True
        self.paused = False
        self.touchdown_s = None

    def mode_refusal(self, mode: FlightMode, what: str) -> str | None:
        """Why ``what`` (a command's name) cannot switch to ``mode`` now, or None."""
        if not self.armed:
            return f"{what} refused: not armed"
        if self.touchdown_s is not None:
            return f"{what} refused: landed (disarming)"
        if mode is FlightMode.TAKEOFF and self.running:
            return f"{what} refused: already flying"
        if mode in (FlightMode.LAND, FlightMode.RTL) and not self.running:
            return f"{what} refused: not flying"
        return None

    def pause_refusal(self) -> str | None:
        if not self.running or self.mode is not FlightMode.MANEUVER:
            return "pause refused: the maneuver is not running"
        if self.paused:
            return "pause refused: already paused"
        return None

    def resume_refusal(self) -> str | None:
        if not self.running:
            return "continue refused: the maneuver is not running"
        if self.mode is FlightMode.LAND:
            return "continue refused: landing"
        if self.mode is not FlightMode.MANEUVER:
            return "continue refused: the maneuver is not running"
        if not self.paused:
            return "continue refused: not paused"
        return None

    def land_refusal(self) -> str | None:
        if self.mode is FlightMode.LAND and self.running:
            return "land refused: already landing"
        if not self.running:
            return "land refused: not flying"
        return None

    def land(self) -> None:
        self.mode = FlightMode.LAND
        self.paused = True

    def touched_down(self, now_s: float, t: float) -> None:
        """A landing reached the ground at firmware time ``now_s`` (maneuver time t) [s]: the
        controller stops (motors off); auto-disarm follows."""
        self.landed_at = t
        self.touchdown_s = now_s
        self.running = False
        self.paused = False

    def stop(self) -> None:
        """The flight ends (the vehicle stays armed)."""
        self.mode = FlightMode.HOLD
        self.running = False
        self.paused = False
        self.failsafe = False
