"""The quadrotor rigid-body model (2.1), integrated at a fixed step with RK4.

    r' = v,                      m v' = u R(eta) e3 - m g e3
    eta' = H(eta) omega,         J omega' = -omega x (J omega) + tau

World frame ENU (z up), body FLU, SI units, radians. The state is fcu.contracts.VehicleState,
a NamedTuple (x, y, z, vx, vy, vz, phi, theta, psi, p, q, r), so that the same right-hand side
serves the fixed-step integrator here and scipy's solve_ivp in the continuous reference. The inputs
(u [N], tau [N m]) are held constant over a step (zero-order hold); a step may be split into
``substeps`` RK4 sub-steps.

The ground: the plane z = GROUND_Z under the vehicle (``ground_contact``, applied after every
integration step by the bridge and by ``gcs simulate``). A landing-gear model without bounce:
a vehicle that reaches it moving down stops there, level, keeping its heading, and stays until
its thrust lifts it. Nothing flies that low in the built-in scenarios.

The state's components may be floats or numpy arrays over a batch of vehicles (``xp``: fcu.xp;
``touches_ground`` and ``landed`` are the ground's rule for either).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from fcu.contracts import VehicleState
from fcu.params import ParamDef
from fcu.xp import SCALAR, Namespace

State = VehicleState

GROUND_Z = 0.0  # [m] the ground plane z = 0 (ENU, up): the local origin is on the ground

#: The true vehicle: the plant's own table (scenario keys ``vehicle.*``), never the firmware's
#: (the firmware adapts the mass). Bounds keep a scenario physical. The rotor model and the
#: body drag are sim_bridge.rotors and sim_bridge.model; the wind is sim_bridge.wind.WIND.
VEHICLE: tuple[ParamDef, ...] = (
    ParamDef("SIM_MASS", "kg", 2.0, 0.01, 1000.0, "vehicle.m", "mass m of the vehicle (2.1)"),
    ParamDef("SIM_G", "m/s^2", 9.8, 0.1, 100.0, "vehicle.g", "gravitational acceleration g"),
    ParamDef("SIM_JXX", "kg m^2", 0.005, 1e-6, 100.0, "vehicle.J.0", "roll inertia Jxx"),
    ParamDef("SIM_JYY", "kg m^2", 0.005, 1e-6, 100.0, "vehicle.J.1", "pitch inertia Jyy"),
    ParamDef("SIM_JZZ", "kg m^2", 0.005, 1e-6, 100.0, "vehicle.J.2", "yaw inertia Jzz"),
    # the rotor plant (sim_bridge.rotors) and body drag (sim_bridge.model); the rigid (2.1)
    # without drag reads none of these
    ParamDef("SIM_MODEL", "enum", 0, 0, 1, "vehicle.model",
             "0 rigid: the wrench acts directly (2.1); 1 rotors: four lagged rotors take "
             "normalized motor commands", "i"),
    ParamDef("SIM_ROT_XY", "m", 0.17, 0.01, 10.0, "vehicle.rotor_xy",
             "x and y offset of each rotor of the quad-X from the centre of mass"),
    ParamDef("SIM_K_ETA", "N/(rad/s)^2", 1.5e-5, 1e-10, 1.0, "vehicle.k_eta",
             "rotor thrust coefficient: T = k_eta w^2"),
    ParamDef("SIM_K_M", "N m/(rad/s)^2", 7.5e-7, 0.0, 1.0, "vehicle.k_m",
             "rotor drag torque coefficient: Q = k_m w^2"),
    ParamDef("SIM_TAU_M", "s", 0.05, 1e-4, 5.0, "vehicle.tau_m",
             "motor time constant of the rotor speed's first-order lag"),
    ParamDef("SIM_W_MIN", "rad/s", 0.0, 0.0, 1e5, "vehicle.rotor_speed_min",
             "lowest rotor speed (a motor command of 0 gives at least this)"),
    ParamDef("SIM_W_MAX", "rad/s", 1000.0, 1.0, 1e5, "vehicle.rotor_speed_max",
             "highest rotor speed: a motor command c asks for c w_max"),
    ParamDef("SIM_CDX", "N/(m/s)^2", 0.0, 0.0, 100.0, "vehicle.c_d.0",
             "body drag coefficient along body x: D = -norm(a) c_d a of the airspeed a"),
    ParamDef("SIM_CDY", "N/(m/s)^2", 0.0, 0.0, 100.0, "vehicle.c_d.1",
             "body drag coefficient along body y"),
    ParamDef("SIM_CDZ", "N/(m/s)^2", 0.0, 0.0, 100.0, "vehicle.c_d.2",
             "body drag coefficient along body z"),
)
VEHICLE_BY_KEY = {p.key: p for p in VEHICLE}


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Physical parameters: mass m [kg], gravity g [m/s^2], diagonal inertia J [kg m^2]."""

    m: float
    g: float
    J: tuple[float, float, float]

    @classmethod
    def from_values(cls, values: Mapping[str, float] | None = None) -> PlantParams:
        """From ``{SIM_*: value}``; missing names take the VEHICLE table's defaults."""
        v = {p.name: p.default for p in VEHICLE}
        v.update(values or {})
        return cls(v["SIM_MASS"], v["SIM_G"], (v["SIM_JXX"], v["SIM_JYY"], v["SIM_JZZ"]))

    @classmethod
    def default(cls) -> PlantParams:
        """The VEHICLE table's defaults (the paper's quadrotor)."""
        return cls.from_values()


