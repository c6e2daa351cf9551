"""The navigator: the commander's mode -> the reference the controller flies, and the mission's
progress. No I/O.

As in PX4, the navigator turns what the vehicle should do into a setpoint generator; here every
mode is a path r_d(rho) with a speed assignment v_s (fcu.reference.reference.PathReference):

    the maneuver   the stored waypoint mission (fcu.modules.navigator.mission), flown from
                   standstill with v_s ramped up over SPD_RAMP_T; without a mission, the
                   parameter path (PTH_/SPD_/YAW_, fcu.modules.navigator.param_path) as given
    pause/continue v_s ramps to zero (the vehicle holds its point on the path) and back, over
                   SPD_RAMP_T, along a C1 SpeedScale
    land           the path point held (v_s ramped to zero) and lowered at LND_SPEED (Descent),
                   touchdown at LND_ALT + LAND_TOUCH_M

Times are maneuver times [s] (t = 0 at the start); rho is the path variable.
"""

from __future__ import annotations

from collections.abc import Mapping

from fcu.reference.profiles import Descent, SpeedScale
from fcu.reference.reference import PathReference

from .mission import MissionPlan, build_plan
from .param_path import param_reference, path_flyability, path_verdict, yaw_from_params

LAND_TOUCH_M = 0.02  # a landing has touched down within this of LND_ALT [m]


class Navigator:
    """Builds the reference for the mode and tracks the mission's waypoints."""

    def __init__(self, values: Mapping[str, float]) -> None:
        self.values = dict(values)
        self.mission: MissionPlan | None = None  # stored: flown from the next start
        self.flying: MissionPlan | None = None  # the plan of the running maneuver
        self.scale: SpeedScale | None = None  # pause/continue and start ramps of v_s
        self.descent: Descent | None = None  # a landing in progress
        self.next_wp = 0  # index of the next waypoint not yet reached
        self.reached: list[int] = []  # mission seqs reached since the caller last looked
        self._verdict: tuple[tuple, str | None] | None = None  # (parameter values, problem)
        self.reference: PathReference = self._build()

    def _build(self) -> PathReference:
        plan = self.flying
        if plan is None:
            ref = param_reference(self.values)
        else:
            ref = PathReference(plan.path, plan.speed, yaw_from_params(self.values))
        if self.descent is not None:
            ref = ref.with_descent(self.descent)
        return ref.with_scale(self.scale) if self.scale is not None else ref

    def set_params(self, values: Mapping[str, float]) -> None:
        """Take a new full parameter set (already validated); applies from the next step."""
        self.values = dict(values)
        self.reference = self._build()

    def set_mission(self, plan: MissionPlan | None) -> None:
        """Fly ``plan`` (None: the parameter path) from the next start on; a running maneuver
        keeps its path."""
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
        vehicle of ``mass`` [kg] (the estimate in flight), or None."""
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
        """Begin the maneuver; returns rho at its start (0 on a mission's spline, MAN_RHO0 on the
        parameter path). A mission starts from standstill: v_s ramps up over SPD_RAMP_T; the
        parameter path flies its speed profile as given (the paper's starts at zero itself)."""
        self.flying = self.mission
        self.next_wp = 0
        self.reached = []
        self.scale = (SpeedScale(0.0, 0.0, 1.0, self.values["SPD_RAMP_T"])
                      if self.flying is not None else None)
        self.reference = self._build()
        return 0.0 if self.flying is not None else self.values["MAN_RHO0"]

    def _ramp_to(self, t: float, k_to: float) -> None:
        k_now = self.scale.eval(t)[0] if self.scale is not None else 1.0
        self.scale = SpeedScale(t, k_now, k_to, self.values["SPD_RAMP_T"])
        self.reference = self._build()

    def pause(self, t: float) -> None:
        """v_s to zero over SPD_RAMP_T from maneuver time t: the vehicle holds on the path."""
        self._ramp_to(t, 0.0)

    def resume(self, t: float) -> None:
        """v_s back to the assignment over SPD_RAMP_T from maneuver time t."""
        self._ramp_to(t, 1.0)

    def land(self, t: float, held: bool) -> None:
        """Hold the path point (unless ``held`` already) and lower it at LND_SPEED from t."""
        if not held:
            self._ramp_to(t, 0.0)
        self.descent = Descent(t, self.values["LND_SPEED"], self.values["SPD_RAMP_T"])
        self.reference = self._build()

    def stop(self) -> None:
        """The maneuver ended: no descent any more."""
        if self.descent is not None:
            self.descent = None
            self.reference = self._build()

    def touched_down(self, z: float) -> bool:
        """A landing has reached the ground: z [m, ENU up] at or below LND_ALT + LAND_TOUCH_M."""
        return self.descent is not None and z <= self.values["LND_ALT"] + LAND_TOUCH_M

    def track(self, rho: float) -> None:
        """Book the waypoints that rho has reached (within MIS_REACH of their knot)."""
        plan = self.flying
        if plan is None or self.next_wp >= len(plan.knots):
            return
        reach = self.values["MIS_REACH"]
        knots = plan.knots
        while self.next_wp < len(knots) and rho >= knots[self.next_wp] - reach:
            self.reached.append(plan.waypoint_seqs[self.next_wp])
            self.next_wp += 1
