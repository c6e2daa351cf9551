"""The desired path r_d(rho) with its analytic derivatives r_d^rho and r_d^rho rho.

Each axis of the path is a constant plus a short sum of terms ``a * f(b * rho + c)`` with
``f`` in {lin, sin, cos, atan, tanh}. This one family expresses the paper's Section 5 path
exactly, and also lines, circles, helices and figure-eights; every coefficient is a plain float,
so a whole path fits in MAVLink parameters (or, for a batch of vehicles, numpy arrays of them
over the batch: the evaluation takes its elementary functions from ``xp``, fcu.xp). Units: metres
in the world frame (ENU).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fcu.contracts import Vec3
from fcu.xp import ARRAY, SCALAR, Namespace

FUNCTIONS = ("lin", "sin", "cos", "atan", "tanh")

#: sup over x of |f''(x)| for each function, used to bound |r_d^rho rho| (Assumption 1).
_F2_SUP = {"lin": 0.0, "sin": 1.0, "cos": 1.0, "atan": 3.0 * math.sqrt(3.0) / 8.0,
           "tanh": 4.0 / (3.0 * math.sqrt(3.0))}


@dataclass(frozen=True, slots=True)
class Term:
    """One term ``a * f(b * rho + c)`` of a path axis."""

    f: str
    a: float
    b: float
    c: float = 0.0

    def __post_init__(self) -> None:
        if self.f not in FUNCTIONS:
            raise ValueError(f"unknown path function {self.f!r}; expected one of {FUNCTIONS}")


@dataclass(frozen=True, slots=True)
class Axis:
    """One coordinate of the path: ``const + sum(terms)``."""

    const: float = 0.0
    terms: tuple[Term, ...] = ()


@dataclass(frozen=True, slots=True)
class Path:
    """The path r_d(rho) = [x_d(rho), y_d(rho), z_d(rho)] in ENU metres."""

    x: Axis
    y: Axis
    z: Axis

    def axes(self) -> tuple[Axis, Axis, Axis]:
        return (self.x, self.y, self.z)

    def eval(self, rho: float, xp: Namespace = SCALAR) -> tuple[Vec3, Vec3, Vec3]:
        """(r_d, r_d^rho, r_d^rho rho) at ``rho`` (see ``path_eval``)."""
        return path_eval(self, rho, xp)


def _f012(f: str, s: float, xp: Namespace = SCALAR) -> tuple[float, float, float]:
    """Return f(s), f'(s), f''(s)."""
    if f == "sin":
        sn, cs = xp.sin(s), xp.cos(s)
        return sn, cs, -sn
    if f == "cos":
        sn, cs = xp.sin(s), xp.cos(s)
        return cs, -sn, -cs
    if f == "atan":
        q = 1.0 / (1.0 + s * s)
        return xp.atan(s), q, -2.0 * s * q * q
    if f == "tanh":
        th = xp.tanh(s)
        d = 1.0 - th * th
        return th, d, -2.0 * th * d
    return s, 1.0, 0.0  # lin


def axis_eval(axis: Axis, rho: float, xp: Namespace = SCALAR) -> tuple[float, float, float]:
    """Return (value, d/drho, d2/drho2) of one axis at ``rho``."""
    v, d1, d2 = axis.const, 0.0, 0.0
    for t in axis.terms:
        f0, f1, f2 = _f012(t.f, t.b * rho + t.c, xp)
        v += t.a * f0
        d1 += t.a * t.b * f1
        d2 += t.a * t.b * t.b * f2
    return v, d1, d2


def path_eval(path: Path, rho: float, xp: Namespace = SCALAR) -> tuple[Vec3, Vec3, Vec3]:
    """Return (r_d, r_d^rho, r_d^rho rho) at ``rho``, each an ENU 3-vector."""
    x0, x1, x2 = axis_eval(path.x, rho, xp)
    y0, y1, y2 = axis_eval(path.y, rho, xp)
    z0, z1, z2 = axis_eval(path.z, rho, xp)
    return (x0, y0, z0), (x1, y1, z1), (x2, y2, z2)


def second_derivative_bound(path: Path) -> float:
    """An upper bound on |r_d^rho rho| over all rho (Assumption 1), from sup |f''|."""
    total = 0.0
    for axis in path.axes():
        s = sum(abs(t.a) * t.b * t.b * _F2_SUP[t.f] for t in axis.terms)
        total += s * s
    return math.sqrt(total)


def axis_derivatives_array(axis: Axis, rho: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """d/drho and d2/drho2 of one axis on an array of rho (``axis_eval`` itself over the array),
    for the checks that sample a path densely."""
    _, d1, d2 = axis_eval(axis, rho, ARRAY)
    return np.broadcast_to(d1, rho.shape), np.broadcast_to(d2, rho.shape)


def min_tangent_norm(path: Path, rho_lo: float, rho_hi: float,
                     n: int = 20001) -> tuple[float, float]:
    """A certified lower bound of |r_d^rho| on [rho_lo, rho_hi], and where the sampled minimum is.

    Samples n points and subtracts the largest possible dip between samples,
    ``sup|r_d^rho rho| * h / 2``. Returns (lower_bound, rho_at_sampled_min). Vectorized: a
    start command runs it inside the firmware loop (about 1 ms for the default n).
    """
    if n < 2:
        raise ValueError(f"min_tangent_norm needs n >= 2 samples, got {n}")
    if rho_hi <= rho_lo:
        _, d1, _ = path_eval(path, rho_lo)
        return math.sqrt(d1[0] ** 2 + d1[1] ** 2 + d1[2] ** 2), rho_lo
    h = (rho_hi - rho_lo) / (n - 1)
    rho = rho_lo + np.arange(n) * h
    sq = np.zeros(n)
    for axis in path.axes():
        d1, _ = axis_derivatives_array(axis, rho)
        sq += d1 * d1
    i = int(np.argmin(sq))
    return math.sqrt(float(sq[i])) - second_derivative_bound(path) * h / 2.0, float(rho[i])
