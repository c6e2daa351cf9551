"""The reference the controller flies: a path with a speed assignment and a yaw reference,
modified by the navigator's ramps and descents. No I/O.

``PathReference`` implements the contract fcu.contracts.Reference: ``eval(rho, t)`` gives the
ReferenceSample (r_d, r_d^rho, r_d^rho rho, v_s, v_s^rho, v_s^t, psi_d) at path variable rho and
maneuver time t [s]. Its parts:

    path     r_d(rho) with analytic derivatives: fcu.reference.path.Path (the PTH_ family) or
             fcu.reference.spline.SplinePath (a waypoint mission)
    speed    v_s(rho, t): fcu.reference.profiles.SpeedProfile, or spline.MissionSpeed
    yaw      psi_d(t): fcu.reference.profiles.YawReference
    scale    optional SpeedScale k(t): v_s -> k v_s, v_s^rho -> k v_s^rho,
             v_s^t -> k v_s^t + k' v_s (pause, continue and a mission's start ramp)
    descent  optional Descent dz(t): r_d -> r_d - dz e3 (a landing; the descent rate is not fed
             forward, so the vehicle trails the reference a little)

``xp`` (fcu.xp): SCALAR for the firmware; ARRAY when the path's and profiles' coefficients are
numpy arrays over a batch of vehicles (the parametric path only: a spline flies alone).

World frame ENU, metres, seconds, radians.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

from fcu.contracts import ReferenceSample, Vec3
from fcu.reference.profiles import Descent, SpeedScale, YawReference, yaw_eval
from fcu.xp import SCALAR, Namespace


class PathLike(Protocol):
    def eval(self, rho: float, xp: Namespace = SCALAR) -> tuple[Vec3, Vec3, Vec3]: ...


class SpeedLike(Protocol):
    def eval(self, rho: float, rd1: Vec3, rd2: Vec3, t: float,
             xp: Namespace = SCALAR) -> tuple[float, float, float]: ...


@dataclass(frozen=True, slots=True)
class PathReference:
    """A path, its speed assignment and yaw reference, with the navigator's modifiers."""

    path: PathLike
    speed: SpeedLike
    yaw: YawReference
    scale: SpeedScale | None = None
    descent: Descent | None = None
    xp: Namespace = SCALAR

    def eval(self, rho: float, t: float) -> ReferenceSample:
        """The reference at path variable ``rho`` and maneuver time ``t`` [s]."""
        xp = self.xp
        rd, rd1, rd2 = self.path.eval(rho, xp)
        if self.descent is not None:
            dz, _ = self.descent.eval(t)
            rd = (rd[0], rd[1], rd[2] - dz)
        vs, vs_rho, vs_t = self.speed.eval(rho, rd1, rd2, t, xp)
        if self.scale is not None:
            k, kdot = self.scale.eval(t)
            vs, vs_rho, vs_t = k * vs, k * vs_rho, k * vs_t + kdot * vs
        psi_d, _, _ = yaw_eval(self.yaw, t, xp)
        return ReferenceSample(rd, rd1, rd2, vs, vs_rho, vs_t, psi_d)

    def with_scale(self, scale: SpeedScale | None) -> PathReference:
        return replace(self, scale=scale)

    def with_descent(self, descent: Descent | None) -> PathReference:
        return replace(self, descent=descent)
