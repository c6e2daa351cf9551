"""Legs: what the flight modes fly, as the paper's controller flies everything: a path r_d(rho)
with a speed assignment v_s (fcu.contracts.Reference). No I/O.

A leg is a path G(sigma) starting where the reference is, sigma = rho - rho0 [m, about arc
length]: a straight line or a natural cubic spline through targets (fcu.reference.spline), with
the mission speed assignment v_s = s(sigma) e(sigma) / |G^sigma| (``MissionSpeed``: cruise,
speed changes, the end ramp that brings rho to rest at the end), a ramp-up k(t) from rest
(``SpeedScale``) and a yaw reference that turns to the leg's heading (``YawTurn``).

The join (``TimeJoin``). A leg starts when the reference is at rest (v_s = 0: every mode change
first ramps v_s to zero, see fcu.modules.navigator), but rho still moves by the filter-gradient
term (rho' = v_s - w_s, (3.5)), so a new path that left with another tangent would make the
velocity of r_d jump. For JOIN_T seconds after the start the geometry is blended in time from
the old reference's second-order expansion at rho0 (value, r_d^rho, r_d^rho rho) to the new
path with a C3 step S(t): r_d = o + S (G - o), and likewise r_d^rho and r_d^rho rho. At the
start S = S' = S'' = S''' = 0, so r_d(t) keeps its position, velocity, acceleration and jerk;
at the end the old expansion is gone. The speed is G's alone (it divides by |G^sigma|, never
by the blended tangent, which may pass through zero when the new leg turns back), and ramps up
from zero only once the blend is over (the navigator starts the ramp at t0 + T), so v_s,
v_s^rho and v_s^t are continuous too and rho has hardly moved during the blend: G - o stays
near zero, the blend's own time rate (not fed forward) with it. r_d(t) is then C2 with bounded
jerk across every switch (tests/unit/test_legs.py).

World frame ENU, metres, seconds, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from fcu.contracts import ReferenceSample, Vec3
from fcu.reference.profiles import SpeedScale
from fcu.reference.reference import YawLike
from fcu.reference.spline import MissionSpeed, SplinePath
from fcu.xp import SCALAR, Namespace

JOIN_T = 0.5  # [s] the blend from the old reference's geometry onto a new leg's path
RAY_LENGTH = 100_000.0  # [m] a velocity setpoint's straight path (flown until replaced)


def step7(x: float) -> tuple[float, float, float]:
    """The C3 step S(x) = 35x^4 - 84x^5 + 70x^6 - 20x^7 on [0, 1] (0 below, 1 above) with S'
    and S''; S', S'' and S''' vanish at both ends."""
    if x <= 0.0:
        return 0.0, 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0, 0.0
    x2 = x * x
    x3 = x2 * x
    s = x3 * x * (35.0 + x * (-84.0 + x * (70.0 - 20.0 * x)))
    s1 = x3 * (140.0 + x * (-420.0 + x * (420.0 - 140.0 * x)))
    s2 = x2 * (420.0 + x * (-1680.0 + x * (2100.0 - 840.0 * x)))
    return s, s1, s2


@dataclass(frozen=True, slots=True)
class TimeJoin:
    """The old reference's geometry at rho0 (r_d, r_d^rho, r_d^rho rho, ENU) and the time
    window [t0, t0 + T] [s] over which a new leg's path takes over from it."""

    t0: float
    T: float
    p: Vec3
    d1: Vec3
    d2: Vec3


