"""The double dynamic filter (3.15), per component of a 3-vector.

    zeta_1' = kappa (zeta_2 - zeta_1)
    zeta_2' = kappa (alpha - zeta_2)
    alpha_d = zeta_1,   alpha_d' = kappa (zeta_2 - zeta_1)

(the derivative is read off the state, never differentiated numerically).

Two cascaded first-order lags with the same time constant 1/kappa: unit DC gain, and a ramp
input alpha = a t is followed with a steady lag of 2/kappa seconds.

Discretization: exact for an input held constant over the step (zero-order hold). With
e_i = zeta_i - alpha, e_2(h) = e_2 E and e_1(h) = (e_1 + kappa h e_2) E, E = exp(-kappa h).
This is stable for every kappa h (forward Euler would need kappa h < 2) and exact for the held
input, so the filter never limits the firmware's rate choice. Floats or arrays over a batch
(``xp``: fcu.xp).
"""

from __future__ import annotations

from fcu.contracts import Vec3
from fcu.xp import SCALAR, Namespace


def filter_output_rate(kappa: float, zeta1: Vec3, zeta2: Vec3) -> Vec3:
    """alpha_d' = kappa (zeta_2 - zeta_1), the derivative the control law uses (3.15)."""
    return (kappa * (zeta2[0] - zeta1[0]), kappa * (zeta2[1] - zeta1[1]),
            kappa * (zeta2[2] - zeta1[2]))


def filter_derivatives(kappa: float, zeta1: Vec3, zeta2: Vec3, alpha: Vec3) -> tuple[Vec3, Vec3]:
    """(zeta_1', zeta_2') of (3.15) in continuous time."""
    d1 = filter_output_rate(kappa, zeta1, zeta2)
    d2 = (kappa * (alpha[0] - zeta2[0]), kappa * (alpha[1] - zeta2[1]),
          kappa * (alpha[2] - zeta2[2]))
    return d1, d2


def filter_step(kappa: float, zeta1: Vec3, zeta2: Vec3, alpha: Vec3, h: float,
                xp: Namespace = SCALAR) -> tuple[Vec3, Vec3]:
    """Advance (3.15) by h seconds, exactly for alpha held constant over the step."""
    E = xp.exp(-kappa * h)
    kh = kappa * h
    a0, a1, a2 = alpha
    e20, e21, e22 = zeta2[0] - a0, zeta2[1] - a1, zeta2[2] - a2
    e10, e11, e12 = zeta1[0] - a0, zeta1[1] - a1, zeta1[2] - a2
    return ((a0 + (e10 + kh * e20) * E, a1 + (e11 + kh * e21) * E, a2 + (e12 + kh * e22) * E),
            (a0 + e20 * E, a1 + e21 * E, a2 + e22 * E))
