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

Time: time_usec is the frame clock [us]; t = (time_usec - t0) / 1e6 where t0 is the step at
which the maneuver started (t = 0 in every output).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from fcu import params as ptable
from fcu.contracts import (
    ZERO_WRENCH,
    ActuatorOutputs,
    Measurement,
    Severity,
    VehicleStatus,
    Wrench,
)
from fcu.control import ControllerConfig, ControllerState, Evaluation
from fcu.modules.commander import Commander
from fcu.modules.control_allocator import ControlAllocator
from fcu.modules.controller import Controller
from fcu.modules.navigator import Navigator
from fcu.modules.navigator.mission import MissionPlan

Row = tuple[float, ...]
Notify = Callable[..., None]  # notify(text, severity=Severity.WARNING)
GCS_LOSS_ACTIONS = ("continue", "hold", "land")
#: Parameters the flying maneuver is built from: they cannot change while it runs.
LOCKED_IN_FLIGHT = ("PTH_", "SPD_", "MIS_", "MAN_RHO0", "MAN_KHAT0", "CA_", "THR_MDL_FAC")
#: Guards checked against the flight when they change while it runs (in_flight_problem).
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
        return self.navigator.descent is not None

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
        return self.commander.status(None if m is None else m.r[2], self.values["LND_ALT"])

    # -- parameters and commands ----------------------------------------------------------
    def set_params(self, values: Mapping[str, float]) -> None:
        """Take a new full parameter set (already validated); applies from the next step."""
        self.values = dict(values)
        self.navigator.set_params(self.values)
        self.controller.configure(self.values)
        self.allocator.configure(self.values)

    def param_locked(self, name: str) -> str | None:
        """Why parameter ``name`` cannot change now, or None."""
        if self.running and name.startswith(LOCKED_IN_FLIGHT):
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

    def set_mission(self, plan: MissionPlan | None) -> None:
        """Fly ``plan`` (None: the PTH_ path) from the next start on."""
        self.navigator.set_mission(plan)

    def path_verdict(self) -> str | None:
        """Why the PTH_ path cannot be flown, or None (cached per parameter set)."""
        return self.navigator.path_verdict()

    def arm(self) -> str | None:
        """Arm; returns a refusal reason or None."""
        return self.commander.arm(self.values)

    def disarm(self) -> None:
        """Disarm; ends a running maneuver."""
        self.stop()
        self.commander.disarm()

    def start(self) -> str | None:
        """Start the maneuver at the next step; returns a refusal reason or None. Without a
        mission the PTH_ path must pass Assumption 1 and the flyability check."""
        reason = self.commander.start_refusal()
        if reason:
            return reason
        problem = self.navigator.start_problem()
        if problem:
            return f"start refused: {problem}"
        self.commander.start()
        self._start_pending = True
        self.navigator.start()
        return None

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

    def land(self) -> str | None:
        """Land: hold the path point (v_s ramps to zero over SPD_RAMP_T, as a pause) and lower
        the reference from there at LND_SPEED [m/s]; on touchdown (z <= LND_ALT +
        LAND_TOUCH_M) the maneuver ends and the vehicle disarms."""
        reason = self.commander.land_refusal()
        if reason:
            return reason
        self.navigator.land(self.t, held=self.commander.paused)
        self.commander.land()
        return None

    def stop(self) -> None:
        """End the maneuver; outputs go to zero and the plant is held."""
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
        return (f"landing: descending at {v['LND_SPEED']:g} m/s to LND_ALT = "
                f"{v['LND_ALT']:g} m")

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

    # -- the step -------------------------------------------------------------------------
    def step(self, time_usec: int, m: Measurement) -> Wrench:
        """Run one step at frame time ``time_usec`` [us] (newer than the last); returns the
        wrench to hold until the next step."""
        if self.frozen:  # a state during the failsafe ends it
            self.failsafe_clear()
        last = self.last_usec
        self.last_usec = time_usec
        self.meas = m
        if not self.commander.running:
            return self.reply
        ctl = self.controller
        if self._start_pending or last is None:
            self._start_pending = False
            self._resync = False
            self.t0_usec = time_usec
            rho0 = 0.0 if self.navigator.flying is not None else self.values["MAN_RHO0"]
            ctl.reset(self.values["MAN_KHAT0"], rho0)
        elif self._resync:
            # after a failsafe: the maneuver clock skips the blackout (t continues from where it
            # froze) and the controller advances by one nominal period, not over the gap
            self._resync = False
            self.t0_usec += time_usec - last - self.expected_dt_us
            ctl.advance(self.expected_dt_us / 1e6)
        else:
            ctl.advance((time_usec - last) / 1e6)
        t = (time_usec - self.t0_usec) / 1e6
        ev = ctl.evaluate(self.navigator.reference, m, t)
        if ev is None:
            self.notify("non-finite controller output: maneuver stopped, outputs zeroed")
            self.stop()
            return self.reply
        self.reply = ev.wrench
        if self.navigator.touched_down(m.r[2]):
            self.commander.landed_at = t
            self.notify(f"landed at t = {t:.3f} s (z = {m.r[2]:.3f} m): disarmed")
            self.disarm()
            return self.reply
        st = ctl.st
        self.navigator.track(st.rho)
        if self.log_row is not None:
            r, rd, eta, tau = m.r, ev.r_d, m.eta, ev.tau
            self.log_row((t, r[0], r[1], r[2], rd[0], rd[1], rd[2], eta[0], eta[1], eta[2],
                          ev.phi_d, ev.theta_d, ev.psi_d, st.rho, ev.rho_dot, ev.v_s,
                          1.0 / st.k_hat, ev.u, tau[0], tau[1], tau[2]))
        return self.reply