@dataclass(frozen=True, slots=True)
class YawTurn:
    """psi_d(t) [rad]: from (psi0, psi0', psi0'') at t0 to psi1 at rest at t0 + T, along the
    quintic with those end conditions (C2 in time); constant psi1 afterwards, and the start
    state's quadratic before t0 (never used by a leg, which starts at t0)."""

    t0: float
    T: float
    psi0: float
    rate0: float = 0.0
    acc0: float = 0.0
    psi1: float | None = None

    def eval(self, t: float, xp: Namespace = SCALAR) -> tuple[float, float, float]:
        """(psi_d, psi_d', psi_d'') at time t [s] (floats only: a leg flies alone)."""
        target = self.psi0 if self.psi1 is None else self.psi1
        tau = t - self.t0
        if self.T <= 0.0 or tau >= self.T:
            if self.T <= 0.0 and self.psi1 is None:
                return self.psi0, 0.0, 0.0
            return target, 0.0, 0.0
        if tau <= 0.0:
            return self.psi0, self.rate0, self.acc0
        # quintic q(x), x = tau / T: q(0) = psi0, q'(0) = rate0 T, q''(0) = acc0 T^2,
        # q(1) = target, q'(1) = q''(1) = 0
        T = self.T
        a0, a1, a2 = self.psi0, self.rate0 * T, 0.5 * self.acc0 * T * T
        d = target - a0
        a3 = 10.0 * d - 6.0 * a1 - 3.0 * a2
        a4 = -15.0 * d + 8.0 * a1 + 3.0 * a2
        a5 = 6.0 * d - 3.0 * a1 - a2
        x = tau / T
        q = a0 + x * (a1 + x * (a2 + x * (a3 + x * (a4 + x * a5))))
        q1 = a1 + x * (2.0 * a2 + x * (3.0 * a3 + x * (4.0 * a4 + x * 5.0 * a5)))
        q2 = 2.0 * a2 + x * (6.0 * a3 + x * (12.0 * a4 + x * 20.0 * a5))
        return q, q1 / T, q2 / (T * T)


def wrap_near(angle: float, ref: float) -> float:
    """``angle`` [rad] plus the multiple of 2 pi that brings it within pi of ``ref``."""
    return ref + math.remainder(angle - ref, 2.0 * math.pi)


def yaw_turn(t0: float, start: tuple[float, float, float], target: float | None,
             rate_max: float) -> YawTurn:
    """A YawTurn from the yaw state ``start`` (psi, psi', psi'') at t0 to heading ``target``
    [rad] (None: come to rest where the turn leads, i.e. hold the heading), the short way
    round, taking |angle| / rate_max [s] (at least 1 s)."""
    psi0, r0, a0 = start
    if target is None:
        target = psi0
    goal = wrap_near(target, psi0)
    T = max(1.0, 1.875 * abs(goal - psi0) / max(rate_max, 1e-6))  # quintic peak rate 1.875 x
    return YawTurn(t0, T, psi0, r0, a0, goal)


@dataclass(frozen=True, slots=True)
class LegReference:
    """One leg as the controller's Reference: the path G in sigma = rho - rho0, its speed,
    the yaw, the ramp-up (or a stop, or a pause) ``scale`` and the join from the previous
    reference (None for a leg that starts a flight). ``label`` names the leg for messages."""

    path: SplinePath
    speed: MissionSpeed
    yaw: YawLike
    rho0: float = 0.0
    join: TimeJoin | None = None
    scale: SpeedScale | None = None
    label: str = ""

    @property
    def length(self) -> float:
        """G's length [m of sigma]: where the leg's end ramp brings rho to rest."""
        return self.path.length

    @property
    def end(self) -> Vec3:
        """G's end point [m, ENU]."""
        return self.path.waypoints[-1]

    def geometry(self, rho: float, t: float) -> tuple[Vec3, Vec3, Vec3]:
        """(r_d, r_d^rho, r_d^rho rho) of the reference at rho and time t [s]."""
        n, n1, n2 = self.path.eval(rho - self.rho0)
        j = self.join
        if j is None or t >= j.t0 + j.T:
            return n, n1, n2
        b, _, _ = step7((t - j.t0) / j.T)
        s = rho - self.rho0
        o1 = (j.d1[0] + j.d2[0] * s, j.d1[1] + j.d2[1] * s, j.d1[2] + j.d2[2] * s)
        hs = 0.5 * s * s
        o = (j.p[0] + j.d1[0] * s + j.d2[0] * hs, j.p[1] + j.d1[1] * s + j.d2[1] * hs,
             j.p[2] + j.d1[2] * s + j.d2[2] * hs)
        return ((o[0] + b * (n[0] - o[0]), o[1] + b * (n[1] - o[1]), o[2] + b * (n[2] - o[2])),
                (o1[0] + b * (n1[0] - o1[0]), o1[1] + b * (n1[1] - o1[1]),
                 o1[2] + b * (n1[2] - o1[2])),
                (j.d2[0] + b * (n2[0] - j.d2[0]), j.d2[1] + b * (n2[1] - j.d2[1]),
                 j.d2[2] + b * (n2[2] - j.d2[2])))

    def eval(self, rho: float, t: float) -> ReferenceSample:
        """The reference at path variable ``rho`` and maneuver time ``t`` [s]."""
        sigma = rho - self.rho0
        rd, rd1, rd2 = self.geometry(rho, t)
        _, g1, g2 = self.path.eval(sigma) if self.join is not None else (rd, rd1, rd2)
        vs, vs_rho, vs_t = self.speed.eval(sigma, g1, g2, t)
        if self.scale is not None:
            k, kdot = self.scale.eval(t)
            vs, vs_rho, vs_t = k * vs, k * vs_rho, k * vs_t + kdot * vs
        psi_d, _, _ = self.yaw.eval(t)
        return ReferenceSample(rd, rd1, rd2, vs, vs_rho, vs_t, psi_d)

    def with_scale(self, scale: SpeedScale | None) -> LegReference:
        return replace(self, scale=scale)

    def with_yaw(self, yaw: YawLike) -> LegReference:
        return replace(self, yaw=yaw)


