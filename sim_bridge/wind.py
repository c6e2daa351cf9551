"""Wind for the plant: a constant mean vector plus Dryden turbulence (MIL-F-8785C, low
altitude), seeded, one sample per plant step. Pure: math, numpy's seeded generator, records.

The wind is the velocity of the air [m/s] in the world frame ENU (a wind toward the east is
``mean = [w, 0, 0]``; meteorology names a wind by where it comes from). It acts on the vehicle
through its body drag (sim_bridge.model: the airspeed is v - wind).

Turbulence, MIL-F-8785C low altitude (h < 1000 ft), in feet as the standard writes it:

    L_w = h,   L_u = L_v = h / (0.177 + 0.000823 h)^1.2          scale lengths
    sigma_w = 0.1 W20,   sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4

with W20 the wind speed at 20 ft (light 15 kt, moderate 30 kt, severe 45 kt) and h the
altitude (``altitude``; below 10 ft the 10 ft values are used, as the standard's lower limit).
Frozen turbulence carried past the vehicle at V = max(|mean|, V_MIN) gives the time constants
T = L / V and the Dryden shaping filters

    H_u(s) ~ 1 / (1 + T_u s),   H_v(s), H_w(s) ~ (1 + sqrt(3) T s) / (1 + T s)^2

driven by white noise. The longitudinal u is along the mean wind's horizontal direction (east
when there is none), v to its left, w up. Each filter is discretized at the plant step dt (the
first-order one exactly; the second-order one as two first-order stages) and its input gain
set so that the stationary variance of its output is sigma^2 exactly at that step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fcu.params import ParamDef

FT = 0.3048  # [m] per foot
H_MIN_FT = 10.0  # the low-altitude model's floor [ft]
H_MAX_FT = 1000.0  # and its ceiling [ft]
V_MIN = 1.0  # [m/s] the slowest the turbulence is carried past the vehicle
SQRT3 = math.sqrt(3.0)

#: The plant's wind: scenario keys ``wind.*`` (never the firmware's).
WIND: tuple[ParamDef, ...] = (
    ParamDef("SIM_WIND_E", "m/s", 0.0, -50.0, 50.0, "wind.mean.0",
             "mean wind: the air's velocity toward the east (ENU)"),
    ParamDef("SIM_WIND_N", "m/s", 0.0, -50.0, 50.0, "wind.mean.1",
             "mean wind: the air's velocity toward the north (ENU)"),
    ParamDef("SIM_WIND_U", "m/s", 0.0, -20.0, 20.0, "wind.mean.2",
             "mean wind: the air's velocity upward (ENU)"),
    ParamDef("SIM_WIND_W20", "m/s", 0.0, 0.0, 50.0, "wind.w20",
             "wind speed at 20 ft setting the Dryden turbulence, sigma_w = 0.1 W20 "
             "(MIL-F-8785C low altitude); 0: no turbulence"),
    ParamDef("SIM_WIND_ALT", "m", 5.0, 0.0, H_MAX_FT * FT, "wind.altitude",
             "altitude h of the turbulence's scale lengths and intensities (10 ft at least)"),
    ParamDef("SIM_WIND_SEED", "-", 0, 0, 1e9, "wind.seed",
             "seed of the turbulence's white noise", "i"),
)
WIND_BY_KEY = {p.key: p for p in WIND}


@dataclass(frozen=True, slots=True)
class WindSpec:
    """A scenario's wind: ``mean`` [m/s] ENU, turbulence W20 [m/s] at ``altitude`` [m],
    ``seed``."""

    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    w20: float = 0.0
    altitude: float = 5.0
    seed: int = 0

    @classmethod
    def from_values(cls, values: dict[str, float]) -> WindSpec:
        """From ``{SIM_WIND_*: value}``; missing names take the WIND table's defaults."""
        v = {p.name: p.default for p in WIND}
        v.update(values)
        return cls((v["SIM_WIND_E"], v["SIM_WIND_N"], v["SIM_WIND_U"]), v["SIM_WIND_W20"],
                   v["SIM_WIND_ALT"], int(v["SIM_WIND_SEED"]))

    @property
    def active(self) -> bool:
        return self.w20 > 0.0 or any(self.mean)


@dataclass(frozen=True, slots=True)
class Dryden:
    """The turbulence's parameters at one altitude: intensities sigma [m/s] and scale lengths
    L [m] of the longitudinal, lateral and vertical components (MIL-F-8785C low altitude)."""

    sigma_u: float
    sigma_v: float
    sigma_w: float
    L_u: float
    L_v: float
    L_w: float


