"""Control allocation for multirotors, as PX4's control allocator does it: the controller's
wrench (thrust u [N], body torque tau [N m], FLU) -> rotor thrusts -> normalized motor commands.
Pure functions and records; no I/O.

Effectiveness (PX4's ActuatorEffectivenessRotors, written in FLU here). Rotor i sits at
(x_i, y_i) [m] in the body frame (FLU: x forward, y left), pushes T_i = CT_i f_i [N] along body
+z, f_i in [0, 1] its thrust fraction, CT_i [N] its thrust at full command (PX4's CA_ROTORn_CT),
and turns the body about +z with km_i T_i [N m] (km_i [m]; PX4's CA_ROTORn_KM is the FRD
coefficient, positive for a counter-clockwise rotor, so km_i = -KM_i):

    [tau_x, tau_y, tau_z, u]^T = B f,    B[:, i] = CT_i [y_i, -x_i, km_i, 1]^T

The mix is the pseudo-inverse M = B^+ (n x 4), its columns normalized as PX4 normalizes them
(roll and pitch by one scale sqrt(|col|^2 / (nonzero / 2)), yaw by its largest entry, thrust by
the mean of its nonzero magnitudes), the control scaled inversely, so ``M_norm c_norm = M w``.

Saturation, PX4's ControlAllocationSequentialDesaturation with MC_AIRMODE = 0 (airmode off):

1. mix roll, pitch and thrust (no yaw); desaturate along the thrust column, only ever reducing
   thrust; then along the roll column, then along the pitch column;
2. add yaw; desaturate along the yaw column against limits raised by 15 % of the range
   (MINIMUM_YAW_MARGIN: some yaw authority at full thrust); then reduce thrust only;
3. clip every fraction to [0, 1].

So collective thrust is never raised to make room, roll and pitch keep their authority before
yaw, and yaw is given up first. PX4 runs this with the thrust axis THRUST_Z of FRD, negative
up; here the thrust column is handed to the desaturation negated, so PX4's ``increase_only`` on
THRUST_Z keeps its meaning (reduce the thrust only) line for line.

Thrust curve (PX4's THR_MDL_FAC, the motors' output function): f = a c^2 + (1 - a) c, solved
for the command c in [0, 1]; a = 1 when thrust goes as the square of a command proportional to
rotor speed (RotorPy's PX4Multirotor and this project's rotor plant), a = 0 when the command is
the thrust fraction itself.

What was given up is reported per axis by comparing the wrench the clipped thrusts produce with
the one asked for (``SAT_CA_THRUST``, ``SAT_CA_ROLL_PITCH``, ``SAT_CA_YAW``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

MINIMUM_YAW_MARGIN = 0.15  # PX4: yaw may push the actuators 15 % of their range past the top
WEAK_EFFECTIVENESS = 0.2  # PX4: actuators with a smaller normalized mix entry do not desaturate
RANK_TOLERANCE = 1e-9  # a singular value below this (relative) means the axes are dependent
SAT_TOLERANCE = 1e-6  # [N] / [N m]: an axis given up by more than this is reported saturated

SAT_CA_THRUST = 1 << 0  # collective thrust below (or above) what was asked
SAT_CA_ROLL_PITCH = 1 << 1  # roll or pitch torque given up
SAT_CA_YAW = 1 << 2  # yaw torque given up

ROLL, PITCH, YAW, THRUST = range(4)  # the control axes, in PX4's order (thrust last here)


class AllocationError(ValueError):
    """The rotor geometry cannot produce the four controls independently."""


@dataclass(frozen=True, slots=True)
class Rotor:
    """One rotor: position x, y [m] (body FLU), yaw moment per newton of thrust km [m] about
    body +z (FLU), thrust ct [N] at full command."""

    x: float
    y: float
    km: float
    ct: float


@dataclass(frozen=True, slots=True)
class Mixer:
    """A rotor set's allocation: ``effectiveness`` B (4 rows: tau_x, tau_y, tau_z, u; one
    column per rotor), the normalized mix (one row per rotor; columns roll, pitch, yaw,
    thrust), the control normalization ``scale`` and the thrust curve factor."""

    rotors: tuple[Rotor, ...]
    effectiveness: tuple[tuple[float, ...], ...]
    mix: tuple[tuple[float, float, float, float], ...]
    scale: tuple[float, float, float, float]
    thr_mdl_fac: float

    @property
    def count(self) -> int:
        return len(self.rotors)


@dataclass(frozen=True, slots=True)
class Allocation:
    """One allocation: thrust fractions f in [0, 1], motor commands c in [0, 1] (after the
    thrust curve), the wrench the motors give (u [N], tau [N m] FLU) and the SAT_CA_* bits of
    the axes given up."""

    fractions: tuple[float, ...]
    commands: tuple[float, ...]
    u: float
    tau: tuple[float, float, float]
    sat: int


def effectiveness(rotors: Sequence[Rotor]) -> np.ndarray:
    """B (4 x n): body torque (FLU) and collective thrust per unit thrust fraction."""
    return np.array([[r.ct * r.y for r in rotors], [-r.ct * r.x for r in rotors],
                     [r.ct * r.km for r in rotors], [r.ct for r in rotors]], dtype=float)


def _normalization(mix: np.ndarray) -> tuple[float, float, float, float]:
    """PX4's updateControlAllocationMatrixScale for (roll, pitch, yaw, thrust) columns."""
    def rp_scale(col: np.ndarray) -> float:
        nonzero = int(np.sum(np.abs(col) > 1e-3 * max(1e-12, float(np.abs(col).max()))))
        return math.sqrt(float(col @ col) / (nonzero / 2.0)) if nonzero else 1.0

    rp = max(rp_scale(mix[:, ROLL]), rp_scale(mix[:, PITCH]))
    yaw = float(mix[:, YAW].max())
    thrust = np.abs(mix[:, THRUST])
    used = thrust[thrust > 0.0]
    return rp, rp, (yaw if yaw > 0.0 else 1.0), float(used.mean()) if used.size else 1.0