# -- speeds ----------------------------------------------------------------------------------
def line_speed(direction: Vec3, cruise: float, up: float, down: float) -> float:
    """The speed along a straight leg [m/s] in ``direction`` (ENU, any length) that keeps the
    horizontal speed within ``cruise`` and the climb within ``up`` and the sink within ``down``
    [m/s] (PX4's MPC_XY_CRUISE, MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN)."""
    n = math.sqrt(sum(c * c for c in direction))
    if n == 0.0:
        return 0.0
    h = math.hypot(direction[0], direction[1]) / n
    vz = direction[2] / n
    s = math.inf
    if h > 1e-9:
        s = cruise / h
    if vz > 1e-9:
        s = min(s, up / vz)
    elif vz < -1e-9:
        s = min(s, down / -vz)
    return s


def end_ramp(speed: float, accel: float, minimum: float) -> float:
    """The length [m] over which a leg's end ramp brings ``speed`` [m/s] to rest with at most
    about ``accel`` [m/s^2] (the smootherstep's peak deceleration is ~1.19 s^2 / L), at least
    ``minimum`` (MIS_END_RAMP)."""
    return max(minimum, 1.2 * speed * speed / max(accel, 1e-6))


def ramp_time(speed: float, accel: float, minimum: float) -> float:
    """The time [s] over which a ramp of v_s from rest to ``speed`` [m/s] (or back) stays
    within about ``accel`` [m/s^2] (the smoothstep's peak slope is 1.5 / T), at least
    ``minimum`` (SPD_RAMP_T)."""
    return max(minimum, 1.5 * speed / max(accel, 1e-6))


def curvature_speed(path: SplinePath, a_lat: float) -> float:
    """The largest speed [m/s] along ``path`` at which its turns need at most ``a_lat``
    [m/s^2] of lateral acceleration (s^2 |r''| / |r'|^2, the bound the mission check uses)."""
    n_min, _ = path.min_tangent_norm()
    curv = path.max_curvature_accel()
    if curv <= 0.0:
        return math.inf
    return math.sqrt(a_lat * n_min * n_min / curv)


def leg_path(start: Vec3, targets: list[Vec3], merge: float = 1e-3) -> SplinePath | None:
    """The path from ``start`` through ``targets`` (a line for one target, the natural spline
    for more), dropping targets within ``merge`` [m] of the point before them; None if nothing
    is left to fly."""
    pts = [start]
    for p in targets:
        if math.dist(p, pts[-1]) > merge:
            pts.append(p)
    return SplinePath(pts) if len(pts) >= 2 else None
