"""The firmware's core: commander, navigator and controller driven frame by frame. No I/O.

``FirmwareCore.step(time_usec, measurement)`` is what the firmware runs for every new state of
the plant (lockstep) or every tick (real time): it advances the controller from the previous
step to this one with the previous step's held signals, evaluates the laws at this instant for
the navigator's reference, logs one telemetry row, and returns the wrench to hold until the
next step. Which frames are new (not duplicates, late or a restarted plant) is the plant link's
business (fcu.modules.plant_link.FrameClock), before the core sees them. ``gcs simulate`` and
the ``fcu`` process both run this class, so the two share every line of the step.

Link faults (docs/faults.md): a lost plant link in real time puts the core in failsafe
(``failsafe_hold``): the controller's states and the maneuver clock are frozen (no step on a
stale state, so nothing winds up) and the output is the hover thrust of the estimated mass,
MAN_G / k_hat along body z, with zero torque; when states arrive again the first step
re-anchors the maneuver clock, so the maneuver continues where it was, as if the blackout had
not happened (``failsafe_clear``). A plant that restarted (``plant_reset``) stops the maneuver.

Flight modes (fcu.modules.commander, fcu.modules.navigator.modes): ``start`` (the maneuver or
the mission), ``takeoff``, ``hold``, ``goto``, ``land``, ``rtl``, ``offboard`` and
``set_mode``, each refused with a reason or flown as legs by the navigator; a flight that
begins on the ground starts the controller there (rho = 0, k_hat = MAN_KHAT0), a mode changed in
the air joins the new legs onto the reference where it stops. Touchdown stops the controller;
auto-disarm follows (COM_DISARM_LAND, COM_DISARM_PRFLT). Offboard setpoints older than
COM_OF_LOSS_T are lost: the vehicle holds.

Time: time_usec is the frame clock [us]; t = (time_usec - t0) / 1e6 where t0 is the step at
which the flight started (t = 0 in every output).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

from fcu import params as ptable
from fcu.contracts import (
    ZERO_WRENCH,
    ActuatorOutputs,
    FlightMode,
    Measurement,
    Severity,
    Vec3,
    VehicleStatus,
    Wrench,
)
from fcu.control import ControllerConfig, ControllerState, Evaluation
from fcu.modules.battery import Battery
from fcu.modules.commander import ON_GROUND_MARGIN_M, TAKEN_OFF_M, Commander
from fcu.modules.control_allocator import ControlAllocator
from fcu.modules.controller import Controller
from fcu.modules.navigator import LAND_TOUCH_M, Navigator
from fcu.modules.navigator import modes as nav_modes
from fcu.modules.navigator.mission import MissionPlan
from fcu.modules.navigator.modes import LegSpec

Row = tuple[float, ...]
Notify = Callable[..., None]  # notify(text, severity=Severity.WARNING)
GCS_LOSS_ACTIONS = ("continue", "hold", "land")
#: Parameters the flying maneuver is built from: they cannot change while it runs.
LOCKED_IN_FLIGHT = ("PTH_", "SPD_", "MIS_", "MAN_RHO0", "MAN_KHAT0")
#: ... and what the control allocation is built from, in any flight.
LOCKED_ALLOCATION = ("CA_", "THR_MDL_FAC")
#: Guards checked against the flight when they change while it runs (in_flight_problem).
SET_DOWN_S = 1.0  # [s] on the ground with the reference there: landed (without a landing)
FLIGHT_GUARDS = frozenset({"LIM_THR_MAX", "LIM_THR_MIN", "LIM_KHAT_MIN", "LIM_KHAT_MAX",
                           "LIM_TILT", "LIM_FZ_MIN", "MAN_G"})


class FirmwareCore:
    """The vehicle's modules, stepped by plant frames."""

    def __init__(self, values: Mapping[str, float] | None = None, rate_hz: float = 500.0,
                 log_row: Callable[[Row], None] | None = None,
                 notify: Notify | None = None) -> None:
        self.values = ptable.defaults()
        if values:
            self.values.update(values)
        self.commander = Commander()
        self.navigator = Navigator(self.values)
        self.controller = Controller(self.values)
        self.battery = Battery(self.values)
        self.home: Vec3 | None = None  # ENU [m]: the first position fix, or MAV_CMD_DO_SET_HOME
        self.allocator = ControlAllocator(self.values)
        self.expected_dt_us = int(round(1e6 / rate_hz))
        self.log_row = log_row
        self.notify: Notify = notify or (lambda text, severity=Severity.WARNING: None)
        self.t0_usec: int | None = None
        self.last_usec: int | None = None  # time of the last step [us]
        self.meas: Measurement | None = None
        self.reply: Wrench = ZERO_WRENCH
        self.failsafes = 0  # plant-link failsafes entered
        self.frozen = False  # plant-link failsafe: controller and maneuver clock frozen
        self._start_pending = False
        self._resync = False  # the next step re-anchors the maneuver clock after a failsafe
        # offboard: the last setpoint (position, velocity [ENU], yaw [rad ENU]; None: not
        # given), when it came [s firmware time], and the one being flown
        self.setpoint: tuple[Vec3 | None, Vec3 | None, float | None] | None = None
        self.setpoint_s = -math.inf
        self.flown_setpoint: tuple | None = None
        self._down_since: float | None = None  # on the ground in flight since [s firmware]
        self.navigator.path_verdict()  # checked now, at boot, not in the first start's tick

    # -- what the other modules read ------------------------------------------------------
    @property
    def armed(self) -> bool:
        return self.commander.armed

    @property
    def running(self) -> bool:
        return self.commander.running

    @property
    def paused(self) -> bool:
        return self.commander.paused

    @property
    def landing(self) -> bool:
        return self.running and self.navigator.landing

    @property
    def mode(self) -> FlightMode:
        return self.commander.mode

    @property
    def now_s(self) -> float:
        """The firmware clock at the last step [s] (0 before the first)."""
        return (self.last_usec or 0) / 1e6

    @property
    def cfg(self) -> ControllerConfig:
        return self.controller.cfg

    @property
    def st(self) -> ControllerState:
        return self.controller.st

    @property
    def ev(self) -> Evaluation | None:
        return self.controller.ev

    @property
    def mission(self) -> MissionPlan | None:
        return self.navigator.mission

    @property
    def flying_mission(self) -> MissionPlan | None:
        return self.navigator.flying

    @property
    def landed_at(self) -> float | None:
        return self.commander.landed_at

    @property
    def t(self) -> float:
        """Maneuver time of the last step [s] (0 before the start)."""
        if self.t0_usec is None or self.last_usec is None or not self.running:
            return 0.0
        return (self.last_usec - self.t0_usec) / 1e6

    def saturations(self) -> dict[str, int]:
        """Steps on which each guard of the law (fcu.modules.controller.SAT_NAMES) and each
        axis of the control allocation (fcu.modules.control_allocator.SAT_NAMES) saturated."""
        return {**self.controller.c.saturations, **self.allocator.c.saturations}

    def outputs(self, time_usec: int, wrench: Wrench, lockstep: bool,
                motors: bool) -> ActuatorOutputs:
        """The outputs for the plant of the frame ``time_usec`` [us]: the wrench and the flags,
        and with ``motors`` the normalized motor commands the control allocation gives for it
        (every motor stopped while disarmed)."""
        commands: tuple[float, ...] = ()
        if motors:
            a = self.allocator
            commands = a.commands(wrench) if self.armed else a.idle()
        return ActuatorOutputs(time_usec, wrench, self.armed, self.running, lockstep, commands)

    def status(self) -> VehicleStatus:
        m = self.meas
        return self.commander.status(None if m is None else m.r[2], self.values["LND_ALT"],
                                     self.landing)

    def locate(self, m: Measurement) -> None:
        """The plant's state before the first step, so that a start knows where the vehicle
        is (on the ground: a mission takes off first), as in SITL, where states arrive before
        the start command. ``gcs simulate`` calls it; step() keeps it up to date."""
        self.meas = m

    def on_ground(self) -> bool:
        """The vehicle is on the ground (within ON_GROUND_MARGIN_M of LND_ALT)."""
        m = self.meas
        return m is not None and m.r[2] <= self.values["LND_ALT"] + ON_GROUND_MARGIN_M

    # -- parameters and commands ----------------------------------------------------------
    def set_params(self, values: Mapping[str, float]) -> None:
        """Take a new full parameter set (already validated); applies from the next step."""
        self.values = dict(values)
        self.navigator.set_params(self.values)
        self.controller.configure(self.values)
        self.battery.configure(self.values)
        self.allocator.configure(self.values)

    def param_locked(self, name: str) -> str | None:
        """Why parameter ``name`` cannot change now, or None (a mode's legs keep what they
        were built with, so only the maneuver's path locks its parameters)."""
        if self.running and (name.startswith(LOCKED_ALLOCATION) or (
                not self.navigator.on_legs and name.startswith(LOCKED_IN_FLIGHT))):
            return f"{name} cannot change while the maneuver runs"
        return None

    def in_flight_problem(self, values: Mapping[str, float], changed: str | None) -> str | None:
        """Why the parameter set ``values`` (``changed`` just changed) would drop the flying
        vehicle, or None: with the current estimate m_hat = 1/k_hat, the thrust must still
        hold its weight (LIM_THR_MIN below, LIM_THR_MAX above g m_hat), k_hat must stay within
        its new bounds, and the path being flown must stay flyable (navigator)."""
        if not self.running or changed not in FLIGHT_GUARDS:
            return None
        k_hat = self.controller.st.k_hat
        m_hat = 1.0 / k_hat
        hover = values["MAN_G"] * m_hat
        at = f"at the estimated mass m_hat = {m_hat:.3g} kg, refused in flight"
        if values["LIM_THR_MAX"] < hover:
            return (f"{changed}: LIM_THR_MAX = {values['LIM_THR_MAX']:g} N is below the "
                    f"{hover:.3g} N that holds the vehicle's weight {at}")
        if values["LIM_THR_MIN"] > hover:
            return (f"{changed}: LIM_THR_MIN = {values['LIM_THR_MIN']:g} N is above the "
                    f"{hover:.3g} N that holds the vehicle's weight {at}")
        if not values["LIM_KHAT_MIN"] <= k_hat <= values["LIM_KHAT_MAX"]:
            return (f"{changed}: [LIM_KHAT_MIN, LIM_KHAT_MAX] = [{values['LIM_KHAT_MIN']:g}, "
                    f"{values['LIM_KHAT_MAX']:g}] leaves out the current k_hat = {k_hat:.3g} "
                    "1/kg, refused in flight")
        problem = self.navigator.flight_problem(values, m_hat)
        return f"{changed}: {problem} ({at})" if problem else None

    def set_mission(self, plan: MissionPlan | None) -> bool:
        """Store ``plan`` (None: the PTH_ path) for the next start. If a mission is flying, the
        vehicle stops where it is and flies the new plan from its first item; returns whether
        it did."""
        self.navigator.set_mission(plan)
        nav = self.navigator
        if plan is None or not self.running or self.mode is not FlightMode.MANEUVER \
                or nav.flying is None:
            return False
        nav.switch(self._mission_specs(plan, landed=False), self._rho(), self.t, plan)
        return True

    def path_verdict(self) -> str | None:
        """Why the PTH_ path cannot be flown, or None (cached per parameter set)."""
        return self.navigator.path_verdict()

    def arming_problem(self) -> str | None:
        """Why arming would be refused now, or None (SYS_STATUS's pre-arm check)."""
        errs = ptable.validate(self.values)
        return f"arming refused: {errs[0]}" if errs else None

    def arm(self) -> str | None:
        """Arm; returns a refusal reason or None."""
        return self.commander.arm(self.values, self.now_s)

    def set_home(self, r: Vec3) -> None:
        """Home is now ``r`` [m, ENU] (MAV_CMD_DO_SET_HOME)."""
        self.home = (float(r[0]), float(r[1]), float(r[2]))

    def disarm(self) -> None:
        """Disarm; ends a running flight."""
        self.stop()
        self.commander.disarm()

    # -- the flight modes -------------------------------------------------------------------
    def _rho(self) -> float:
        return self.controller.st.rho

    def _home(self) -> Vec3:
        if self.home is not None:
            return self.home
        m = self.meas
        return m.r if m is not None else (0.0, 0.0, self.values["LND_ALT"])

    def _here(self) -> Vec3:
        """Where the reference is (in flight) or the vehicle (on the ground) [m, ENU]."""
        if self.running:
            return self.navigator.reference.geometry(self._rho(), self.t)[0]
        m = self.meas
        return m.r if m is not None else self._home()

    def _mission_specs(self, plan: MissionPlan, landed: bool) -> list[LegSpec]:
        return nav_modes.mission_legs(plan, self._here(), self._home(), landed, self.values)

    def _fly(self, mode: FlightMode, specs: list[LegSpec], plan: MissionPlan | None = None
             ) -> str | None:
        """Fly ``specs`` in ``mode``: from the ground or a stand (the controller starts), or
        from where the reference is in flight (stop, then join). Returns a refusal or None."""
        c = self.commander
        if c.running:
            self.navigator.switch(specs, self._rho(), self.t, plan)
            c.mode = mode
            c.paused = False
            return None
        m = self.meas
        if m is None:
            return f"{mode.value} refused: no position from the plant yet"
        c.start(mode)
        self._start_pending = True
        self.navigator.begin(specs, m.r, m.eta[2], 0.0, plan)
        return None

    def start(self) -> str | None:
        """MAV_CMD_MISSION_START / AUTO.MISSION: fly the stored mission, or without one the PTH_
        path (which must pass Assumption 1 and the flyability check). From a stand or hover
        start (not on the ground) a mission of waypoints is the one spline from its first
        waypoint, as before the modes; on the ground a takeoff comes first; in the air the
        mission joins where the reference stops. Returns a refusal reason or None."""
        c = self.commander
        reason = c.start_refusal()
        if reason:
            return reason
        plan = self.navigator.mission
        if c.running:
            if plan is None:
                return ("start refused: the PTH_ path is flown from a start on the ground or "
                        "a stand, not from another mode (upload a mission to fly it from here)")
            return self._fly(FlightMode.MANEUVER, self._mission_specs(plan, False), plan)
        if plan is not None and (plan.path is None or self.on_ground()):
            return self._fly(FlightMode.MANEUVER,
                             self._mission_specs(plan, self.on_ground()), plan)
        problem = self.navigator.start_problem()
        if problem:
            return f"start refused: {problem}"
        c.start()
        self._start_pending = True
        self.navigator.start()
        return None

    def takeoff(self, z: float | None = None) -> str | None:
        """MAV_CMD_NAV_TAKEOFF: climb to ENU height ``z`` [m] (None: MIS_TAKEOFF_ALT above
        home) where the vehicle is, then hold. Returns a refusal reason or None."""
        reason = self.commander.mode_refusal(FlightMode.TAKEOFF, "takeoff")
        if reason:
            return reason
        m = self.meas
        if m is None:
            return "takeoff refused: no position from the plant yet"
        if z is None:
            z = self._home()[2] + self.values["MIS_TAKEOFF_ALT"]
        if not math.isfinite(z) or z <= m.r[2] + 0.1:
            return (f"takeoff refused: the takeoff altitude ({z:.2f} m) is not above the "
                    f"vehicle ({m.r[2]:.2f} m)")
        return self._fly(FlightMode.TAKEOFF, nav_modes.takeoff_legs(z, self.values))

    def hold(self) -> str | None:
        """AUTO.LOITER: stop where the reference is and hold (on the ground or disarmed:
        nothing flies, the mode is HOLD)."""
        c = self.commander
        if c.running:
            self.navigator.switch([LegSpec("hold", label="holding")], self._rho(), self.t)
        c.mode = FlightMode.HOLD
        c.paused = False
        return None

    def goto(self, target: Vec3, yaw: float | None = None, speed: float | None = None
             ) -> str | None:
        """MAV_CMD_DO_REPOSITION: fly straight to ``target`` [m, ENU] and hold there, turning
        to ``yaw`` [rad, ENU] (None: keep the heading), at ``speed`` [m/s] along the line
        (None: MPC_XY_CRUISE with the vertical limits). Returns a refusal reason or None."""
        c = self.commander
        if not c.armed:
            return "goto refused: not armed"
        if not c.running:
            return "goto refused: not flying (take off first)"
        if not all(math.isfinite(x) for x in target):
            return "goto refused: the target is not a position"
        if target[2] < self.values["LND_ALT"]:
            return (f"goto refused: the target ({target[2]:.2f} m) is below the ground "
                    f"(LND_ALT = {self.values['LND_ALT']:g} m)")
        return self._fly(FlightMode.HOLD, nav_modes.goto_legs(target, yaw, cruise=speed or 0.0))

    def land(self) -> str | None:
        """Land: stop where the reference is, then descend straight down (MPC_Z_VEL_MAX_DN
        high, MPC_LAND_SPEED low); at touchdown (z <= LND_ALT + LAND_TOUCH_M) the controller
        stops and the vehicle disarms COM_DISARM_LAND later."""
        reason = self.commander.land_refusal()
        if reason:
            return reason
        return self._fly(FlightMode.LAND, nav_modes.land_legs())

    def rtl(self) -> str | None:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH: climb to RTL_RETURN_ALT above home (if lower), fly
        home, descend to RTL_DESCEND_ALT, land."""
        reason = self.commander.mode_refusal(FlightMode.RTL, "return")
        if reason:
            return reason
        return self._fly(FlightMode.RTL,
                         nav_modes.rtl_legs(self._here(), self._home(), self.values))

    def offboard_setpoint(self, position: Vec3 | None, velocity: Vec3 | None,
                          yaw: float | None) -> None:
        """A SET_POSITION_TARGET_LOCAL_NED setpoint (ENU position [m] or velocity [m/s], yaw
        [rad ENU]; None where the message ignores it), at the current firmware time. Flown at
        once in OFFBOARD if it differs from the one being flown."""
        self.setpoint = (position, velocity, yaw)
        self.setpoint_s = self.now_s
        if self.running and self.mode is FlightMode.OFFBOARD and self.setpoint != \
                self.flown_setpoint:
            self.flown_setpoint = self.setpoint
            self.navigator.switch(nav_modes.offboard_legs(*self.setpoint), self._rho(), self.t)

    def offboard(self) -> str | None:
        """OFFBOARD: follow the setpoints; as in PX4 they must stream before the switch (one
        within COM_OF_LOSS_T). Returns a refusal reason or None."""
        reason = self.commander.mode_refusal(FlightMode.OFFBOARD, "offboard")
        if reason:
            return reason
        if self.setpoint is None or self.now_s - self.setpoint_s > self.values["COM_OF_LOSS_T"]:
            return ("offboard refused: no setpoint stream (SET_POSITION_TARGET_LOCAL_NED "
                    f"within COM_OF_LOSS_T = {self.values['COM_OF_LOSS_T']:g} s)")
        self.flown_setpoint = self.setpoint
        return self._fly(FlightMode.OFFBOARD, nav_modes.offboard_legs(*self.setpoint))

    def set_mode(self, mode: FlightMode) -> str | None:
        """MAV_CMD_DO_SET_MODE with a PX4 custom mode: the command of that mode."""
        if mode is FlightMode.HOLD:
            return self.hold()
        if mode is FlightMode.MANEUVER:
            return self.start()
        if mode is FlightMode.TAKEOFF:
            return self.takeoff()
        if mode is FlightMode.LAND:
            return self.land()
        if mode is FlightMode.RTL:
            return self.rtl()
        return self.offboard()

    def pause(self) -> str | None:
        """Bring v_s smoothly to zero over SPD_RAMP_T: the vehicle holds on the path."""
        reason = self.commander.pause_refusal()
        if reason:
            return reason
        self.navigator.pause(self.t)
        self.commander.paused = True
        return None

    def resume(self) -> str | None:
        """Bring v_s smoothly back over SPD_RAMP_T after a pause."""
        reason = self.commander.resume_refusal()
        if reason:
            return reason
        self.navigator.resume(self.t)
        self.commander.paused = False
        return None

    def stop(self) -> None:
        """End the flight; outputs go to zero and the plant is held."""
        self.commander.stop()
        self.navigator.stop()
        self._start_pending = False
        self.frozen = False
        self._resync = False
        self.reply = ZERO_WRENCH

    def plant_reset(self) -> None:
        """The plant restarted (its time went backwards): a running maneuver stops, and the
        next step starts a new clock."""
        if self.running:
            self.notify("plant reset detected (time went backwards): maneuver stopped")
            self.stop()
        self.last_usec = None

    def landing_text(self) -> str:
        v = self.values
        return (f"landing: descending at {v['MPC_LAND_SPEED']:g} m/s (MPC_LAND_SPEED) to "
                f"LND_ALT = {v['LND_ALT']:g} m")

    # -- the ground-station link failsafe ---------------------------------------------------
    def gcs_lost(self, action: str) -> None:
        """No ground station for the timeout: ``action`` (GCS_LOSS_ACTIONS) decides what a
        running maneuver does: continue, hold (pause on the path until MAV_CMD_DO_PAUSE_CONTINUE)
        or land."""
        c = self.commander
        if c.gcs_lost:
            return
        c.gcs_lost = True
        if not self.running:
            self.notify("ground station link lost (no maneuver running)")
            return
        at = f"t = {self.t:.3f} s"
        if action == "continue":
            self.notify(f"ground station link lost: continuing the maneuver ({at})")
        elif action == "land":
            if not self.landing and self.land() is None:
                self.notify(f"ground station link lost: {self.landing_text()} ({at})",
                            Severity.CRITICAL)
        elif c.mode is not FlightMode.MANEUVER:
            self.hold()
        else:
            if not self.paused:
                self.pause()
                c.gcs_held = True
            self.notify(f"ground station link lost: holding on the path ({at})",
                        Severity.CRITICAL)

    def gcs_back(self) -> None:
        """A ground station talks again: say what the vehicle is doing (a hold stays)."""
        c = self.commander
        if not c.gcs_lost:
            return
        c.gcs_lost = False
        held, c.gcs_held = c.gcs_held, False
        self.notify("ground station link back" + (
            ": still landing" if self.landing else
            ": still holding, MAV_CMD_DO_PAUSE_CONTINUE continues" if held and self.paused
            else ""), Severity.NOTICE)

    # -- the plant-link failsafe ----------------------------------------------------------
    def hover_thrust(self) -> float:
        """MAN_G / k_hat: the thrust that holds the estimated mass, within the thrust limits."""
        return self.controller.hover_thrust()

    def failsafe_hold(self) -> Wrench:
        """The plant link is lost: freeze the controller and the maneuver clock and hold the
        hover thrust with zero torque (zero outputs if no maneuver runs); returns the output."""
        if self.running and not self.frozen:
            self.failsafes += 1
            self.frozen = True
            self.commander.failsafe = True
            self.reply = Wrench(self.hover_thrust(), (0.0, 0.0, 0.0))
        return self.reply

    def failsafe_clear(self) -> None:
        """States arrive again: the next step continues the maneuver where it was frozen."""
        self.commander.failsafe = False
        if self.frozen:
            self.frozen = False
            self._resync = True

    # -- the modes, per step ------------------------------------------------------------
    def _modes_step(self, t: float, m: Measurement) -> None:
        """Legs: begin and end them, say so, change the mode where a leg says, take-off
        detection, the offboard setpoint timeout."""
        c, nav, v = self.commander, self.navigator, self.values
        nav.update(self._rho(), t, m.r)
        for spec in nav.began:
            if spec.mode is not None:
                c.mode = spec.mode
            if spec.label:
                self.notify(spec.label, Severity.INFO)
        nav.began.clear()
        if nav.just_done:
            nav.just_done = False
            if c.mode is FlightMode.TAKEOFF:
                c.mode = FlightMode.HOLD
                self.notify(f"takeoff complete at {m.r[2]:.2f} m: holding", Severity.INFO)
            elif c.mode is FlightMode.HOLD:
                self.notify("holding", Severity.INFO)
        if not c.took_off and m.r[2] > v["LND_ALT"] + TAKEN_OFF_M:
            c.took_off = True
        if c.mode is FlightMode.OFFBOARD and self.now_s - self.setpoint_s > v["COM_OF_LOSS_T"]:
            self.flown_setpoint = None
            self.hold()
            self.notify(f"offboard setpoints lost (none for COM_OF_LOSS_T = "
                        f"{v['COM_OF_LOSS_T']:g} s): holding", Severity.CRITICAL)

    def _set_down(self, ev: Evaluation, m: Measurement) -> bool:
        """A flight put the vehicle down without a landing (a setpoint or goto at the ground's
        height), as PX4's land detector sees it: after a takeoff, within ON_GROUND_MARGIN_M of
        the ground with its reference on it, nearly at rest, for SET_DOWN_S."""
        g = self.values["LND_ALT"]
        down = (self.commander.took_off and m.r[2] <= g + ON_GROUND_MARGIN_M
                and ev.r_d[2] <= g + LAND_TOUCH_M and abs(m.v[2]) < 0.2
                and math.hypot(m.v[0], m.v[1]) < 0.5)
        if not down:
            self._down_since = None
            return False
        if self._down_since is None:
            self._down_since = self.now_s
        return self.now_s - self._down_since >= SET_DOWN_S

    def _touchdown(self, t: float, m: Measurement) -> None:
        """A landing reached the ground: motors off, the mission item reached, disarm now or
        COM_DISARM_LAND later."""
        self.commander.touched_down(self.now_s, t)
        self.navigator.landed()
        self.navigator.stop()
        self.reply = ZERO_WRENCH
        delay = self.values["COM_DISARM_LAND"]
        at = f"landed at t = {t:.3f} s (z = {m.r[2]:.3f} m)"
        if delay == 0.0:
            self.notify(f"{at}: disarmed")
            self.disarm()
        elif delay < 0.0:
            self.notify(f"{at}: staying armed (COM_DISARM_LAND = {delay:g})")
        else:
            self.notify(f"{at}: disarming in {delay:g} s (COM_DISARM_LAND)")

    # -- the step -------------------------------------------------------------------------
    def step(self, time_usec: int, m: Measurement) -> Wrench:
        """Run one step at frame time ``time_usec`` [us] (newer than the last); returns the
        wrench to hold until the next step."""
        if self.frozen:  # a state during the failsafe ends it
            self.failsafe_clear()
        last = self.last_usec
        self.last_usec = time_usec
        self.meas = m
        if last is not None and 0 < time_usec - last <= 1_000_000:  # the output held since
            self.battery.step((time_usec - last) / 1e6, self.reply.u, self.commander.armed)
        if self.home is None:  # the first fix is home, as PX4 sets it
            self.home = m.r
        c = self.commander
        if not c.running:
            self._idle()
            return self.reply
        t = self._advance(time_usec, last)
        nav = self.navigator
        if nav.on_legs:
            self._modes_step(t, m)
            if not c.running:
                return self.reply
        ctl = self.controller
        ev = ctl.evaluate(nav.reference, m, t)
        if ev is None:
            self.notify("non-finite controller output: maneuver stopped, outputs zeroed")
            self.stop()
            return self.reply
        self.reply = ev.wrench
        if nav.touched_down(m.r[2]) or self._set_down(ev, m):
            self._touchdown(t, m)
            return self.reply
        st = ctl.st
        nav.track(st.rho)
        if self.log_row is not None:
            r, rd, eta, tau = m.r, ev.r_d, m.eta, ev.tau
            self.log_row((t, r[0], r[1], r[2], rd[0], rd[1], rd[2], eta[0], eta[1], eta[2],
                          ev.phi_d, ev.theta_d, ev.psi_d, st.rho, ev.rho_dot, ev.v_s,
                          1.0 / st.k_hat, ev.u, tau[0], tau[1], tau[2]))
        return self.reply

    def _idle(self) -> None:
        """Not flying: the auto-disarm timers (COM_DISARM_LAND, COM_DISARM_PRFLT)."""
        reason = self.commander.auto_disarm_due(self.now_s, self.on_ground(), self.values)
        if reason:
            self.notify(reason, Severity.INFO)
            self.disarm()

    def _advance(self, time_usec: int, last: int | None) -> float:
        """Move the controller on to ``time_usec`` (or start it, at a flight's first step);
        the maneuver time [s]."""
        ctl = self.controller
        nav = self.navigator
        if self._start_pending or last is None:
            self._start_pending = False
            self._resync = False
            self.t0_usec = time_usec
            rho0 = 0.0 if nav.flying is not None or nav.on_legs else self.values["MAN_RHO0"]
            ctl.reset(self.values["MAN_KHAT0"], rho0)
        elif self._resync:
            # after a failsafe: the maneuver clock skips the blackout (t continues from where it
            # froze) and the controller advances by one nominal period, not over the gap
            self._resync = False
            self.t0_usec += time_usec - last - self.expected_dt_us
            ctl.advance(self.expected_dt_us / 1e6)
        else:
            ctl.advance((time_usec - last) / 1e6)
        return (time_usec - self.t0_usec) / 1e6