def make_mixer(rotors: Sequence[Rotor], thr_mdl_fac: float = 1.0) -> Mixer:
    """The mixer of a rotor set; AllocationError if roll, pitch, yaw and thrust cannot be
    produced independently (B of rank below 4), or a rotor has no thrust."""
    rotors = tuple(rotors)
    if len(rotors) < 4:
        raise AllocationError(f"{len(rotors)} rotors cannot produce roll, pitch, yaw and thrust "
                              "independently (at least 4 are needed)")
    if any(not r.ct > 0.0 for r in rotors):
        raise AllocationError("every rotor needs a positive thrust coefficient CT")
    if not 0.0 <= thr_mdl_fac <= 1.0:
        raise AllocationError(f"the thrust curve factor must be within [0, 1], got {thr_mdl_fac}")
    B = effectiveness(rotors)
    sv = np.linalg.svd(B / np.abs(B).max(axis=1, keepdims=True).clip(1e-300), compute_uv=False)
    if sv[-1] < RANK_TOLERANCE * sv[0]:
        raise AllocationError("the rotor geometry cannot produce roll, pitch, yaw and thrust "
                              "independently (its effectiveness matrix has rank below 4)")
    mix = np.linalg.pinv(B)
    scale = _normalization(mix)
    norm = mix / np.array(scale)
    norm[np.abs(norm) < 1e-3] = 0.0  # PX4 zeroes the small entries of the normalized mix
    return Mixer(rotors, tuple(tuple(map(float, row)) for row in B),
                 tuple((float(a), float(b), float(c), float(d)) for a, b, c, d in norm),
                 scale, float(thr_mdl_fac))


def _gain(d: Sequence[float], f: Sequence[float], lo: float, hi: float) -> float:
    """PX4's computeDesaturationGain: the step along ``d`` that reduces the saturation of ``f``
    against [lo, hi] as much as possible (k_min + k_max over the saturated actuators)."""
    k_min = k_max = 0.0
    for di, fi in zip(d, f):
        if abs(di) < WEAK_EFFECTIVENESS:
            continue
        if fi < lo:
            k = (lo - fi) / di
            k_min, k_max = min(k_min, k), max(k_max, k)
        if fi > hi:
            k = (hi - fi) / di
            k_min, k_max = min(k_min, k), max(k_max, k)
    return k_min + k_max


