"""Can the vehicle fly a parametric path with its speed profile within its limits? No I/O.

The maneuver flies r_d(rho) with rho' = v_s (plus the path-following correction w_s, which the
check leaves out). On the path, the desired acceleration is then, with s(t) = bias + amp
sin(omega t + phase) and s_t = ds/dt (fcu.reference.profiles):

    speed mode (v_s = s / |r_d^rho|):  a = s_t T + s^2 K,
        T = r_d^rho / |r_d^rho| (unit tangent), K = (r_d^rhorho - (r_d^rhorho . T) T) / |r_d^rho|^2
        (curvature vector, 1/m)
    rate mode (v_s = s):               a = s_t r_d^rho + s^2 r_d^rhorho

and the thrust direction and size follow from f = a + g e3 (3.2)-(3.3): the vehicle of mass m
needs the thrust u = m |f| [N], tilted atan2(|f_xy|, f_z) from vertical, and f_z must stay above
LIM_FZ_MIN (the thrust points up; theta_d of (3.3) is then within the tilt, so |theta_d| stays
below pi/2 as Assumption 3 asks). ``flyability_problem`` samples rho over [rho_lo, rho_hi]
(the firmware's PTH_CHK_SPAN around MAN_RHO0) and t over one period of s(t), takes the worst
combination (a conservative bound: not every (rho, t) pair occurs in a flight) and compares it
with LIM_TILT, LIM_THR_MAX and LIM_FZ_MIN, with the mass the firmware starts from
(m = 1 / MAN_KHAT0), as fcu.modules.navigator.mission.build_plan does for missions.

This is the feed-forward demand on the path only: the feedback that pulls the vehicle onto the
path (and the pause/continue ramps of v_s) needs more, so passing is necessary, not sufficient.
World frame ENU, SI units, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fcu.reference.path import Path, axis_derivatives_array
from fcu.reference.profiles import SpeedProfile

MAX_RHO_SAMPLES = 100_001  # the rho grid is at most this fine (about 20 ms of numpy)
T_SAMPLES = 64  # samples of one period of s(t)


@dataclass(frozen=True, slots=True)
class Demand:
    """The worst feed-forward demand found: tilt [rad], thrust [N], smallest f_z [m/s^2],
    each with the rho and t [s] where it occurs."""

    tilt: float
    tilt_at: tuple[float, float]
    thrust: float
    thrust_at: tuple[float, float]
    fz_min: float
    fz_at: tuple[float, float]


def rho_grid(path: Path, rho_lo: float, rho_hi: float) -> np.ndarray:
    """Sample points of [rho_lo, rho_hi]: at least 8 per 2 pi of the fastest term's b rho, at
    most MAX_RHO_SAMPLES, never coarser than 0.05 in rho."""
    if not rho_hi > rho_lo:
        return np.array([float(rho_lo)])
    bmax = max([abs(t.b) for ax in path.axes() for t in ax.terms] + [1e-9])
    h = min(0.05, 2.0 * math.pi / (8.0 * bmax))
    n = min(MAX_RHO_SAMPLES, max(2, int(math.ceil((rho_hi - rho_lo) / h)) + 1))
    return np.linspace(rho_lo, rho_hi, n)


def speed_samples(sp: SpeedProfile) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t [s], s, s_t) over one period of s(t) = bias + amp sin(omega t + phase) (one sample
    when s is constant)."""
    if sp.amp == 0.0 or sp.omega == 0.0:
        s0 = sp.bias + sp.amp * math.sin(sp.phase)
        return np.zeros(1), np.array([s0]), np.zeros(1)
    period = 2.0 * math.pi / abs(sp.omega)
    t = np.linspace(0.0, period, T_SAMPLES, endpoint=False)
    arg = sp.omega * t + sp.phase
    return t, sp.bias + sp.amp * np.sin(arg), sp.amp * sp.omega * np.cos(arg)


