"""The rotor plant: the rigid body of (2.1) driven by four rotors with motor lag, plus body drag
in the wind. Pure: math and records.

    r' = v                     m v' = R(eta) (u e3 + D) - m g e3
    eta' = H(eta) omega        J omega' = -omega x (J omega) + tau
    w_i' = (w_cmd,i - w_i) / tau_m                         first-order motor lag
    T_i = k_eta w_i^2,  u = sum T_i,  Q_i = k_m w_i^2      thrust and drag torque
    tau = sum (y_i T_i, -x_i T_i, s_i Q_i)                 s_i = -1 counter-clockwise rotor
    D = -|a| C_D a,   a = R^T (v - wind)                   body drag (RotorPy's parasitic drag)

World ENU, body FLU, SI units. The quad-X is PX4's (and RotorPy's px4_sihsim_quadx): rotor 0
front right (+d, -d) and rotor 1 rear left (-d, +d) turn counter-clockwise, rotor 2 front left
(+d, +d) and rotor 3 rear right (-d, -d) clockwise; d is the x and y offset of each rotor
(RotorPy's ``d``; the arm is sqrt(2) d). A motor command c in [0, 1] sets w_cmd = c w_max,
held within [w_min, w_max], as RotorPy's PX4Multirotor maps HIL_ACTUATOR_CONTROLS.

The state is the 12 rigid-body states (fcu.contracts.VehicleState) followed by the four rotor
speeds w_i [rad/s]; a step holds the commands and the wind and takes ``substeps`` RK4 steps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from fcu.contracts import Vec3

ROTORS = 4
#: FLU positions (in units of d) and yaw signs of the quad-X's rotors 0..3
QUAD_X = ((1.0, -1.0, -1.0), (-1.0, 1.0, -1.0), (1.0, 1.0, 1.0), (-1.0, -1.0, 1.0))


@dataclass(frozen=True, slots=True)
class RotorParams:
    """The rotors of the true vehicle: offset d [m], thrust coefficient k_eta [N/(rad/s)^2],
    drag torque coefficient k_m [N m/(rad/s)^2], motor time constant tau_m [s], rotor speed
    limits w_min, w_max [rad/s]."""

    d: float = 0.17
    k_eta: float = 1.5e-5
    k_m: float = 7.5e-7
    tau_m: float = 0.05
    w_min: float = 0.0
    w_max: float = 1000.0

    def hover_speed(self, m: float, g: float) -> float:
        """The rotor speed [rad/s] at which four rotors hold m [kg] against g [m/s^2]."""
        return min(math.sqrt(m * g / (ROTORS * self.k_eta)), self.w_max)

    def speed_commands(self, commands: Sequence[float]) -> tuple[float, ...]:
        """Rotor speeds [rad/s] the motor commands ask for: c w_max within [w_min, w_max]; a
        command beyond [0, 1] is held there."""
        out = []
        for i in range(ROTORS):
            c = commands[i] if i < len(commands) else 0.0
            c = 0.0 if c < 0.0 else 1.0 if c > 1.0 else c
            out.append(min(max(c * self.w_max, self.w_min), self.w_max))
        return tuple(out)


def drag_force(v_air_body: Vec3, c_d: Vec3) -> Vec3:
    """Body drag D = -|a| C_D a [N] of the airspeed a [m/s] (body FLU), C_D = diag(c_d)."""
    ax, ay, az = v_air_body
    n = math.sqrt(ax * ax + ay * ay + az * az)
    return (-n * c_d[0] * ax, -n * c_d[1] * ay, -n * c_d[2] * az)


def derivatives(s: Sequence[float], w_cmd: Sequence[float], wind: Vec3, m: float, g: float,
                J: Vec3, rp: RotorParams, c_d: Vec3) -> list[float]:
    """Right-hand side of the rotor plant (module docstring) for the 16-state ``s``."""
    _, _, _, vx, vy, vz, phi, theta, psi, p, q, r = s[:12]
    w = s[12:16]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    # R(eta) = Rz(psi) Ry(theta) Rx(phi), body FLU -> world ENU
    R = ((ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
         (ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
         (-st, sf * ct, cf * ct))
    d, k_eta, k_m = rp.d, rp.k_eta, rp.k_m
    u = tx = ty = tz = 0.0
    for (px, py, sign), wi in zip(QUAD_X, w):
        T = k_eta * wi * wi
        u += T
        tx += py * d * T
        ty -= px * d * T
        tz += sign * k_m * wi * wi
    f = [0.0, 0.0, u]
    if c_d[0] or c_d[1] or c_d[2]:
        a = [vx - wind[0], vy - wind[1], vz - wind[2]]
        a_body = (R[0][0] * a[0] + R[1][0] * a[1] + R[2][0] * a[2],
                  R[0][1] * a[0] + R[1][1] * a[1] + R[2][1] * a[2],
                  R[0][2] * a[0] + R[1][2] * a[1] + R[2][2] * a[2])
        D = drag_force(a_body, c_d)
        f = [D[0], D[1], u + D[2]]
    ax = (R[0][0] * f[0] + R[0][1] * f[1] + R[0][2] * f[2]) / m
    ay = (R[1][0] * f[0] + R[1][1] * f[1] + R[1][2] * f[2]) / m
    az = (R[2][0] * f[0] + R[2][1] * f[1] + R[2][2] * f[2]) / m - g
    tt = st / ct
    Jx, Jy, Jz = J
    inv_tau = 1.0 / rp.tau_m
    return [vx, vy, vz, ax, ay, az,
            p + (sf * q + cf * r) * tt, cf * q - sf * r, (sf * q + cf * r) / ct,
            (tx - (q * Jz * r - r * Jy * q)) / Jx,
            (ty - (r * Jx * p - p * Jz * r)) / Jy,
            (tz - (p * Jy * q - q * Jx * p)) / Jz,
            *((wc - wi) * inv_tau for wc, wi in zip(w_cmd, w))]


def rk4_step(s: Sequence[float], w_cmd: Sequence[float], wind: Vec3, m: float, g: float,
             J: Vec3, rp: RotorParams, c_d: Vec3, dt: float, substeps: int = 1) -> list[float]:
    """Advance the 16-state by dt [s] with the speed commands and the wind held."""
    h = dt / substeps
    hh, h6 = 0.5 * h, h / 6.0
    s = list(s)
    for _ in range(substeps):
        k1 = derivatives(s, w_cmd, wind, m, g, J, rp, c_d)
        k2 = derivatives([x + hh * k for x, k in zip(s, k1)], w_cmd, wind, m, g, J, rp, c_d)
        k3 = derivatives([x + hh * k for x, k in zip(s, k2)], w_cmd, wind, m, g, J, rp, c_d)
        k4 = derivatives([x + h * k for x, k in zip(s, k3)], w_cmd, wind, m, g, J, rp, c_d)
        s = [x + h6 * (a + 2.0 * b + 2.0 * c + d) for x, a, b, c, d in zip(s, k1, k2, k3, k4)]
    return s
