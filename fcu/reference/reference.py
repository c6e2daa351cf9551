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
             v_s^t -> k v_s^t + k' v_s (pause, continue, a mission's start ramp, the stop
             before a mode change)

The flight modes' legs are fcu.reference.legs.LegReference, the same contract.

``xp`` (fcu.xp): SCALAR for the firmware; ARRAY when the path's and profiles' coefficients are
numpy arrays over a batch of vehicles (the parametric path only: a spline flies alone).

World frame ENU, metres, seconds, radians.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

from fcu.contracts import ReferenceSample, Vec3
from fcu.reference.profiles import SpeedScale
from fcu.xp import SCALAR, Namespace


class PathLike(Protocol):
    def eval(self, rho: float, xp: Namespace = SCALAR) -> tuple[Vec3, Vec3, Vec3]: ...


class SpeedLike(Protocol):
    def eval(self, rho: float, rd1: Vec3, rd2: Vec3, t: float,
             xp: Namespace = SCALAR) -> tuple[float, float, float]: ...


class YawLike(Protocol):
    """psi_d(t) with its first two time derivatives [rad, rad/s, rad/s^2]."""

    def eval(self, t: float, xp: Namespace = SCALAR) -> tuple[float, float, float]: ...


@dataclass(frozen=True, slots=True)
class PathReference:
    """A path, its speed assignment and yaw reference, with the navigator's modifiers."""

    path: PathLike
    speed: SpeedLike
    yaw: YawLike
    scale: SpeedScale | None = None
    label: str = ""
    xp: Namespace = SCALAR

    def geometry(self, rho: float, t: float) -> tuple[Vec3, Vec3, Vec3]:
        """(r_d, r_d^rho, r_d^rho rho) at rho (the path does not depend on t)."""
        return self.path.eval(rho, self.xp)

    def eval(self, rho: float, t: float) -> ReferenceSample:
        """The reference at path variable ``rho`` and maneuver time ``t`` [s]."""
        xp = self.xp
        rd, rd1, rd2 = self.path.eval(rho, xp)
        vs, vs_rho, vs_t = self.speed.eval(rho, rd1, rd2, t, xp)
        if self.scale is not None:
            k, kdot = self.scale.eval(t)
            vs, vs_rho, vs_t = k * vs, k * vs_rho, k * vs_t + kdot * vs
        psi_d, _, _ = self.yaw.eval(t, xp)
        return ReferenceSample(rd, rd1, rd2, vs, vs_rho, vs_t, psi_d)

    def with_scale(self, scale: SpeedScale | None) -> PathReference:
        return replace(self, scale=scale)

    def with_yaw(self, yaw: YawLike) -> PathReference:
        return replace(self, yaw=yaw)