def worst_demand(path: Path, speed: SpeedProfile, rho_lo: float, rho_hi: float, g: float,
                 mass: float) -> Demand:
    """The worst feed-forward tilt, thrust and smallest f_z over rho in [rho_lo, rho_hi] and one
    period of the speed profile (module docstring). ``mass`` [kg] is the vehicle's assumed mass.
    In speed mode the caller has checked that |r_d^rho| stays away from zero."""
    rho = rho_grid(path, rho_lo, rho_hi)
    d = [axis_derivatives_array(ax, rho) for ax in path.axes()]
    r1 = np.stack([x[0] for x in d])  # 3 x n
    r2 = np.stack([x[1] for x in d])
    if speed.mode == "speed":
        n = np.sqrt((r1 * r1).sum(axis=0))
        n = np.where(n > 0.0, n, np.inf)  # a vanishing tangent is path_problem's to report
        T = r1 / n
        A = (r2 - (r2 * T).sum(axis=0) * T) / (n * n)  # curvature vector K
        B = T
    else:
        A, B = r2, r1
    ts, ss, sts = speed_samples(speed)
    worst_tilt, worst_u, worst_fz = -1.0, -1.0, math.inf
    at_tilt = at_u = at_fz = (float(rho[0]), 0.0)
    for t, s, s_t in zip(ts, ss, sts):
        f = s * s * A + s_t * B
        f[2] += g
        fh = np.hypot(f[0], f[1])
        tilt = np.arctan2(fh, f[2])  # > pi/2 when f points down
        u = mass * np.sqrt(fh * fh + f[2] * f[2])
        i, j, k = int(np.argmax(tilt)), int(np.argmax(u)), int(np.argmin(f[2]))
        if tilt[i] > worst_tilt:
            worst_tilt, at_tilt = float(tilt[i]), (float(rho[i]), float(t))
        if u[j] > worst_u:
            worst_u, at_u = float(u[j]), (float(rho[j]), float(t))
        if f[2][k] < worst_fz:
            worst_fz, at_fz = float(f[2][k]), (float(rho[k]), float(t))
    return Demand(worst_tilt, at_tilt, worst_u, at_u, worst_fz, at_fz)


def flyability_problem(path: Path, speed: SpeedProfile, rho_lo: float, rho_hi: float, g: float,
                       mass: float, tilt_max: float, thrust_max: float,
                       fz_min: float) -> str | None:
    """Why the path with its speed profile cannot be flown within the limits (tilt_max [rad],
    thrust_max [N], fz_min [m/s^2], with ``mass`` [kg]), naming the limit, the demand and where
    (rho, t); None if the feed-forward demand stays within them (module docstring)."""
    d = worst_demand(path, speed, rho_lo, rho_hi, g, mass)
    if not (math.isfinite(d.tilt) and math.isfinite(d.thrust) and math.isfinite(d.fz_min)):
        return "the path's acceleration demand is not finite"
    if d.fz_min < fz_min:
        rho, t = d.fz_at
        return (f"the path needs a downward acceleration beyond gravity (mu_dz + g = "
                f"{d.fz_min:.3g} m/s^2 < LIM_FZ_MIN = {fz_min:g}) near rho = {rho:.4g}, "
                f"t = {t:.3g} s: slow down or smooth the path")
    if d.tilt > tilt_max:
        rho, t = d.tilt_at
        return (f"the path needs a tilt of {math.degrees(d.tilt):.3g} deg near rho = "
                f"{rho:.4g}, t = {t:.3g} s, more than LIM_TILT = {math.degrees(tilt_max):.3g} "
                "deg: slow down or smooth the path")
    if d.thrust > thrust_max:
        rho, t = d.thrust_at
        return (f"the path needs about {d.thrust:.3g} N of thrust near rho = {rho:.4g}, t = "
                f"{t:.3g} s (mass 1/MAN_KHAT0 = {mass:.3g} kg), more than LIM_THR_MAX = "
                f"{thrust_max:g} N: slow down or smooth the path")
    return None
