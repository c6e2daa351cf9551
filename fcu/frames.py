"""Frame conversions between the paper's frames and MAVLink's frames.

This is the single place where frame conventions are translated. Everything else in the
project should call these helpers instead of shuffling signs and axes by hand.

Frames
------
* Paper (controller / dynamics):
    - world **ENU**: x east, y north, z up
    - body **FLU**: x forward, y left, z up
* MAVLink / PX4:
    - world **NED**: x north, y east, z down
    - body **FRD**: x forward, y right, z down

Attitude conventions
--------------------
* Euler angles ``eta = (phi, theta, psi)`` [rad] are roll, pitch, yaw in the ZYX convention:
  the body->world rotation is ``R = Rz(psi) @ Ry(theta) @ Rx(phi)``. The paper uses it for
  body FLU -> world ENU; MAVLink uses the same convention for body FRD -> world NED.
* Quaternions are Hamilton, scalar first ``(w, x, y, z)`` (MAVLink order), and rotate body
  vectors into the world frame: ``v_world = q ⊗ (0, v_body) ⊗ q*``.
* :func:`quat_from_euler`, :func:`euler_from_quat`, :func:`rotation_matrix` and
  :func:`quat_to_rotation_matrix` are frame-agnostic: they implement the ZYX convention and
  are valid for either frame pair, as long as inputs and outputs refer to the same pair.

Derivation of the attitude conversion
-------------------------------------
With ``T = [[0,1,0],[1,0,0],[0,0,-1]]`` (ENU coordinates -> NED coordinates) and
``B = diag(1,-1,-1)`` (FRD coordinates -> FLU coordinates, equal to its own inverse)::

    R_ned_frd = T @ R_enu_flu @ B

``T = Rx(pi) Rz(-pi/2)`` and ``B = Rx(pi)``; using ``Rx(pi) Rz(a) = Rz(-a) Rx(pi)`` and
``Rx(pi) Ry(b) = Ry(-b) Rx(pi)`` gives ``R_ned_frd = Rz(pi/2 - psi) Ry(-theta) Rx(phi)``, i.e.
``phi_ned = phi``, ``theta_ned = -theta``, ``psi_ned = pi/2 - psi``. Physically: a positive
ENU/FLU pitch (about body y = left) pitches the nose *down*; a positive NED/FRD pitch (about
body y = right) pitches the nose *up*. Both maps are involutions.

All functions use plain floats and tuples (``math`` only) because they sit on the hot path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from fcu.control.kinematics import rotation

__all__ = [
    "Mat3",
    "Q_ENU_TO_NED",
    "Q_FLU_TO_FRD",
    "Quat",
    "Vec3",
    "enu_to_ned",
    "euler_enu_to_ned",
    "euler_from_quat",
    "euler_ned_to_enu",
    "flu_to_frd",
    "frd_to_flu",
    "ned_to_enu",
    "quat_conjugate",
    "quat_enu_flu_to_ned_frd",
    "quat_from_euler",
    "quat_multiply",
    "quat_ned_frd_to_enu_flu",
    "quat_normalize",
    "quat_to_rotation_matrix",
    "rotation_matrix",
    "wrap_pi",
]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi
_SQRT1_2 = math.sqrt(0.5)
# Below this cos(theta) euler_from_quat treats the attitude as gimbal locked. Chosen where the
# error of fixing phi = 0 (~cos(theta)) equals the atan2 round-off error (~1e-16/cos(theta)).
_GIMBAL_COS = 1e-8

# q_T: rotation taking ENU axes to NED axes (pi about (1, 1, 0)/sqrt(2), matrix T above).
Q_ENU_TO_NED: Quat = (0.0, _SQRT1_2, _SQRT1_2, 0.0)
# q_B: rotation between FLU and FRD body axes (pi about body x, matrix B above).
Q_FLU_TO_FRD: Quat = (0.0, 1.0, 0.0, 0.0)


# --------------------------------------------------------------------------------------------
# Angles
# --------------------------------------------------------------------------------------------


def wrap_pi(angle: float) -> float:
    """Wrap an angle [rad] to the half-open interval (-pi, pi].

    Frame independent. ``wrap_pi(pi) == wrap_pi(-pi) == pi``.
    """
    r = math.remainder(angle, _TWO_PI)  # exact, in [-pi, pi]
    if r <= -math.pi:
        r += _TWO_PI
    return r


# --------------------------------------------------------------------------------------------
# Vectors
# --------------------------------------------------------------------------------------------


def enu_to_ned(v: Sequence[float]) -> Vec3:
    """Convert a world 3-vector from ENU (east, north, up) to NED (north, east, down).

    Works for any world-frame vector (position [m], velocity [m/s], acceleration [m/s^2],
    force [N], ...): ``(x, y, z)_ned = (y_enu, x_enu, -z_enu)``. Units are preserved.
    """
    x, y, z = v
    return (float(y), float(x), -float(z))


def ned_to_enu(v: Sequence[float]) -> Vec3:
    """Convert a world 3-vector from NED (north, east, down) to ENU (east, north, up).

    Inverse of :func:`enu_to_ned` (the map is an involution):
    ``(x, y, z)_enu = (y_ned, x_ned, -z_ned)``. Units are preserved.
    """
    x, y, z = v
    return (float(y), float(x), -float(z))


def flu_to_frd(v: Sequence[float]) -> Vec3:
    """Convert a body 3-vector from FLU (forward, left, up) to FRD (forward, right, down).

    Works for any body-frame vector (angular rate [rad/s], torque [N m], specific force
    [m/s^2], ...): ``(x, y, z)_frd = (x_flu, -y_flu, -z_flu)``. Units are preserved.
    """
    x, y, z = v
    return (float(x), -float(y), -float(z))


def frd_to_flu(v: Sequence[float]) -> Vec3:
    """Convert a body 3-vector from FRD (forward, right, down) to FLU (forward, left, up).

    Inverse of :func:`flu_to_frd` (the map is an involution):
    ``(x, y, z)_flu = (x_frd, -y_frd, -z_frd)``. Units are preserved.
    """
    x, y, z = v
    return (float(x), -float(y), -float(z))


# --------------------------------------------------------------------------------------------
# Euler angles and rotation matrices
# --------------------------------------------------------------------------------------------


def rotation_matrix(phi: float, theta: float, psi: float) -> Mat3:
    """The paper's R(eta) = Rz(psi) Ry(theta) Rx(phi), body (FLU) to world (ENU); the same
    formula maps FRD to NED for MAVLink's Euler angles."""
    return rotation(phi, theta, psi)


