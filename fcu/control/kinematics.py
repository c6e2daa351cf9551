"""Attitude kinematics of (2.1): R(eta) e3, H(eta) and H(eta)^-1, in the paper's frames.

eta = (phi, theta, psi) are ZYX Euler angles of the body (FLU) in the world (ENU); R(eta) maps
body to world; H(eta) maps body rates omega to Euler-angle rates, eta_dot = H(eta) omega. H is
singular at theta = +-pi/2 (Assumption 3); H^-1 is not. Floats or arrays over a batch
(``xp``: fcu.xp).
"""

from __future__ import annotations

from fcu.xp import SCALAR, Namespace

Mat3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


def thrust_axis(phi: float, theta: float, psi: float,
                xp: Namespace = SCALAR) -> tuple[float, float, float]:
    """R(eta) e3: the body z axis in the world frame (third column of R in Section 2)."""
    cf, sf = xp.cos(phi), xp.sin(phi)
    ct, st = xp.cos(theta), xp.sin(theta)
    cp, sp = xp.cos(psi), xp.sin(psi)
    return (cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct)


def H(phi: float, theta: float, xp: Namespace = SCALAR) -> Mat3:
    """H(eta) of (2.1): Euler-angle rates = H(eta) body rates. Singular at |theta| = pi/2."""
    cf, sf = xp.cos(phi), xp.sin(phi)
    ct, tt = xp.cos(theta), xp.tan(theta)
    return ((1.0, sf * tt, cf * tt), (0.0, cf, -sf), (0.0, sf / ct, cf / ct))


def H_inv(phi: float, theta: float, xp: Namespace = SCALAR) -> Mat3:
    """H(eta)^-1: body rates = H^-1 Euler-angle rates. Defined for every eta."""
    cf, sf = xp.cos(phi), xp.sin(phi)
    ct, st = xp.cos(theta), xp.sin(theta)
    return ((1.0, 0.0, -st), (0.0, cf, sf * ct), (0.0, -sf, cf * ct))


def rotation(phi: float, theta: float, psi: float, xp: Namespace = SCALAR) -> Mat3:
    """R(eta) of Section 2, body (FLU) to world (ENU)."""
    cf, sf = xp.cos(phi), xp.sin(phi)
    ct, st = xp.cos(theta), xp.sin(theta)
    cp, sp = xp.cos(psi), xp.sin(psi)
    return (
        (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
        (ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
        (-st, sf * ct, cf * ct),
    )


def matvec(M: Mat3, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """M v for a 3x3 tuple matrix."""
    return (
        M[0][0] * v[0] + M[0][1] * v[1] + M[0][2] * v[2],
        M[1][0] * v[0] + M[1][1] * v[1] + M[1][2] * v[2],
        M[2][0] * v[0] + M[2][1] * v[1] + M[2][2] * v[2],
    )


def matTvec(M: Mat3, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """M^T v for a 3x3 tuple matrix."""
    return (
        M[0][0] * v[0] + M[1][0] * v[1] + M[2][0] * v[2],
        M[0][1] * v[0] + M[1][1] * v[1] + M[2][1] * v[2],
        M[0][2] * v[0] + M[1][2] * v[1] + M[2][2] * v[2],
    )
