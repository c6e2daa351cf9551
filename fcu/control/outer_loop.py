"""Outer loop: the adaptive maneuvering position controller of Section 3.1.

World frame ENU, metres, seconds. k = 1/m is the unknown parameter, k_hat its estimate.
Equations implemented here: (3.5), (3.6), (3.10) with alpha_1^rho per NOTES item 2, the
attitude planner (3.3) with its guards, the adaptive law (3.11) and the filter-gradient update
(4.11) with rho_dot = v_s - w_s. Floats or arrays over a batch (``xp``: fcu.xp): the guards
clip with xp.minimum/xp.maximum and raise their flags as booleans times the flag's bit, never a
branch on a value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fcu.contracts import Vec3
from fcu.xp import SCALAR, Namespace

# Saturation flags (bit mask), reported by the controller so a firmware can count them.
SAT_FZ = 1  # mu_dz + g raised to fz_min: desired thrust would not point up
SAT_TILT = 2  # horizontal part of mu_d + g e3 scaled to the tilt limit
SAT_THRUST = 4  # u clipped to [thrust_min, thrust_max]
SAT_KHAT = 8  # k_hat held at its interval bound (projection)
SAT_THETA = 16  # |theta| beyond theta_max: H(eta) evaluated at +-theta_max
SAT_ASIN = 32  # arcsin argument of (3.3) clipped to [-1, 1]


@dataclass(frozen=True, slots=True)
class Limits:
    """The guards a real firmware needs; the paper's Section 5 run touches none of them. The
    values come from the parameter table (LIM_*, fcu.params), the only place defaults live.

    k_hat_min, k_hat_max [1/kg]: interval k_hat is kept in (u divides by k_hat).
    thrust_min, thrust_max [N]: bounds of the collective thrust u.
    tilt_max [rad]: largest angle between the desired thrust direction and the world z axis.
    theta_max [rad]: |theta| at which H(eta) is evaluated at most (Assumption 3).
    fz_min [m/s^2]: smallest mu_dz + g, so that theta_d in (3.3) exists (thrust points up).
    """

    k_hat_min: float
    k_hat_max: float
    thrust_min: float
    thrust_max: float
    tilt_max: float
    theta_max: float
    fz_min: float


@dataclass(frozen=True, slots=True)
class OuterTerms:
    """Signals of the outer loop at one instant (all ENU)."""

    r_err: Vec3  # r~ = r - r_d(rho)  (3.5)
    v_err: Vec3  # v~ = v - alpha_1   (3.5)
    alpha1_rho: Vec3  # d alpha_1 / d rho (path part), NOTES item 2
    mu_d: Vec3  # virtual control (3.10)
    grad: float  # r~' r_d^rho + c1 v~' r_d^rho + v~' alpha_1^rho, the gradient in (4.11)


def outer_terms(r: Vec3, v: Vec3, rd: Vec3, rd1: Vec3, rd2: Vec3, vs: float, vs_rho: float,
                vs_t: float, c1: float, c2: float) -> OuterTerms:
    """Errors (3.5), virtual control alpha_1 (3.6), mu_d (3.10) and the gradient of (4.11)."""
    ex, ey, ez = r[0] - rd[0], r[1] - rd[1], r[2] - rd[2]
    # (3.6) alpha_1 = -c1 r~ + r_d^rho v_s ; (3.5) v~ = v - alpha_1
    wx = v[0] + c1 * ex - rd1[0] * vs
    wy = v[1] + c1 * ey - rd1[1] * vs
    wz = v[2] + c1 * ez - rd1[2] * vs
    # NOTES item 2: alpha_1^rho = r_d^rho rho v_s + r_d^rho v_s^rho ; alpha_1^t = r_d^rho v_s^t
    ax, ay, az = rd2[0] * vs + rd1[0] * vs_rho, rd2[1] * vs + rd1[1] * vs_rho, \
        rd2[2] * vs + rd1[2] * vs_rho
    # (3.10) mu_d = -(c1 + c2) v~ - (1 - c1^2) r~ + alpha_1^rho v_s + alpha_1^t
    k12, k11 = c1 + c2, 1.0 - c1 * c1
    mu = (-k12 * wx - k11 * ex + ax * vs + rd1[0] * vs_t,
          -k12 * wy - k11 * ey + ay * vs + rd1[1] * vs_t,
          -k12 * wz - k11 * ez + az * vs + rd1[2] * vs_t)
    # (4.11) gradient: r~' r_d^rho + c1 v~' r_d^rho + v~' alpha_1^rho
    grad = (ex * rd1[0] + ey * rd1[1] + ez * rd1[2]
            + c1 * (wx * rd1[0] + wy * rd1[1] + wz * rd1[2])
            + wx * ax + wy * ay + wz * az)
    return OuterTerms((ex, ey, ez), (wx, wy, wz), (ax, ay, az), mu, grad)


def attitude_planner(mu_d: Vec3, psi: float, k_hat: float, g: float, lim: Limits,
                     xp: Namespace = SCALAR) -> tuple[float, float, float, int]:
    """Invert (3.2) as in (3.3): thrust u [N] and desired roll, pitch [rad] from mu_d.

    psi is the measured yaw (Remark 2). Since k_hat u = |mu_d + g e3| (NOTES item 5), the roll
    argument is (mu_dx S_psi - mu_dy C_psi) / |mu_d + g e3|. Guards, in order: mu_dz + g is
    raised to fz_min; the horizontal part is scaled so the tilt stays within tilt_max (by
    hmax / max(h, hmax), exactly 1 within the limit); u is clipped to the thrust limits; the
    arcsin argument is clipped to [-1, 1].
    Returns (u, phi_d, theta_d, saturation flags).
    """
    fx, fy = mu_d[0], mu_d[1]
    fz, f_fz = xp.guard(mu_d[2] + g, lim.fz_min, math.inf, SAT_FZ)
    h = xp.sqrt(fx * fx + fy * fy)
    hmax = fz * xp.tan(lim.tilt_max)
    s = hmax / xp.maximum(h, hmax)
    fx = fx * s
    fy = fy * s
    f = xp.sqrt(fx * fx + fy * fy + fz * fz)
    u, f_u = xp.guard(f / k_hat, lim.thrust_min, lim.thrust_max, SAT_THRUST)  # (3.3)
    sp, cp = xp.sin(psi), xp.cos(psi)
    arg, f_asin = xp.guard((fx * sp - fy * cp) / f, -1.0, 1.0, SAT_ASIN)
    phi_d = xp.asin(arg)  # (3.3)
    theta_d = xp.atan2(fx * cp + fy * sp, fz)  # (3.3), fz > 0 so atan2 = atan
    flags = f_fz | (h > hmax) * SAT_TILT | f_u | f_asin
    return u, phi_d, theta_d, flags


def k_hat_rate(p: float, drive: float, k_hat: float) -> float:
    """(3.11): k_hat' = -p (k_hat - v~' u R e3), with drive = v~' u R e3."""
    return p * (drive - k_hat)