def make_state(r: Sequence[float] = (0.0, 0.0, 0.0), v: Sequence[float] = (0.0, 0.0, 0.0),
               eta: Sequence[float] = (0.0, 0.0, 0.0),
               omega: Sequence[float] = (0.0, 0.0, 0.0)) -> VehicleState:
    """Pack position [m], velocity [m/s], Euler angles [rad], body rates [rad/s] into a state."""
    return VehicleState.of(r, v, eta, omega)


def derivatives(s: Sequence[float], u: float, tau: tuple[float, float, float],
                P: PlantParams, xp: Namespace = SCALAR) -> tuple[float, ...]:
    """Right-hand side of (2.1)."""
    _, _, _, vx, vy, vz, phi, theta, psi, p, q, r = s
    cf, sf = xp.cos(phi), xp.sin(phi)
    ct, st = xp.cos(theta), xp.sin(theta)
    cp, sp = xp.cos(psi), xp.sin(psi)
    a = u / P.m
    # m v' = u R e3 - m g e3
    ax = a * (cf * st * cp + sf * sp)
    ay = a * (cf * st * sp - sf * cp)
    az = a * (cf * ct) - P.g
    # eta' = H(eta) omega
    tt = st / ct
    dphi = p + (sf * q + cf * r) * tt
    dtheta = cf * q - sf * r
    dpsi = (sf * q + cf * r) / ct
    # J omega' = -omega x (J omega) + tau
    Jx, Jy, Jz = P.J
    dp = (tau[0] - (q * Jz * r - r * Jy * q)) / Jx
    dq = (tau[1] - (r * Jx * p - p * Jz * r)) / Jy
    dr = (tau[2] - (p * Jy * q - q * Jx * p)) / Jz
    return (vx, vy, vz, ax, ay, az, dphi, dtheta, dpsi, dp, dq, dr)


def rk4_step(s: VehicleState, u: float, tau: tuple[float, float, float], P: PlantParams,
             dt: float, substeps: int = 1, xp: Namespace = SCALAR) -> VehicleState:
    """Advance the state by dt [s] with (u, tau) held, using ``substeps`` classical RK4 steps.

    The textbook stages ``x + (0.5 h) k`` and ``x + (h / 6)(k1 + 2 k2 + 2 k3 + k4)``, with the
    same floating-point operations in the same order (bit-identical to the plain form,
    tests/unit/test_plant.py); list comprehensions only because they are faster than generators.
    """
    h = dt / substeps
    hh = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        k1 = derivatives(s, u, tau, P, xp)
        k2 = derivatives([x + hh * d for x, d in zip(s, k1)], u, tau, P, xp)
        k3 = derivatives([x + hh * d for x, d in zip(s, k2)], u, tau, P, xp)
        k4 = derivatives([x + h * d for x, d in zip(s, k3)], u, tau, P, xp)
        s = _make([x + h6 * (a + 2.0 * b + 2.0 * c + d)
                   for x, a, b, c, d in zip(s, k1, k2, k3, k4)])
    return s


_make = VehicleState._make


def touches_ground(z: Any, vz: Any, z_ground: float = GROUND_Z,
                   xp: Namespace = SCALAR) -> Any:
    """The ground's rule: below the plane z = ``z_ground`` [m], or on it moving down (floats, or
    arrays over a batch with ``xp`` = ARRAY)."""
    return xp.logical_not((z > z_ground) | ((z == z_ground) & (vz >= 0.0)))


def landed(s: VehicleState, z_ground: float = GROUND_Z) -> VehicleState:
    """The state put on the ground: at rest and level on the plane, keeping x, y and heading."""
    return VehicleState(s[0], s[1], float(z_ground), 0.0, 0.0, 0.0, 0.0, 0.0, s[8], 0.0, 0.0,
                        0.0)


def ground_contact(s: VehicleState, z_ground: float = GROUND_Z) -> VehicleState:
    """The state after meeting the ground plane z = ``z_ground`` [m] (ENU): where it touches
    the ground (``touches_ground``) the ``landed`` state; otherwise ``s`` itself (the same
    object: the flight above the ground is untouched)."""
    return landed(s, z_ground) if touches_ground(s[2], s[5], z_ground) else s
