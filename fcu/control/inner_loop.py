"""Inner loop: the Euler-angle controller of Section 3.2 with double dynamic filters.

eta = (phi, theta, psi) [rad] of the body (FLU) in the world (ENU); omega [rad/s] body rates
(FLU); tau [N m] body torque (FLU). Equations: (3.14), (3.17), (3.20); the filters (3.15) are
in fcu.control.filters. Floats or arrays over a batch (``xp``: fcu.xp).
"""

from __future__ import annotations

import math

from fcu.contracts import Vec3
from fcu.control.kinematics import H, H_inv, matTvec, matvec
from fcu.xp import SCALAR, Namespace

_TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % _TWO_PI - math.pi


def attitude_error(eta: Vec3, alpha2d: Vec3) -> Vec3:
    """(3.14): eta~ = eta - alpha_2d. The yaw component is wrapped to [-pi, pi) so that a
    measured yaw reported in (-pi, pi] (as MAVLink does) never produces a 2 pi error."""
    return (eta[0] - alpha2d[0], eta[1] - alpha2d[1], wrap_pi(eta[2] - alpha2d[2]))


def virtual_rate(phi: float, theta: float, eta_err: Vec3, alpha2d_dot: Vec3, c3: float,
                 xp: Namespace = SCALAR) -> Vec3:
    """(3.17): alpha_3 = H(eta)^-1 (-c3 eta~ + alpha_2d')."""
    Hi = H_inv(phi, theta, xp)
    return matvec(Hi, (-c3 * eta_err[0] + alpha2d_dot[0], -c3 * eta_err[1] + alpha2d_dot[1],
                       -c3 * eta_err[2] + alpha2d_dot[2]))


def torque(phi: float, theta: float, omega: Vec3, eta_err: Vec3, alpha3d: Vec3,
           alpha3d_dot: Vec3, J: Vec3, c4: float, xp: Namespace = SCALAR) -> Vec3:
    """(3.20): tau = J(-c4 w~ + alpha_3d' - H(eta)^T eta~) + S(omega) J omega.

    w~ = omega - alpha_3d (3.14).

    J is the diagonal (Jxx, Jyy, Jzz) [kg m^2].
    """
    Ht = matTvec(H(phi, theta, xp), eta_err)
    a0 = -c4 * (omega[0] - alpha3d[0]) + alpha3d_dot[0] - Ht[0]
    a1 = -c4 * (omega[1] - alpha3d[1]) + alpha3d_dot[1] - Ht[1]
    a2 = -c4 * (omega[2] - alpha3d[2]) + alpha3d_dot[2] - Ht[2]
    jw0, jw1, jw2 = J[0] * omega[0], J[1] * omega[1], J[2] * omega[2]
    # S(omega) J omega = omega x (J omega)
    return (J[0] * a0 + omega[1] * jw2 - omega[2] * jw1,
            J[1] * a1 + omega[2] * jw0 - omega[0] * jw2,
            J[2] * a2 + omega[0] * jw1 - omega[1] * jw0)