def k_hat_step(p: float, drive: float, k_hat: float, h: float, lim: Limits,
               xp: Namespace = SCALAR) -> tuple[float, int]:
    """Advance (3.11) by h, exact for a held drive, then project onto [k_hat_min, k_hat_max].

    Returns (k_hat, projected: 1 or 0).
    """
    k, projected = xp.guard(drive + (k_hat - drive) * xp.exp(-p * h), lim.k_hat_min,
                            lim.k_hat_max, 1)
    return k, projected


def k_hat_rate_projected(p: float, drive: float, k_hat: float, lim: Limits) -> float:
    """(3.11) with the projection onto [k_hat_min, k_hat_max] in continuous time."""
    d = p * (drive - k_hat)
    if (k_hat >= lim.k_hat_max and d > 0.0) or (k_hat <= lim.k_hat_min and d < 0.0):
        return 0.0
    return d


def w_s_rate(lam: float, gamma: float, d1: float, grad: float, w_s: float) -> float:
    """(4.11): w_s' = -lam w_s - lam gamma (grad + 2 w_s / d1)."""
    return -lam * w_s - lam * gamma * (grad + 2.0 * w_s / d1)


def path_step(lam: float, gamma: float, d1: float, grad: float, w_s: float, v_s: float,
              rho: float, h: float, xp: Namespace = SCALAR) -> tuple[float, float]:
    """Advance (w_s, rho) by h: (4.11) and rho' = v_s - w_s, exact for held grad and v_s.

    (4.11) is linear in w_s: w_s' = -a w_s - lam gamma grad, a = lam (1 + 2 gamma / d1) > 0, so
    w_s(h) = w_inf + (w_s - w_inf) E with E = exp(-a h), and rho gains the exact integral
    h v_s - w_inf h - (w_s - w_inf)(1 - E) / a.
    """
    a = lam * (1.0 + 2.0 * gamma / d1)
    w_inf = -lam * gamma * grad / a
    E = xp.exp(-a * h)
    dw = w_s - w_inf
    w_new = w_inf + dw * E
    rho_new = rho + h * (v_s - w_inf) - dw * (1.0 - E) / a
    return w_new, rho_new