def dryden_low_altitude(w20: float, altitude: float) -> Dryden:
    """MIL-F-8785C low-altitude intensities and scale lengths for W20 [m/s] at ``altitude`` [m]
    (clamped to [10, 1000] ft)."""
    h = min(max(altitude / FT, H_MIN_FT), H_MAX_FT)  # [ft]
    k = 0.177 + 0.000823 * h
    sigma_w = 0.1 * w20
    sigma_uv = sigma_w / k ** 0.4
    L_uv = h / k ** 1.2 * FT
    return Dryden(sigma_uv, sigma_uv, sigma_w, L_uv, L_uv, h * FT)


def second_order_gain(a: float) -> float:
    """The input gain that makes the discrete Dryden v/w filter (pole a = exp(-dt/T); stages
    x1 <- a x1 + gain n, x2 <- a x2 + (1 - a) x1; output sqrt(3) x1 + (1 - sqrt(3)) x2) have
    unit stationary variance for unit-variance white noise n: the discrete Lyapunov equation
    P = A P A^T + q q^T, q = (1, 0), solved in closed form."""
    b = 1.0 - a
    # A = [[a, 0], [b, a]], input [1, 0]: P11 = 1 / (1 - a^2); P12 = a b P11 / (1 - a^2);
    # P22 = (b^2 P11 + 2 a b P12) / (1 - a^2)
    d = 1.0 - a * a
    p11 = 1.0 / d
    p12 = a * b * p11 / d
    p22 = (b * b * p11 + 2.0 * a * b * p12) / d
    c1, c2 = SQRT3, 1.0 - SQRT3
    var = c1 * c1 * p11 + 2.0 * c1 * c2 * p12 + c2 * c2 * p22
    return 1.0 / math.sqrt(var)


class WindField:
    """The wind a vehicle meets, one sample per plant step of ``dt`` [s] (deterministic for a
    seed: the same steps give the same samples)."""

    def __init__(self, spec: WindSpec, dt: float) -> None:
        self.spec = spec
        self.dt = dt
        self.mean = tuple(float(x) for x in spec.mean)
        self.turbulent = spec.w20 > 0.0
        self.rng = np.random.Generator(np.random.PCG64(spec.seed))
        d = dryden_low_altitude(spec.w20, spec.altitude)
        self.dryden = d
        e, n = self.mean[0], self.mean[1]
        horizontal = math.hypot(e, n)
        self.axis_u = (e / horizontal, n / horizontal) if horizontal > 0.0 else (1.0, 0.0)
        V = max(math.sqrt(e * e + n * n + self.mean[2] ** 2), V_MIN)
        self.a = tuple(math.exp(-dt * V / L) for L in (d.L_u, d.L_v, d.L_w))
        self.g_u = d.sigma_u * math.sqrt(1.0 - self.a[0] ** 2)
        self.g_v = d.sigma_v * second_order_gain(self.a[1])
        self.g_w = d.sigma_w * second_order_gain(self.a[2])
        self.u = 0.0
        self.v = [0.0, 0.0]  # the two stages of the lateral filter
        self.w = [0.0, 0.0]
        self.gust: tuple[float, float, float] = (0.0, 0.0, 0.0)  # (u, v, w) of the last step

    def _stage2(self, x: list[float], a: float, gain: float, noise: float) -> float:
        """One step of the second-order Dryden filter (state ``x``, updated in place)."""
        x1, x2 = x
        x[0] = a * x1 + gain * noise
        x[1] = a * x2 + (1.0 - a) * x1
        return SQRT3 * x[0] + (1.0 - SQRT3) * x[1]

    def step(self) -> tuple[float, float, float]:
        """The wind [m/s] ENU for the next plant step: the mean plus a new turbulence sample."""
        if not self.turbulent:
            return self.mean
        nu, nv, nw = (float(x) for x in self.rng.standard_normal(3))  # plain floats onward
        self.u = self.a[0] * self.u + self.g_u * nu
        gv = self._stage2(self.v, self.a[1], self.g_v, nv)
        gw = self._stage2(self.w, self.a[2], self.g_w, nw)
        self.gust = (self.u, gv, gw)
        cu, su = self.axis_u  # longitudinal along the mean wind, lateral to its left
        return (self.mean[0] + cu * self.u - su * gv, self.mean[1] + su * self.u + cu * gv,
                self.mean[2] + gw)