def _desaturate(f: list[float], d: Sequence[float], lo: float, hi: float,
                increase_only: bool = False) -> None:
    """PX4's desaturateActuators (in place): one step along ``d``, then half a second one."""
    gain = _gain(d, f, lo, hi)
    if increase_only and gain < 0.0:
        return
    for i, di in enumerate(d):
        f[i] += gain * di
    gain = 0.5 * _gain(d, f, lo, hi)
    for i, di in enumerate(d):
        f[i] += gain * di


def thrust_curve_command(fraction: float, fac: float) -> float:
    """The command c in [0, 1] that gives the thrust fraction ``fraction`` on the curve
    f = fac c^2 + (1 - fac) c (PX4's THR_MDL_FAC, FunctionMotors::updateValues)."""
    if fraction <= 0.0:
        return 0.0
    if fraction >= 1.0:
        return 1.0
    b = 1.0 - fac
    # PX4's -b/(2a) + sqrt(b^2/(4a^2) + f/a), rationalized: no cancellation for a small a, and
    # a = 0 (c = f) needs no case of its own
    return min(2.0 * fraction / (b + math.sqrt(b * b + 4.0 * fac * fraction)), 1.0)


def produced(mixer: Mixer, fractions: Sequence[float]) -> tuple[float, float, float, float]:
    """(tau_x, tau_y, tau_z [N m] FLU, u [N]) that thrust fractions produce: B f."""
    B = mixer.effectiveness
    return (sum(b * f for b, f in zip(B[0], fractions)),
            sum(b * f for b, f in zip(B[1], fractions)),
            sum(b * f for b, f in zip(B[2], fractions)),
            sum(b * f for b, f in zip(B[3], fractions)))


def allocate(mixer: Mixer, u: float, tau: Sequence[float]) -> Allocation:
    """Allocate thrust u [N] and body torque tau [N m] (FLU) to the rotors (see the module
    docstring for the steps)."""
    s = mixer.scale
    c_roll, c_pitch, c_yaw, c_thrust = tau[0] * s[0], tau[1] * s[1], tau[2] * s[2], u * s[3]
    mix = mixer.mix
    f = [m[ROLL] * c_roll + m[PITCH] * c_pitch + m[THRUST] * c_thrust for m in mix]
    thrust_z = [-m[THRUST] for m in mix]  # PX4's THRUST_Z column: FRD, negative up
    _desaturate(f, thrust_z, 0.0, 1.0, increase_only=True)  # only reduce thrust
    _desaturate(f, [m[ROLL] for m in mix], 0.0, 1.0)
    _desaturate(f, [m[PITCH] for m in mix], 0.0, 1.0)
    yaw = [m[YAW] for m in mix]
    for i, y in enumerate(yaw):
        f[i] += y * c_yaw
    _desaturate(f, yaw, 0.0, 1.0 + MINIMUM_YAW_MARGIN)
    _desaturate(f, thrust_z, 0.0, 1.0, increase_only=True)
    f = [0.0 if x < 0.0 else 1.0 if x > 1.0 else x for x in f]
    tx, ty, tz, uu = produced(mixer, f)
    sat = 0
    if abs(uu - u) > SAT_TOLERANCE:
        sat |= SAT_CA_THRUST
    if abs(tx - tau[0]) > SAT_TOLERANCE or abs(ty - tau[1]) > SAT_TOLERANCE:
        sat |= SAT_CA_ROLL_PITCH
    if abs(tz - tau[2]) > SAT_TOLERANCE:
        sat |= SAT_CA_YAW
    fac = mixer.thr_mdl_fac
    return Allocation(tuple(f), tuple(thrust_curve_command(x, fac) for x in f), uu,
                      (tx, ty, tz), sat)


def quad_x(d: float = 0.17, km: float = 0.05, ct: float = 15.0) -> tuple[Rotor, ...]:
    """PX4's quad-X (FLU positions at |x| = |y| = d [m]): rotor 0 front right and rotor 1 rear
    left turn counter-clockwise (km = -KM = -``km``), rotor 2 front left and rotor 3 rear right
    clockwise; thrust ``ct`` [N] each at full command."""
    return (Rotor(d, -d, -km, ct), Rotor(-d, d, -km, ct), Rotor(d, d, km, ct),
            Rotor(-d, -d, km, ct))
