"""The firmware's core: arming, the maneuver, one control step per plant frame. No I/O.

``FirmwareCore.on_state(time_usec, measurement)`` is what the firmware runs for every state the
plant sends (lockstep) or every tick (real-time): it detects duplicate frames, a reset (time
going backwards) and missed frames, as ArduPilot's JSON backend does; advances the controller
from the previous frame to this one with the previous step's held signals; evaluates the laws
at this frame; logs one telemetry row; and returns the actuator command. ``gcs simulate`` and the
``fcu`` process both run this class, so the two share every line of the step.

Link faults (docs/faults.md): a frame older than the last by at most LATE_WINDOW_US is a late
(reordered) datagram, counted and answered like a duplicate, not a reset. A lost plant link in
real time puts the core in failsafe (``failsafe_hold``): the controller's states and the
maneuver clock are frozen (no step on a stale state, so nothing winds up) and the output is the
hover thrust of the estimated mass, MAN_G / k_hat along body z, with zero torque; when states
arrive again the first step re-anchors the maneuver clock, so the maneuver continues where it
was, as if the blackout had not happened (``failsafe_clear``).

Time: time_usec is the plant's clock [us]; t = (time_usec - t0) / 1e6 where t0 is the frame at
which the maneuver started (t = 0 in every output).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from fcu import params as ptable
from fcu.control import (
    ControllerConfig,
    ControllerState,
    Evaluation,
    Measurement,
    advance,
    evaluate,
    initial_state,
)
from fcu.control.outer_loop import SAT_ASIN, SAT_FZ, SAT_KHAT, SAT_THETA, SAT_THRUST, SAT_TILT
from fcu.reference.profiles import Descent, SpeedScale

ZERO_TAU = (0.0, 0.0, 0.0)
LATE_WINDOW_US = 100_000  # a frame at most this much older than the last is late, not a reset
SAT_NAMES = {SAT_FZ: "fz", SAT_TILT: "tilt", SAT_THRUST: "thrust", SAT_KHAT: "k_hat",
             SAT_THETA: "theta", SAT_ASIN: "asin"}


@dataclass
class FrameCounters:
    """What the frame clock saw: steps run, duplicates, resets, missed frames."""

    frames: int = 0
    steps: int = 0
    duplicates: int = 0
    resets: int = 0
    missed: int = 0
    nonfinite: int = 0
    late: int = 0  # frames older than the last (reordered datagrams): answered, no step
    failsafes: int = 0  # plant-link failsafes entered
    saturations: dict[str, int] = field(default_factory=lambda: {n: 0 for n in SAT_NAMES.values()})


LAND_TOUCH_M = 0.02  # a landing has touched down within this of LND_ALT [m]


class FirmwareCore:
    """Arm/start state machine and the control step, driven by plant frames."""

    def __init__(self, values: dict[str, float] | None = None, rate_hz: float = 500.0,
                 log_row: Callable[[tuple[float, ...]], None] | None = None,
                 notify: Callable[[str], None] | None = None) -> None:
        self.values = ptable.defaults()
        if values:
            self.values.update(values)
        self.scale: SpeedScale | None = None  # pause/continue ramps of v_s
        self.paused = False
        self.mission = None  # a MissionPlan, flown instead of the PTH_ path if set
        self.flying_mission = None  # the plan of the running maneuver
        self.descent: Descent | None = None  # a landing in progress
        self.landed_at: float | None = None  # maneuver time [s] of the last touchdown
        self.next_wp = 0  # index of the next waypoint not yet reached
        self.reached: list[int] = []  # mission seqs reached since the caller last looked
        self.cfg: ControllerConfig = self._build_config()
        self.expected_dt_us = int(round(1e6 / rate_hz))
        self.log_row = log_row
        self.notify = notify or (lambda text: None)
        self.armed = False
        self.running = False
        self._start_pending = False
        self.t0_usec: int | None = None
        self.last_usec: int | None = None
        self.st: ControllerState = initial_state(self.values["MAN_KHAT0"], self.values["MAN_RHO0"])
        self.ev: Evaluation | None = None
        self.meas: Measurement | None = None
        self.reply: tuple[float, tuple[float, float, float]] = (0.0, ZERO_TAU)
        self.c = FrameCounters()
        self.frozen = False  # plant-link failsafe: controller and maneuver clock frozen
        self._resync = False  # the next frame re-anchors the maneuver clock after a failsafe
        self._verdict: tuple[tuple, str | None] | None = None  # (parameter values, problem)
        self.path_verdict()  # checked now, at boot, not in the first start command's tick

    # -- parameters and commands ----------------------------------------------------------
    def _build_config(self) -> ControllerConfig:
        cfg = ptable.controller_config(self.values)
        plan = self.flying_mission
        if plan is not None:
            cfg = replace(cfg, path=plan.path, speed=plan.speed)
        if self.descent is not None:
            cfg = replace(cfg, descent=self.descent)
        return replace(cfg, scale=self.scale) if self.scale is not None else cfg

    def path_verdict(self) -> str | None:
        """Why the PTH_ path cannot be flown (fcu.params.path_problem, then path_flyability),
        or None. Cached per parameter set: the dense sampling costs milliseconds, which a
        start command in the real-time loop must not pay again for parameters it has seen."""
        key = tuple(sorted(self.values.items()))
        if self._verdict is None or self._verdict[0] != key:
            problem = ptable.path_problem(self.values) or ptable.path_flyability(self.values)
            self._verdict = (key, problem)
        return self._verdict[1]

    def set_mission(self, plan) -> None:
        """Fly ``plan`` (a fcu.modules.navigator.mission.MissionPlan, or None for the PTH_ path)
        from the next
        start on; a running maneuver keeps its path."""
        self.mission = plan

    def set_params(self, values: dict[str, float]) -> None:
        """Take a new full parameter set (already validated); applies from the next step."""
        self.values = dict(values)
        self.cfg = self._build_config()

    def _ramp_to(self, k_to: float) -> None:
        t = self.t
        k_now = self.scale.eval(t)[0] if self.scale is not None else 1.0
        self.scale = SpeedScale(t, k_now, k_to, self.values["SPD_RAMP_T"])
        self.cfg = self._build_config()

    def pause(self) -> str | None:
        """Bring v_s smoothly to zero over SPD_RAMP_T: the vehicle holds on the path."""
        if not self.running:
            return "pause refused: the maneuver is not running"
        if self.paused:
            return "pause refused: already paused"
        self._ramp_to(0.0)
        self.paused = True
        return None

    def land(self) -> str | None:
        """Land: hold the path point (v_s ramps to zero over SPD_RAMP_T, as a pause) and lower
        the reference from there at LND_SPEED [m/s] (fcu.reference.profiles.Descent); on
        touchdown (z <= LND_ALT + LAND_TOUCH_M) the maneuver ends and the vehicle disarms."""
        if not self.running:
            return "land refused: the maneuver is not running"
        if self.descent is not None:
            return "land refused: already landing"
        if not self.paused:
            self._ramp_to(0.0)
            self.paused = True
        self.descent = Descent(self.t, self.values["LND_SPEED"], self.values["SPD_RAMP_T"])
        self.cfg = self._build_config()
        return None

    def resume(self) -> str | None:
        """Bring v_s smoothly back over SPD_RAMP_T after a pause."""
        if not self.running:
            return "continue refused: the maneuver is not running"
        if self.descent is not None:
            return "continue refused: landing"
        if not self.paused:
            return "continue refused: not paused"
        self._ramp_to(1.0)
        self.paused = False
        return None

    def arm(self) -> str | None:
        """Arm; returns a refusal reason or None."""
        errs = ptable.validate(self.values)
        if errs:
            return f"arming refused: {errs[0]}"
        self.armed = True
        return None

    def disarm(self) -> None:
        """Disarm; ends a running maneuver."""
        self.stop()
        self.armed = False

    def start(self) -> str | None:
        """Start the maneuver at the next frame; returns a refusal reason or None. Without a
        mission the PTH_ path must pass fcu.params.path_problem (Assumption 1) and
        path_flyability (tilt, thrust and f_z demand within LIM_TILT, LIM_THR_MAX, LIM_FZ_MIN)."""
        if not self.armed:
            return "start refused: not armed"
        if self.running:
            return "start refused: the maneuver is already running"
        if self.mission is None:  # the PTH_ path: Assumption 1, then tilt and thrust demand
            problem = self.path_verdict()
            if problem:
                return f"start refused: {problem}"
        self.running = True
        self._start_pending = True
        self.paused = False
        self.flying_mission = self.mission
        self.next_wp = 0
        self.reached = []
        # a mission starts from standstill: v_s ramps up over SPD_RAMP_T; the PTH_ path flies
        # its speed profile as given (the paper's starts at zero by itself)
        self.scale = (SpeedScale(0.0, 0.0, 1.0, self.values["SPD_RAMP_T"])
                      if self.mission is not None else None)
        self.cfg = self._build_config()
        return None

    def stop(self) -> None:
        """End the maneuver; outputs go to zero and the plant is held."""
        self.running = False
        if self.descent is not None:
            self.descent = None
            self.cfg = self._build_config()
        self._start_pending = False
        self.paused = False
        self.frozen = False
        self._resync = False
        self.reply = (0.0, ZERO_TAU)

    def hover_thrust(self) -> float:
        """MAN_G / k_hat: the thrust that holds the estimated mass, within the thrust limits."""
        lim = self.cfg.limits
        u = self.cfg.g / self.st.k_hat
        return min(max(u, lim.thrust_min), lim.thrust_max) if math.isfinite(u) else 0.0

    def failsafe_hold(self) -> tuple[float, tuple[float, float, float]]:
        """The plant link is lost: freeze the controller and the maneuver clock and hold the
        hover thrust with zero torque (zero outputs if no maneuver runs); returns the output."""
        if self.running and not self.frozen:
            self.c.failsafes += 1
            self.frozen = True
            self.reply = (self.hover_thrust(), ZERO_TAU)
        return self.reply

    def failsafe_clear(self) -> None:
        """States arrive again: the next frame continues the maneuver where it was frozen."""
        if self.frozen:
            self.frozen = False
            self._resync = True

    @property
    def t(self) -> float:
        """Maneuver time of the last frame [s] (0 before the start)."""
        if self.t0_usec is None or self.last_usec is None or not self.running:
            return 0.0
        return (self.last_usec - self.t0_usec) / 1e6

    # -- the step -------------------------------------------------------------------------
    def on_state(self, time_usec: int, m: Measurement) -> tuple[float, tuple[float, float, float]]:
        """Run one frame; returns (u [N], tau FLU [N m]) to hold until the next frame."""
        c = self.c
        c.frames += 1
        last = self.last_usec
        if last is not None:
            if time_usec == last:
                c.duplicates += 1
                return self.reply
            if time_usec < last and last - time_usec <= LATE_WINDOW_US:
                c.late += 1  # a reordered datagram: the newer state is already in use
                return self.reply
            if time_usec < last:
                c.resets += 1
                if self.running:
                    self.notify("plant reset detected (time went backwards): maneuver stopped")
                    self.stop()
                last = None
            elif self._resync or self.frozen:
                pass  # the blackout is not a missed-frame gap: it is skipped below
            elif time_usec - last > self.expected_dt_us * 3 // 2:
                c.missed += (time_usec - last) // self.expected_dt_us - 1
        if self.frozen:  # a state during the failsafe ends it
            self.failsafe_clear()
        self.last_usec = time_usec
        self.meas = m
        if not self.running:
            return self.reply
        cfg = self.cfg
        if self._start_pending or last is None:
            self._start_pending = False
            self._resync = False
            self.t0_usec = time_usec
            rho0 = 0.0 if self.flying_mission is not None else self.values["MAN_RHO0"]
            self.st = initial_state(self.values["MAN_KHAT0"], rho0)
        elif self._resync:
            # after a failsafe: the maneuver clock skips the blackout (t continues from where it
            # froze) and the controller advances by one nominal period, not over the gap
            self._resync = False
            self.t0_usec += time_usec - last - self.expected_dt_us
            self.st = advance(cfg, self.st, self.ev, self.expected_dt_us / 1e6)
        else:
            self.st = advance(cfg, self.st, self.ev, (time_usec - last) / 1e6)
        st = self.st
        t = (time_usec - self.t0_usec) / 1e6
        ev = evaluate(cfg, st, m, t)
        self.ev = ev
        c.steps += 1
        if ev.sat:
            for bit, name in SAT_NAMES.items():
                if ev.sat & bit:
                    c.saturations[name] += 1
        u, tau = ev.u, ev.tau
        if not (math.isfinite(u) and math.isfinite(tau[0]) and math.isfinite(tau[1])
                and math.isfinite(tau[2])):
            c.nonfinite += 1
            self.notify("non-finite controller output: maneuver stopped, outputs zeroed")
            self.stop()
            return self.reply
        self.reply = (u, tau)
        if self.descent is not None and m.r[2] <= self.values["LND_ALT"] + LAND_TOUCH_M:
            self.landed_at = t
            self.notify(f"landed at t = {t:.3f} s (z = {m.r[2]:.3f} m): disarmed")
            self.disarm()
            return self.reply
        plan = self.flying_mission
        if plan is not None and self.next_wp < len(plan.knots):
            reach = self.values["MIS_REACH"]
            while self.next_wp < len(plan.knots) and st.rho >= plan.knots[self.next_wp] - reach:
                self.reached.append(plan.waypoint_seqs[self.next_wp])
                self.next_wp += 1
        if self.log_row is not None:
            r, rd, eta = m.r, ev.r_d, m.eta
            self.log_row((t, r[0], r[1], r[2], rd[0], rd[1], rd[2], eta[0], eta[1], eta[2],
                          ev.phi_d, ev.theta_d, ev.psi_d, st.rho, ev.rho_dot, ev.v_s,
                          1.0 / st.k_hat, u, tau[0], tau[1], tau[2]))
        return self.reply
