"""The commander: arming, the flight mode and its transitions, the link-failsafe state and the
landed state, reported as fcu.contracts.VehicleStatus. No I/O.

Transitions (each refused with a reason when it does not apply; the reasons are what the
ground station sees in STATUSTEXT):

    disarmed --arm--> armed, HOLD --start--> MANEUVER <--pause/continue--> MANEUVER (paused)
    MANEUVER --land--> LAND --touchdown--> disarmed
    any --disarm / stop / plant reset / non-finite output--> HOLD (disarm: disarmed)

Arming checks the whole parameter table (fcu.params.validate). The failsafe flags: ``failsafe``
(the plant link is lost in real time: the controller is frozen at hover thrust), ``gcs_lost``
(no ground station for --gcs-timeout) with ``gcs_held`` (that loss paused the maneuver).
"""

from __future__ import annotations

from collections.abc import Mapping

from fcu import params as ptable
from fcu.contracts import FlightMode, LandedState, VehicleStatus

ON_GROUND_MARGIN_M = 0.1  # disarmed within this of LND_ALT [m]: on the ground


class Commander:
    """The vehicle's mode state machine."""

    def __init__(self) -> None:
        self.armed = False
        self.mode = FlightMode.HOLD
        self.paused = False
        self.failsafe = False  # real time, plant link lost while running
        self.gcs_lost = False
        self.gcs_held = False  # the hold of the current ground-station loss paused the maneuver
        self.landed_at: float | None = None  # maneuver time [s] of the last touchdown

    @property
    def running(self) -> bool:
        """A maneuver runs (flying a reference): MANEUVER or LAND."""
        return self.mode is not FlightMode.HOLD

    def status(self, z: float | None = None, ground_z: float = 0.0) -> VehicleStatus:
        """The vehicle status; ``z`` [m, ENU up] is the measured height, ``ground_z`` the
        ground's (LND_ALT), for the landed state."""
        if self.mode is FlightMode.LAND:
            landed = LandedState.LANDING
        elif self.running:
            landed = LandedState.IN_AIR
        elif not self.armed:  # as PX4's land detector: disarmed is landed
            landed = LandedState.ON_GROUND
        elif z is None:
            landed = LandedState.UNDEFINED
        else:
            landed = (LandedState.ON_GROUND if z <= ground_z + ON_GROUND_MARGIN_M
                      else LandedState.IN_AIR)
        return VehicleStatus(self.mode, self.armed, self.running, self.paused, self.failsafe,
                             landed)

    # -- arming ---------------------------------------------------------------------------
    def arm(self, values: Mapping[str, float]) -> str | None:
        """Arm; returns a refusal reason or None."""
        errs = ptable.validate(dict(values))
        if errs:
            return f"arming refused: {errs[0]}"
        self.armed = True
        return None

    def disarm(self) -> None:
        """Disarm; ends a running maneuver."""
        self.stop()
        self.armed = False

    # -- the maneuver ---------------------------------------------------------------------
    def start_refusal(self) -> str | None:
        if not self.armed:
            return "start refused: not armed"
        if self.running:
            return "start refused: the maneuver is already running"
        return None

    def start(self) -> None:
        self.mode = FlightMode.MANEUVER
        self.paused = False

    def pause_refusal(self) -> str | None:
        if not self.running:
            return "pause refused: the maneuver is not running"
        if self.paused:
            return "pause refused: already paused"
        return None

    def resume_refusal(self) -> str | None:
        if not self.running:
            return "continue refused: the maneuver is not running"
        if self.mode is FlightMode.LAND:
            return "continue refused: landing"
        if not self.paused:
            return "continue refused: not paused"
        return None

    def land_refusal(self) -> str | None:
        if not self.running:
            return "land refused: the maneuver is not running"
        if self.mode is FlightMode.LAND:
            return "land refused: already landing"
        return None

    def land(self) -> None:
        self.mode = FlightMode.LAND
        self.paused = True

    def stop(self) -> None:
        """The maneuver ends (the vehicle stays armed)."""
        self.mode = FlightMode.HOLD
        self.paused = False
        self.failsafe = False
