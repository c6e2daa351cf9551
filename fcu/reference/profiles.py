"""The speed assignment v_s(rho, t) and the yaw reference psi_d(t), with their derivatives.

Speed assignment (the dynamic task of the maneuvering problem, Section 2):

    s(t) = bias + amp * sin(omega * t + phase)
    mode "rate":  v_s(rho, t) = s(t)                  [1/s, a rate of rho]
    mode "speed": v_s(rho, t) = s(t) / |r_d^rho(rho)|  [s in m/s along the path; the paper's choice]

Yaw reference (Assumption 2): psi_d(t) = bias + amp * cos(omega * t + phase)  [rad].
The paper's Section 5 uses the speed mode with amp = 0.2, omega = 0.05, and the yaw reference
amp = 0.1, omega = 0.1. Floats, or arrays over a batch of vehicles (``xp``: fcu.xp).
"""

from __future__ import annotations

from dataclasses import dataclass

from fcu.contracts import Vec3
from fcu.xp import SCALAR, Namespace


@dataclass(frozen=True, slots=True)
class SpeedProfile:
    """v_s(rho, t) = s(t) [/ |r_d^rho|], s(t) = bias + amp sin(omega t + phase)."""

    mode: str = "speed"
    amp: float = 0.0
    omega: float = 0.0
    phase: float = 0.0
    bias: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in ("rate", "speed"):
            raise ValueError(f"speed mode must be 'rate' or 'speed', got {self.mode!r}")

    def eval(self, rho: float, rd1: Vec3, rd2: Vec3, t: float,
             xp: Namespace = SCALAR) -> tuple[float, float, float]:
        """(v_s, v_s^rho, v_s^t) (see ``speed_eval``; this profile does not depend on rho
        except through r_d^rho)."""
        return speed_eval(self, rd1, rd2, t, xp)


@dataclass(frozen=True, slots=True)
class SpeedScale:
    """A factor k(t) on the speed assignment, for pause and continue, start ramps and stops:
    k goes from ``k_from`` at t0 to ``k_to`` at rest at t0 + T along a C1 smoothstep, so
    v_s -> k v_s, v_s^rho -> k v_s^rho, v_s^t -> k v_s^t + k' v_s stay continuous. A ramp that
    replaces one still under way starts with its slope ``rate0`` [1/s] (the cubic Hermite
    with k'(t0) = rate0, k'(t0 + T) = 0), so k' does not jump either (k is kept >= 0)."""

    t0: float = 0.0
    k_from: float = 1.0
    k_to: float = 1.0
    T: float = 0.0
    rate0: float = 0.0

    def eval(self, t: float) -> tuple[float, float]:
        """(k, dk/dt) at time t [s]."""
        if t <= self.t0:
            return self.k_from, self.rate0
        if self.T <= 0.0 or t >= self.t0 + self.T:
            return self.k_to, 0.0
        x = (t - self.t0) / self.T
        d = self.k_to - self.k_from
        k = self.k_from + d * x * x * (3.0 - 2.0 * x)
        kdot = d * 6.0 * x * (1.0 - x) / self.T
        if self.rate0 != 0.0:
            u = 1.0 - x
            k += self.rate0 * self.T * x * u * u
            kdot += self.rate0 * u * (1.0 - 3.0 * x)
            if k < 0.0:
                return 0.0, 0.0
        return k, kdot


@dataclass(frozen=True, slots=True)
class YawReference:
    """psi_d(t) = bias + amp cos(omega t + phase), radians."""

    amp: float = 0.0
    omega: float = 0.0
    phase: float = 0.0
    bias: float = 0.0

    def eval(self, t: float, xp: Namespace = SCALAR) -> tuple[float, float, float]:
        """(psi_d, psi_d', psi_d'') at time t [s] (``yaw_eval``)."""
        return yaw_eval(self, t, xp)


def speed_eval(sp: SpeedProfile, rd1: Vec3, rd2: Vec3, t: float,
               xp: Namespace = SCALAR) -> tuple[float, float, float]:
    """Return (v_s, v_s^rho, v_s^t) at time t [s], given r_d^rho and r_d^rho rho at the same rho.

    In speed mode, v_s^rho = -s (r_d^rho . r_d^rho rho) / |r_d^rho|^3. The caller guarantees
    |r_d^rho| > 0 (the scenario and upload checks refuse paths where it vanishes).
    """
    arg = sp.omega * t + sp.phase
    s = sp.bias + sp.amp * xp.sin(arg)
    s_t = sp.amp * sp.omega * xp.cos(arg)
    if sp.mode == "rate":
        return s, 0.0, s_t
    n2 = rd1[0] * rd1[0] + rd1[1] * rd1[1] + rd1[2] * rd1[2]
    inv_n = 1.0 / xp.sqrt(n2)
    dot12 = rd1[0] * rd2[0] + rd1[1] * rd2[1] + rd1[2] * rd2[2]
    return s * inv_n, -s * dot12 * inv_n * inv_n * inv_n, s_t * inv_n


def yaw_eval(yr: YawReference, t: float, xp: Namespace = SCALAR) -> tuple[float, float, float]:
    """Return (psi_d, dpsi_d/dt, d2psi_d/dt2) at time t [s], radians."""
    arg = yr.omega * t + yr.phase
    c, s = xp.cos(arg), xp.sin(arg)
    return (yr.bias + yr.amp * c, -yr.amp * yr.omega * s, -yr.amp * yr.omega * yr.omega * c)