def euler_enu_to_ned(phi: float, theta: float, psi: float) -> Vec3:
    """Convert ZYX Euler angles [rad] of an FLU->ENU attitude to those of FRD->NED.

    Same physical attitude, other frame pair: ``(phi, -theta, wrap_pi(pi/2 - psi))``; ``phi``
    is also wrapped to (-pi, pi]. Note the pitch sign flip: positive ENU/FLU pitch is nose
    down, positive NED/FRD pitch is nose up. Yaw: ENU yaw is counter-clockwise from east,
    NED yaw is clockwise from north.
    """
    return (wrap_pi(phi), -theta, wrap_pi(_HALF_PI - psi))


def euler_ned_to_enu(phi: float, theta: float, psi: float) -> Vec3:
    """Convert ZYX Euler angles [rad] of an FRD->NED attitude to those of FLU->ENU.

    Inverse of :func:`euler_enu_to_ned` (same formula, the map is an involution):
    ``(phi, -theta, wrap_pi(pi/2 - psi))`` with ``phi`` wrapped to (-pi, pi].
    """
    return (wrap_pi(phi), -theta, wrap_pi(_HALF_PI - psi))


# --------------------------------------------------------------------------------------------
# Quaternions (w, x, y, z), Hamilton, body->world
# --------------------------------------------------------------------------------------------


