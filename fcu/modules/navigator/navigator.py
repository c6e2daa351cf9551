"""The navigator: the commander's mode -> the reference the controller flies, and the mission's
progress. No I/O.

As in PX4, the navigator turns what the vehicle should do into a setpoint generator; here every
mode is a path r_d(rho) with a speed assignment v_s (fcu.contracts.Reference):

    the maneuver   started from the ground or a test stand: the stored waypoint mission as one
                   spline (fcu.modules.navigator.mission), flown from standstill with v_s
                   ramped up over SPD_RAMP_T, or without a mission the parameter path
                   (PTH_/SPD_/YAW_, fcu.modules.navigator.param_path) as given: the paper's
                   run, unchanged
    the modes      legs (fcu.modules.navigator.modes -> fcu.reference.legs.LegReference): a
                   takeoff, a goto, a landing, a return, a mission's steps, offboard setpoints
    pause/continue v_s ramps to zero (the vehicle holds its point on the path) and back, over
                   SPD_RAMP_T, along a C1 SpeedScale

A new leg begins only where the reference is at rest: ``switch`` first ramps v_s to zero
(within MPC_ACC_HOR, at least STOP_MIN_T), then the leg starts from the reference's point with
the C2 join of fcu.reference.legs (never a jump in r_d, its velocity or acceleration). A leg
ends when rho is within MIS_REACH of its end and the vehicle within NAV_ACC_RAD of it; the next
one follows after a short stop; when none is left the navigator says so (``done``) and holds.
A landing leg ends at touchdown (``touched_down``).

Times are maneuver times [s] (t = 0 at the start of the flight); rho is the path variable.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from fcu.contracts import Reference, Vec3
from fcu.reference.legs import JOIN_T, LegReference, TimeJoin, YawTurn, ramp_time, yaw_turn
from fcu.reference.profiles import SpeedScale
from fcu.reference.reference import PathReference
from fcu.reference.spline import MissionSpeed, SplinePath

from .mission import MissionPlan, build_plan
from .modes import Leg, LegSpec, approach, build_leg
from .param_path import param_reference, path_flyability, path_verdict, yaw_from_params

LAND_TOUCH_M = 0.02  # a landing has touched down within this of LND_ALT [m]
STOP_MIN_T = 0.5  # [s] the shortest stop before a new leg


class Navigator:
    """Builds the reference for the mode, sequences the legs and tracks the mission."""

    def __init__(self, values: Mapping[str, float]) -> None:
        self.values = dict(values)
        self.mission: MissionPlan | None = None  # stored: flown from the next start
        self.flying: MissionPlan | None = None  # the plan of the running mission
        self.scale: SpeedScale | None = None  # pause/continue and start ramps of v_s
        self.leg: Leg | None = None  # the leg being flown (None: the maneuver's path)
        self.queue: list[LegSpec] = []  # the legs after it
        self.switch_at: float | None = None  # a stop in progress: the next leg begins then
        self.leg_t0 = 0.0  # maneuver time the leg began [s]
        self.done = False  # the legs ran out (the mode's task is complete)
        self.just_done = False  # ... since the caller last looked
        self.began: list[LegSpec] = []  # legs begun since the caller last looked
        self.progress: list[int] = []  # mission items the flight reports, in order
        self.next_wp = 0  # index into progress of the next item not yet reached
        self.reached: list[int] = []  # mission seqs reached since the caller last looked
        self._verdict: tuple[tuple, str | None] | None = None  # (parameter values, problem)
        self.reference: Reference = self._build()

    # -- the maneuver's path (the paper, a mission from a stand) -------------------------
    def _build(self) -> PathReference:
        plan = self.flying
        if plan is None or plan.path is None:
            ref = param_reference(self.values)
        else:
            ref = PathReference(plan.path, plan.speed, yaw_from_params(self.values))
        return ref.with_scale(self.scale) if self.scale is not None else ref

    def set_params(self, values: Mapping[str, float]) -> None:
        """Take a new full parameter set (already validated); applies from the next step (a
        leg keeps the path and speed it began with)."""
        self.values = dict(values)
        if self.leg is None:
            self.reference = self._build()

    def set_mission(self, plan: MissionPlan | None) -> None:
        """Store ``plan`` (None: the parameter path) for the next start; a flight keeps what it
        flies (the core switches a flying mission over)."""
        self.mission = plan

    def path_verdict(self) -> str | None:
        """Why the parameter path cannot be flown (param_path.path_verdict), or None. Cached per
        parameter set: the dense sampling costs milliseconds, which a start command in the
        real-time loop must not pay again for parameters it has seen."""
        key = tuple(sorted(self.values.items()))
        if self._verdict is None or self._verdict[0] != key:
            self._verdict = (key, path_verdict(self.values))
        return self._verdict[1]

    def flight_problem(self, values: Mapping[str, float], mass: float) -> str | None:
        """Why the path being flown would not be flyable with the guards of ``values`` and a
        vehicle of ``mass`` [kg] (the estimate in flight), or None (legs limit their own speed
        to their turns)."""
        if self.leg is not None:
            return None
        check = {**values, "MAN_KHAT0": 1.0 / mass}
        if self.flying is not None:
            plan = build_plan(list(self.flying.items), check)
            return plan if isinstance(plan, str) else None
        return path_flyability(check)

    def start_problem(self) -> str | None:
        """Why the next start cannot fly its path, or None. A mission was checked at upload;
        the parameter path must pass Assumption 1 and the flyability check."""
        return self.path_verdict() if self.mission is None else None

    def start(self) -> float:
        """Begin the maneuver from the ground or a stand; returns rho at its start (0 on a
        mission's spline, MAN_RHO0 on the parameter path). A mission starts from standstill:
        v_s ramps up over SPD_RAMP_T; the parameter path flies its speed profile as given (the
        paper's starts at zero itself)."""
        self.flying = self.mission
        self._clear_legs()
        self._track_plan(self.flying)
        self.scale = (SpeedScale(0.0, 0.0, 1.0, self.values["SPD_RAMP_T"])
                      if self.flying is not None else None)
        self.reference = self._build()
        return 0.0 if self.flying is not None else self.values["MAN_RHO0"]

    def _track_plan(self, plan: MissionPlan | None, specs: list[LegSpec] | None = None) -> None:
        self.next_wp = 0
        self.reached = []
        if plan is None:
            self.progress = []
        elif specs is None:
            self.progress = list(plan.waypoint_seqs)
        else:
            self.progress = [q for s in specs for q in s.seqs]

    # -- legs ---------------------------------------------------------------------------
    def _clear_legs(self) -> None:
        self.leg = None
        self.queue = []
        self.switch_at = None
        self.done = self.just_done = False

    def begin(self, specs: list[LegSpec], start: Vec3, psi: float, t: float,
              plan: MissionPlan | None = None) -> str | None:
        """Begin a flight on legs from ``start`` [m, ENU] with heading ``psi`` [rad] at time t
        (the controller starts at rho = 0); ``plan``: the mission they fly. Returns why not."""
        self._clear_legs()
        self.flying = plan
        self._track_plan(plan, specs)
        self.queue = list(specs)
        self.scale = SpeedScale(t, 0.0, 0.0, 0.0)  # at rest where the vehicle is
        up = (start[0], start[1], start[2] + 1e-3)
        self.reference = LegReference(SplinePath([start, up]), MissionSpeed(1e-3, 0.0),
                                      YawTurn(t, 0.0, psi), 0.0, None, self.scale, "rest")
        self._next_leg(0.0, t)
        return None

    def switch(self, specs: list[LegSpec], rho: float, t: float,
               plan: MissionPlan | None = None) -> None:
        """Fly ``specs`` next: stop where the reference is (v_s to zero), then begin them.
        ``plan``: the mission they fly (None: none)."""
        self.flying = plan
        self._track_plan(plan, specs)
        self.queue = list(specs)
        self.done = False
        if self.switch_at is None:
            self.switch_at = t + self._stop(rho, t)

    def _stopped(self, t: float) -> bool:
        sc = self.reference_scale()
        return sc is not None and sc.k_to == 0.0 and t >= sc.t0 + sc.T

    def reference_scale(self) -> SpeedScale | None:
        return getattr(self.reference, "scale", None)

    def _stop(self, rho: float, t: float) -> float:
        """Ramp v_s to zero from t; the time [s] it takes (0 if already stopped)."""
        if self._stopped(t):
            return 0.0
        s = self.reference.eval(rho, t)
        speed = math.sqrt(sum(c * c for c in s.r_d_rho)) * abs(s.v_s)
        T = ramp_time(speed, self.values["MPC_ACC_HOR"], STOP_MIN_T)
        self._ramp_to(t, 0.0, T)
        return T

    def _next_leg(self, rho: float, t: float) -> None:
        """Begin the next leg of the queue at rho, t (the reference is at rest): a path leg
        joins the reference where it is; a hold or wait only turns the heading."""
        self.switch_at = None
        while self.queue:
            p, d1, d2 = self.reference.geometry(rho, t)
            spec, *first = approach(self.queue.pop(0), p, self.values)
            self.queue[:0] = first
            leg = build_leg(spec, p, self.values)
            turn = yaw_turn(t, self.reference.yaw.eval(t), spec.yaw,
                            math.radians(self.values["MPC_YAWRAUTO_MAX"]))
            self.began.append(spec)
            if leg is None or leg.path is None:  # hold, wait, or already there
                self.reference = self.reference.with_yaw(turn)
                self.leg, self.leg_t0 = Leg(spec, None, None), t
                if spec.kind == "wait":
                    return
                self._reached_all(spec)
                continue
            ramp = ramp_time(leg.speed.speeds[0], self.values["MPC_ACC_HOR"],
                             self.values["SPD_RAMP_T"])
            # the speed ramps up once the geometry has joined (rho has hardly moved by then)
            self.scale = SpeedScale(t + JOIN_T, 0.0, 1.0, ramp)
            self.reference = LegReference(leg.path, leg.speed, turn, rho,
                                          TimeJoin(t, JOIN_T, p, d1, d2), self.scale,
                                          spec.label)
            self.leg, self.leg_t0 = leg, t
            return
        self.done = self.just_done = True

    def _reached_all(self, spec: LegSpec) -> None:
        for q in spec.seqs:
            self._reach(q)

    def _reach(self, seq: int) -> None:
        if self.next_wp < len(self.progress) and self.progress[self.next_wp] == seq:
            self.reached.append(seq)
            self.next_wp += 1

    def _leg_complete(self, rho: float, t: float, r: Vec3) -> bool:
        leg = self.leg
        if leg is None:
            return False
        kind = leg.spec.kind
        if kind == "wait":
            return t - self.leg_t0 >= leg.spec.seconds
        if leg.path is None:  # a hold: complete when it began
            return False
        if kind in ("land", "ray"):
            return False
        sigma = rho - self.reference.rho0  # type: ignore[attr-defined]
        return (sigma >= leg.path.length - self.values["MIS_REACH"]
                and math.dist(r, leg.path.waypoints[-1]) <= self.values["NAV_ACC_RAD"])

    def update(self, rho: float, t: float, r: Vec3) -> None:
        """Per step, before the reference is evaluated: begin the next leg once the stop is
        over, end a leg that reached its end (``done`` when none is left)."""
        if self.switch_at is not None:
            if t >= self.switch_at:
                self._next_leg(rho, t)
            return
        if self.done or not self._leg_complete(rho, t, r):
            return
        if self.leg is not None:  # its items (a spline's last point: here, not in track)
            self._reached_all(self.leg.spec)
        if self.queue and self.leg is not None and self.leg.path is None:  # after a wait
            self._next_leg(rho, t)
        elif self.queue:
            self.switch_at = t + self._stop(rho, t)
        else:
            self.done = self.just_done = True

    @property
    def landing(self) -> bool:
        """A landing leg is being flown (or is next, after the stop)."""
        if self.switch_at is not None and self.queue:
            return self.queue[0].kind == "land"
        return self.leg is not None and self.leg.spec.kind == "land"

    @property
    def holding(self) -> bool:
        """The legs hold the vehicle where it is: ran out, or a hold leg with nothing after."""
        if self.done:
            return True
        return (self.switch_at is None and not self.queue and self.leg is not None
                and self.leg.spec.kind == "hold")

    @property
    def on_legs(self) -> bool:
        """The flight flies legs (a mode), not the maneuver's path."""
        return self.leg is not None or self.switch_at is not None

    # -- pause, continue, stop ----------------------------------------------------------
    def _ramp_to(self, t: float, k_to: float, T: float | None = None) -> None:
        sc = self.reference_scale()
        k_now, rate = sc.eval(t) if sc is not None else (1.0, 0.0)
        self.scale = SpeedScale(t, k_now, k_to, self.values["SPD_RAMP_T"] if T is None else T,
                                rate)
        self.reference = self.reference.with_scale(self.scale)  # type: ignore[attr-defined]

    def pause(self, t: float) -> None:
        """v_s to zero over SPD_RAMP_T from maneuver time t: the vehicle holds on the path."""
        self._ramp_to(t, 0.0)

    def resume(self, t: float) -> None:
        """v_s back to the assignment over SPD_RAMP_T from maneuver time t."""
        self._ramp_to(t, 1.0)

    def stop(self) -> None:
        """The flight ended: no legs any more; the maneuver's path is what a start flies."""
        if self.on_legs:
            self._clear_legs()
            self.scale = None
            self.reference = self._build()
        self.done = False

    def touched_down(self, z: float) -> bool:
        """A landing has reached the ground: z [m, ENU up] at or below LND_ALT + LAND_TOUCH_M."""
        return (self.leg is not None and self.leg.spec.kind == "land"
                and z <= self.values["LND_ALT"] + LAND_TOUCH_M)

    def landed(self) -> None:
        """Touchdown: the landing's mission item is reached."""
        if self.leg is not None:
            self._reached_all(self.leg.spec)

    def track(self, rho: float) -> None:
        """Book the waypoints that rho has reached (within MIS_REACH of their knot); nothing
        while the reference stops for the next leg (rho is still the old path's)."""
        if self.switch_at is not None:
            return
        reach = self.values["MIS_REACH"]
        leg = self.leg
        if leg is not None:
            if leg.spec.kind != "spline" or not leg.knots:
                return
            sigma = rho - self.reference.rho0  # type: ignore[attr-defined]
            for q, k in zip(leg.spec.seqs, leg.knots):
                if sigma >= k - reach and q not in self.reached:
                    self._reach(q)
            return
        plan = self.flying
        if plan is None or not plan.knots:
            return
        knots = plan.knots
        while self.next_wp < len(knots) and rho >= knots[self.next_wp] - reach:
            self.reached.append(plan.waypoint_seqs[self.next_wp])
            self.next_wp += 1

    @property
    def mission_complete(self) -> bool:
        return bool(self.progress) and self.next_wp >= len(self.progress)

    @property
    def current_seq(self) -> int | None:
        """The mission item being flown to (None when all are reached)."""
        return self.progress[self.next_wp] if self.next_wp < len(self.progress) else None