def _canonical(w: float, x: float, y: float, z: float) -> Quat:
    """Normalize and pick the sign with ``w >= 0`` (ties broken on x, then y, then z)."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n == 0.0 or not math.isfinite(n):
        raise ValueError(f"cannot normalize quaternion {(w, x, y, z)!r}")
    if w < 0.0 or (w == 0.0 and (x < 0.0 or (x == 0.0 and (y < 0.0 or (y == 0.0 and z < 0.0))))):
        n = -n
    # ``+ 0.0`` turns any -0.0 into 0.0 so canonical values compare/print cleanly.
    return (w / n + 0.0, x / n + 0.0, y / n + 0.0, z / n + 0.0)


def quat_normalize(q: Sequence[float]) -> Quat:
    """Return the unit quaternion ``(w, x, y, z)`` for ``q``, canonicalized to ``w >= 0``.

    Frame independent. Raises ``ValueError`` for a zero or non-finite quaternion.
    """
    w, x, y, z = q
    return _canonical(float(w), float(x), float(y), float(z))


def quat_conjugate(q: Sequence[float]) -> Quat:
    """Conjugate ``(w, -x, -y, -z)``; for a unit quaternion this is the inverse rotation."""
    w, x, y, z = q
    return (float(w), -float(x), -float(y), -float(z))


def quat_multiply(a: Sequence[float], b: Sequence[float]) -> Quat:
    """Hamilton product ``a ⊗ b`` of quaternions in ``(w, x, y, z)`` order (not normalized).

    As rotations, ``a ⊗ b`` applies ``b`` first, then ``a`` (like ``R_a @ R_b``).
    """
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_from_euler(phi: float, theta: float, psi: float) -> Quat:
    """Body->world unit quaternion ``(w, x, y, z)`` from ZYX Euler angles [rad].

    ``q = qz(psi) ⊗ qy(theta) ⊗ qx(phi)``, matching :func:`rotation_matrix`. Frame agnostic
    (use ENU/FLU angles for an ENU/FLU quaternion, NED/FRD angles for NED/FRD). Canonical
    sign ``w >= 0``.
    """
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return _canonical(
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_from_quat(q: Sequence[float]) -> Vec3:
    """ZYX Euler angles ``(phi, theta, psi)`` [rad] from a body->world quaternion ``(w,x,y,z)``.

    Frame agnostic, inverse of :func:`quat_from_euler`. ``q`` need not be normalized (the
    formulas are scale invariant). ``phi, psi`` in (-pi, pi], ``theta`` in [-pi/2, pi/2]; the
    ``asin`` argument is clamped to [-1, 1]. At gimbal lock (``cos(theta) < 1e-8``) only
    ``phi - psi`` (theta = pi/2) or ``phi + psi`` (theta = -pi/2) is determined; then
    ``phi = 0`` is returned and ``psi`` carries the whole heading.
    """
    w, x, y, z = q
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    n2 = ww + xx + yy + zz
    if n2 == 0.0 or not math.isfinite(n2):
        raise ValueError(f"invalid quaternion {tuple(q)!r}")
    s = 2.0 * (w * y - x * z) / n2  # sin(theta) = -R[2][0]
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    theta = math.asin(s)
    r21 = 2.0 * (w * x + y * z)  # n2 * cos(theta) * sin(phi)
    r22 = ww - xx - yy + zz  # n2 * cos(theta) * cos(phi)
    if r21 * r21 + r22 * r22 <= (_GIMBAL_COS * n2) ** 2:
        # Gimbal lock: the atan2 arguments for phi and psi all vanish and only phi -/+ psi is
        # defined. Set phi = 0; then for theta = +-pi/2: R[0][1] = -sin(psi), R[1][1] = cos(psi).
        psi = math.atan2(2.0 * (w * z - x * y), ww - xx + yy - zz)
        return (0.0, theta, wrap_pi(psi))
    phi = math.atan2(r21, r22)
    psi = math.atan2(2.0 * (w * z + x * y), ww + xx - yy - zz)
    return (wrap_pi(phi), theta, wrap_pi(psi))


def quat_to_rotation_matrix(q: Sequence[float]) -> Mat3:
    """Body->world rotation matrix (row-major tuple of tuples) of quaternion ``(w, x, y, z)``.

    Frame agnostic; ``q`` is normalized first. Equals :func:`rotation_matrix` of
    :func:`euler_from_quat`.
    """
    w, x, y, z = quat_normalize(q)
    return (
        (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)),
        (2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)),
        (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)),
    )


def quat_enu_flu_to_ned_frd(q: Sequence[float]) -> Quat:
    """Convert a body FLU -> world ENU quaternion ``(w,x,y,z)`` to body FRD -> world NED.

    Same physical attitude: ``q_ned = q_T ⊗ q_enu ⊗ q_B`` with ``q_T`` = :data:`Q_ENU_TO_NED`
    and ``q_B`` = :data:`Q_FLU_TO_FRD`, expanded in closed form to
    ``sqrt(1/2) * (w + z, x + y, x - y, w - z)``. Output is normalized with ``w >= 0``.
    """
    w, x, y, z = q
    return _canonical(w + z, x + y, x - y, w - z)


def quat_ned_frd_to_enu_flu(q: Sequence[float]) -> Quat:
    """Convert a body FRD -> world NED quaternion ``(w,x,y,z)`` to body FLU -> world ENU.

    Inverse of :func:`quat_enu_flu_to_ned_frd`; ``q_T`` and ``q_B`` are half-turns, so their
    inverses equal themselves up to sign and the same closed form applies:
    ``sqrt(1/2) * (w + z, x + y, x - y, w - z)``. Output is normalized with ``w >= 0``.
    """
    w, x, y, z = q
    return _canonical(w + z, x + y, x - y, w - z)


# -- geodetic <-> local ENU (missions from ground stations that speak latitude/longitude) ------
EARTH_RADIUS_M = 6378137.0  # WGS-84 equatorial radius


def geodetic_to_enu(lat_deg: float, lon_deg: float, alt_m: float, lat0_deg: float,
                    lon0_deg: float, alt0_m: float) -> Vec3:
    """Latitude/longitude [deg] and altitude [m] to ENU metres about a home point.

    A local tangent plane (equirectangular) approximation, as PX4's map_projection uses for
    short ranges: exact at home, about 1e-6 relative error per km. Altitude up = alt - alt0.
    The longitude difference is wrapped to [-180, 180) degrees, so a point just across the
    antimeridian from home is near it, not most of the way round the Earth.
    """
    k = math.pi / 180.0 * EARTH_RADIUS_M
    north = (lat_deg - lat0_deg) * k
    dlon = (lon_deg - lon0_deg + 180.0) % 360.0 - 180.0
    east = dlon * k * math.cos(math.radians(lat0_deg))
    return (east, north, alt_m - alt0_m)


def enu_to_geodetic(e: float, n: float, u: float, lat0_deg: float, lon0_deg: float,
                    alt0_m: float) -> Vec3:
    """The inverse of ``geodetic_to_enu``: (lat [deg], lon [deg] wrapped to [-180, 180),
    alt [m])."""
    k = math.pi / 180.0 * EARTH_RADIUS_M
    lon = lon0_deg + e / (k * math.cos(math.radians(lat0_deg)))
    return (lat0_deg + n / k, (lon + 180.0) % 360.0 - 180.0, alt0_m + u)
