"""Tests for fcu.frames: ENU/FLU (paper) <-> NED/FRD (MAVLink) conversions.

Everything is checked against explicit matrices (T, B, elementary rotations) built here,
independently of the module, and against physical statements (where does the nose point).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fcu import frames as fr

TOL = 1e-9
HALF_PI = 0.5 * math.pi

# --------------------------------------------------------------------------------------------
# Independent reference helpers (plain Python, no dependency on the module under test)
# --------------------------------------------------------------------------------------------

Mat = Sequence[Sequence[float]]

T = ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0))  # ENU coords -> NED coords
B = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))  # FRD coords -> FLU coords


def matmul(a: Mat, b: Mat) -> tuple[tuple[float, ...], ...]:
    return tuple(
        tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)) for i in range(3)
    )


def matvec(a: Mat, v: Sequence[float]) -> tuple[float, ...]:
    return tuple(sum(a[i][k] * v[k] for k in range(3)) for i in range(3))


def transpose(a: Mat) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(a[j][i] for j in range(3)) for i in range(3))


def column(a: Mat, j: int) -> tuple[float, ...]:
    return tuple(a[i][j] for i in range(3))


def rx(a: float) -> Mat:
    c, s = math.cos(a), math.sin(a)
    return ((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c))


def ry(a: float) -> Mat:
    c, s = math.cos(a), math.sin(a)
    return ((c, 0.0, s), (0.0, 1.0, 0.0), (-s, 0.0, c))


def rz(a: float) -> Mat:
    c, s = math.cos(a), math.sin(a)
    return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


def r_zyx(phi: float, theta: float, psi: float) -> Mat:
    return matmul(rz(psi), matmul(ry(theta), rx(phi)))


def assert_vec_close(a: Sequence[float], b: Sequence[float], tol: float = TOL) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert abs(x - y) <= tol, f"{a} != {b}"


def assert_mat_close(a: Mat, b: Mat, tol: float = TOL) -> None:
    for ra, rb in zip(a, b, strict=True):
        assert_vec_close(ra, rb, tol)


def angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2.0 * math.pi))


def assert_angles_close(a: Sequence[float], b: Sequence[float], tol: float = TOL) -> None:
    for x, y in zip(a, b, strict=True):
        assert angle_diff(x, y) <= tol, f"{a} != {b}"


def assert_quat_same_rotation(p: Sequence[float], q: Sequence[float], tol: float = TOL) -> None:
    """Quaternions equal up to the double cover sign."""
    d_plus = max(abs(x - y) for x, y in zip(p, q, strict=True))
    d_minus = max(abs(x + y) for x, y in zip(p, q, strict=True))
    assert min(d_plus, d_minus) <= tol, f"{p} != +-{q}"


def assert_canonical(q: Sequence[float]) -> None:
    assert len(q) == 4
    assert abs(math.sqrt(sum(c * c for c in q)) - 1.0) <= 1e-12
    assert q[0] >= 0.0


def h_matrix(phi: float, theta: float) -> Mat:
    """ZYX kinematics: eta_dot = H(eta) @ omega_body (valid for either frame pair)."""
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, tth = math.cos(theta), math.tan(theta)
    return (
        (1.0, sphi * tth, cphi * tth),
        (0.0, cphi, -sphi),
        (0.0, sphi / cth, cphi / cth),
    )


# --------------------------------------------------------------------------------------------
# Strategies
# --------------------------------------------------------------------------------------------

angle = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
pitch = st.floats(min_value=-(HALF_PI - 1e-3), max_value=HALF_PI - 1e-3, allow_nan=False)
euler = st.tuples(angle, pitch, angle)
comp = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
vec3 = st.tuples(comp, comp, comp)
unit_comp = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False)
quat = st.tuples(unit_comp, unit_comp, unit_comp, unit_comp).filter(
    lambda q: sum(c * c for c in q) > 1e-2
)

FAST = settings(max_examples=100, deadline=None)


# --------------------------------------------------------------------------------------------
# wrap_pi
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("a", "expected"),
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3.0 * math.pi, math.pi),
        (-3.0 * math.pi, math.pi),
        (2.0 * math.pi, 0.0),
        (HALF_PI + 2.0 * math.pi, HALF_PI),
        (-HALF_PI - 4.0 * math.pi, -HALF_PI),
    ],
)
def test_wrap_pi_known(a: float, expected: float) -> None:
    assert fr.wrap_pi(a) == pytest.approx(expected, abs=1e-12)


@FAST
@given(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False))
def test_wrap_pi_range_and_equivalence(a: float) -> None:
    w = fr.wrap_pi(a)
    assert -math.pi < w <= math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)
    assert fr.wrap_pi(w) == w


# --------------------------------------------------------------------------------------------
# Vectors
# --------------------------------------------------------------------------------------------


def test_vector_known_values() -> None:
    # 1 m east, 2 m north, 3 m up -> 2 m north, 1 m east, -3 m down.
    assert fr.enu_to_ned((1.0, 2.0, 3.0)) == (2.0, 1.0, -3.0)
    assert fr.ned_to_enu((2.0, 1.0, -3.0)) == (1.0, 2.0, 3.0)
    # Body: roll rate about forward unchanged, left/up components flip.
    assert fr.flu_to_frd((0.1, 0.2, 0.3)) == (0.1, -0.2, -0.3)
    assert fr.frd_to_flu((0.1, -0.2, -0.3)) == (0.1, 0.2, 0.3)
    # Accepts any 3-sequence, always returns a tuple of floats.
    out = fr.enu_to_ned([1, 2, 3])
    assert out == (2.0, 1.0, -3.0)
    assert isinstance(out, tuple)
    assert all(isinstance(c, float) for c in out)


@FAST
@given(vec3)
def test_vector_conversions_match_matrices_and_round_trip(v: tuple[float, float, float]) -> None:
    assert_vec_close(fr.enu_to_ned(v), matvec(T, v), 0.0)
    assert_vec_close(fr.ned_to_enu(v), matvec(transpose(T), v), 0.0)
    assert_vec_close(fr.frd_to_flu(v), matvec(B, v), 0.0)
    assert_vec_close(fr.flu_to_frd(v), matvec(transpose(B), v), 0.0)
    assert fr.ned_to_enu(fr.enu_to_ned(v)) == v
    assert fr.enu_to_ned(fr.ned_to_enu(v)) == v
    assert fr.frd_to_flu(fr.flu_to_frd(v)) == v
    assert fr.flu_to_frd(fr.frd_to_flu(v)) == v


# --------------------------------------------------------------------------------------------
# Rotation matrix
# --------------------------------------------------------------------------------------------


@FAST
@given(euler)
def test_rotation_matrix_is_zyx_product(eta: tuple[float, float, float]) -> None:
    r = fr.rotation_matrix(*eta)
    assert_mat_close(r, r_zyx(*eta))
    assert_mat_close(matmul(r, transpose(r)), ((1, 0, 0), (0, 1, 0), (0, 0, 1)))


def test_rotation_matrix_paper_entries() -> None:
    phi, theta, psi = 0.3, -0.7, 2.1
    c, s = math.cos, math.sin
    paper = (
        (
            c(theta) * c(psi),
            s(phi) * s(theta) * c(psi) - c(phi) * s(psi),
            c(phi) * s(theta) * c(psi) + s(phi) * s(psi),
        ),
        (
            c(theta) * s(psi),
            s(phi) * s(theta) * s(psi) + c(phi) * c(psi),
            c(phi) * s(theta) * s(psi) - s(phi) * c(psi),
        ),
        (-s(theta), s(phi) * c(theta), c(phi) * c(theta)),
    )
    assert_mat_close(fr.rotation_matrix(phi, theta, psi), paper, 1e-15)


# --------------------------------------------------------------------------------------------
# Euler conversion: known physical attitudes
# --------------------------------------------------------------------------------------------


def test_yaw_facing_north() -> None:
    # ENU yaw 90 deg: nose points north; in NED that is yaw 0.
    eta_ned = fr.euler_enu_to_ned(0.0, 0.0, HALF_PI)
    assert_angles_close(eta_ned, (0.0, 0.0, 0.0))
    nose_enu = column(fr.rotation_matrix(0.0, 0.0, HALF_PI), 0)
    assert_vec_close(nose_enu, (0.0, 1.0, 0.0))  # north in ENU
    assert_vec_close(column(fr.rotation_matrix(*eta_ned), 0), (1.0, 0.0, 0.0))  # north in NED


def test_yaw_facing_east_and_west() -> None:
    # ENU yaw 0 faces east -> NED yaw +90 deg (clockwise from north).
    assert_angles_close(fr.euler_enu_to_ned(0.0, 0.0, 0.0), (0.0, 0.0, HALF_PI))
    # ENU yaw 180 deg faces west -> NED yaw -90 deg.
    assert_angles_close(fr.euler_enu_to_ned(0.0, 0.0, math.pi), (0.0, 0.0, -HALF_PI))
    # ENU yaw -90 deg faces south -> NED yaw 180 deg (wrapped to +pi).
    phi, theta, psi = fr.euler_enu_to_ned(0.0, 0.0, -HALF_PI)
    assert (phi, theta) == (0.0, 0.0)
    assert psi == pytest.approx(math.pi)


def test_pitch_sign_is_physical() -> None:
    theta = 0.3
    # ENU/FLU: positive theta about body y (left) pitches the nose DOWN (negative world up).
    nose_enu = column(fr.rotation_matrix(0.0, theta, 0.0), 0)
    assert nose_enu[2] < 0.0
    assert_vec_close(nose_enu, (math.cos(theta), 0.0, -math.sin(theta)))
    # NED/FRD: the same attitude has theta_ned = -theta, i.e. nose-down in NED convention ...
    eta_ned = fr.euler_enu_to_ned(0.0, theta, 0.0)
    assert eta_ned[1] == -theta
    nose_ned = column(fr.rotation_matrix(*eta_ned), 0)
    assert nose_ned[2] > 0.0  # ... pointing toward +down
    assert_vec_close(nose_ned, fr.enu_to_ned(nose_enu))
    # and a positive NED pitch is nose UP.
    nose_up_ned = column(fr.rotation_matrix(0.0, 0.3, 0.0), 0)
    assert nose_up_ned[2] < 0.0


def test_roll_sign_is_physical() -> None:
    phi = 0.4
    # ENU/FLU: positive roll about forward raises the left wing (body y = left goes up).
    left_enu = column(fr.rotation_matrix(phi, 0.0, 0.0), 1)
    assert left_enu[2] > 0.0
    # NED/FRD: same attitude has the same roll; the right wing (body y = right) goes down.
    eta_ned = fr.euler_enu_to_ned(phi, 0.0, 0.0)
    assert eta_ned[0] == phi
    right_ned = column(fr.rotation_matrix(*eta_ned), 1)
    assert right_ned[2] > 0.0  # +down
    assert_vec_close(right_ned, fr.enu_to_ned([-c for c in left_enu]))


# --------------------------------------------------------------------------------------------
# Euler conversion: matrices and round trips
# --------------------------------------------------------------------------------------------


@FAST
@given(euler)
def test_euler_conversion_matches_t_r_b(eta: tuple[float, float, float]) -> None:
    r_enu = r_zyx(*eta)
    r_ned_expected = matmul(T, matmul(r_enu, B))
    eta_ned = fr.euler_enu_to_ned(*eta)
    assert_mat_close(r_zyx(*eta_ned), r_ned_expected)
    # and back: R_enu = T^T R_ned B^T
    r_back = matmul(transpose(T), matmul(r_zyx(*eta_ned), transpose(B)))
    assert_mat_close(r_zyx(*fr.euler_ned_to_enu(*eta_ned)), r_back)
    assert_mat_close(r_back, r_enu)


@FAST
@given(euler)
def test_body_axes_same_physical_direction(eta: tuple[float, float, float]) -> None:
    r_enu = fr.rotation_matrix(*eta)
    r_ned = fr.rotation_matrix(*fr.euler_enu_to_ned(*eta))
    # FLU x = FRD x, FLU y = -FRD y, FLU z = -FRD z.
    for j, sign in enumerate((1.0, -1.0, -1.0)):
        axis_enu = column(r_enu, j)
        axis_ned = column(r_ned, j)
        assert_vec_close(fr.enu_to_ned(axis_enu), [sign * c for c in axis_ned])
        assert_vec_close(fr.ned_to_enu(axis_ned), [sign * c for c in axis_enu])


@FAST
@given(euler, vec3)
def test_body_vector_rotation_commutes_with_conversion(
    eta: tuple[float, float, float], v_flu: tuple[float, float, float]
) -> None:
    world_enu = matvec(fr.rotation_matrix(*eta), v_flu)
    world_ned = matvec(fr.rotation_matrix(*fr.euler_enu_to_ned(*eta)), fr.flu_to_frd(v_flu))
    assert_vec_close(fr.enu_to_ned(world_enu), world_ned, 1e-9 * 1e3)


@FAST
@given(euler)
def test_euler_round_trips(eta: tuple[float, float, float]) -> None:
    there = fr.euler_enu_to_ned(*eta)
    assert there[0] == fr.wrap_pi(eta[0])
    assert there[1] == -eta[1]
    assert_angles_close([there[2]], [HALF_PI - eta[2]])
    assert all(-math.pi < a <= math.pi for a in (there[0], there[2]))
    assert_angles_close(fr.euler_ned_to_enu(*there), eta)
    assert_angles_close(fr.euler_enu_to_ned(*fr.euler_ned_to_enu(*eta)), eta)


# --------------------------------------------------------------------------------------------
# Quaternions
# --------------------------------------------------------------------------------------------


def test_quat_known_values() -> None:
    c = math.sqrt(0.5)
    assert fr.quat_from_euler(0.0, 0.0, 0.0) == (1.0, 0.0, 0.0, 0.0)
    assert_vec_close(fr.quat_from_euler(0.0, 0.0, HALF_PI), (c, 0.0, 0.0, c))
    # ENU identity (facing east, level) is NED yaw +90 deg.
    q_ned = fr.quat_enu_flu_to_ned_frd((1.0, 0.0, 0.0, 0.0))
    assert_vec_close(q_ned, (c, 0.0, 0.0, c))
    assert_angles_close(fr.euler_from_quat(q_ned), (0.0, 0.0, HALF_PI))
    # ENU facing north is NED identity.
    q_enu_north = fr.quat_from_euler(0.0, 0.0, HALF_PI)
    assert_vec_close(fr.quat_enu_flu_to_ned_frd(q_enu_north), (1.0, 0.0, 0.0, 0.0))
    assert_vec_close(fr.quat_ned_frd_to_enu_flu((1.0, 0.0, 0.0, 0.0)), q_enu_north)


def test_quat_constants_are_t_and_b() -> None:
    assert_mat_close(fr.quat_to_rotation_matrix(fr.Q_ENU_TO_NED), T, 1e-15)
    assert_mat_close(fr.quat_to_rotation_matrix(fr.Q_FLU_TO_FRD), B, 1e-15)


def test_quat_canonical_sign_and_normalization() -> None:
    q = fr.quat_normalize((-2.0, 0.0, 0.0, -2.0))
    assert_vec_close(q, (math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)), 1e-15)
    # w == 0 tie broken on the first nonzero vector component.
    assert fr.quat_normalize((0.0, -1.0, 0.0, 0.0)) == (0.0, 1.0, 0.0, 0.0)
    assert fr.quat_normalize((0.0, 0.0, 0.0, -3.0)) == (0.0, 0.0, 0.0, 1.0)
    # Roll of pi: canonical output, no negative zeros.
    q_roll = fr.quat_from_euler(math.pi, 0.0, 0.0)
    assert_canonical(q_roll)
    assert all(math.copysign(1.0, c) > 0 for c in q_roll if c == 0.0)
    with pytest.raises(ValueError):
        fr.quat_normalize((0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        fr.euler_from_quat((0.0, 0.0, 0.0, 0.0))


@FAST
@given(euler)
def test_quat_euler_matrix_agree(eta: tuple[float, float, float]) -> None:
    q = fr.quat_from_euler(*eta)
    assert_canonical(q)
    assert_mat_close(fr.quat_to_rotation_matrix(q), fr.rotation_matrix(*eta))
    assert_angles_close(fr.euler_from_quat(q), eta, 1e-8)
    # Rotating a vector with q ⊗ v ⊗ q* is the same as multiplying by R.
    v = (0.3, -1.2, 2.5)
    rotated = fr.quat_multiply(fr.quat_multiply(q, (0.0, *v)), fr.quat_conjugate(q))
    assert abs(rotated[0]) <= TOL
    assert_vec_close(rotated[1:], matvec(fr.rotation_matrix(*eta), v))


@FAST
@given(quat)
def test_euler_from_quat_scale_invariant_and_round_trip(q: tuple[float, ...]) -> None:
    qn = fr.quat_normalize(q)
    eta = fr.euler_from_quat(q)
    eta_n = fr.euler_from_quat(qn)
    assert -HALF_PI <= eta[1] <= HALF_PI
    # Individual angles are ill-conditioned near gimbal lock; the rotation is not.
    assert_mat_close(fr.rotation_matrix(*eta), fr.rotation_matrix(*eta_n), 1e-7)
    if abs(eta[1]) < HALF_PI - 1e-3:
        assert_angles_close(eta, eta_n, 1e-10)
    # The Euler angles reproduce the same rotation (even near gimbal lock).
    assert_mat_close(fr.rotation_matrix(*eta), fr.quat_to_rotation_matrix(q), 1e-6)
    if abs(eta[1]) < HALF_PI - 1e-3:
        assert_quat_same_rotation(fr.quat_from_euler(*eta), qn, 1e-8)


@pytest.mark.parametrize(
    ("q", "sign"),
    [
        ((1.0, 1.0, 1.0, -1.0), 1.0),
        ((1.0, -1.0, 1.0, 1.0), 1.0),
        ((2.0, 0.0, 2.0, 0.0), 1.0),
        ((1.0, 0.0, -1.0, 0.0), -1.0),
        ((1.0, 1.0, -1.0, 1.0), -1.0),
        ((0.0, 1.0, 0.0, 1.0), -1.0),
    ],
)
def test_euler_from_quat_exact_gimbal_lock(q: tuple[float, ...], sign: float) -> None:
    # Exact gimbal lock: the atan2 arguments of phi and psi are exactly (0, 0).
    phi, theta, psi = fr.euler_from_quat(q)
    assert theta == pytest.approx(sign * HALF_PI)
    assert phi == 0.0
    assert_mat_close(fr.rotation_matrix(phi, theta, psi), fr.quat_to_rotation_matrix(q), 1e-12)


@FAST
@given(
    angle,
    angle,
    st.sampled_from([1.0, -1.0]),
    st.sampled_from([0.0, 1e-15, 1e-12, 1e-9, 1e-8, 1e-7, 1e-5]),
)
def test_euler_from_quat_near_gimbal_lock(
    phi: float, psi: float, sign: float, offset: float
) -> None:
    theta = sign * (HALF_PI - offset)
    q = fr.quat_from_euler(phi, theta, psi)
    eta = fr.euler_from_quat(q)
    assert abs(eta[1] - theta) <= 1e-7
    assert_mat_close(fr.rotation_matrix(*eta), fr.quat_to_rotation_matrix(q), 1e-7)


def test_euler_from_quat_clamps_asin() -> None:
    # Pitch exactly +-90 deg with rounding pushing |2(wy - xz)| slightly above 1.
    c = math.sqrt(0.5) * (1.0 + 1e-15)
    _, theta, _ = fr.euler_from_quat((c, 0.0, c, 0.0))
    assert theta == pytest.approx(HALF_PI)
    _, theta, _ = fr.euler_from_quat((c, 0.0, -c, 0.0))
    assert theta == pytest.approx(-HALF_PI)


@FAST
@given(quat)
def test_quat_conversion_closed_form_matches_product(q: tuple[float, ...]) -> None:
    qn = fr.quat_normalize(q)
    expected = fr.quat_multiply(fr.quat_multiply(fr.Q_ENU_TO_NED, qn), fr.Q_FLU_TO_FRD)
    q_ned = fr.quat_enu_flu_to_ned_frd(qn)
    assert_canonical(q_ned)
    assert_quat_same_rotation(q_ned, expected)
    # Inverse: q_enu = q_T^-1 ⊗ q_ned ⊗ q_B^-1
    back_expected = fr.quat_multiply(
        fr.quat_multiply(fr.quat_conjugate(fr.Q_ENU_TO_NED), q_ned),
        fr.quat_conjugate(fr.Q_FLU_TO_FRD),
    )
    q_back = fr.quat_ned_frd_to_enu_flu(q_ned)
    assert_canonical(q_back)
    assert_quat_same_rotation(q_back, back_expected)
    assert_quat_same_rotation(q_back, qn)
    # Unnormalized input gives the normalized result.
    assert_quat_same_rotation(fr.quat_enu_flu_to_ned_frd(q), q_ned)


@FAST
@given(quat)
def test_quat_conversion_matches_t_r_b(q: tuple[float, ...]) -> None:
    r_enu = fr.quat_to_rotation_matrix(q)
    r_ned = fr.quat_to_rotation_matrix(fr.quat_enu_flu_to_ned_frd(q))
    assert_mat_close(r_ned, matmul(T, matmul(r_enu, B)))
    r_enu_back = fr.quat_to_rotation_matrix(
        fr.quat_ned_frd_to_enu_flu(fr.quat_enu_flu_to_ned_frd(q))
    )
    assert_mat_close(r_enu_back, r_enu)


@FAST
@given(euler)
def test_quat_and_euler_conversions_agree(eta: tuple[float, float, float]) -> None:
    q_ned_via_quat = fr.quat_enu_flu_to_ned_frd(fr.quat_from_euler(*eta))
    q_ned_via_euler = fr.quat_from_euler(*fr.euler_enu_to_ned(*eta))
    assert_quat_same_rotation(q_ned_via_quat, q_ned_via_euler)
    assert_angles_close(fr.euler_from_quat(q_ned_via_quat), fr.euler_enu_to_ned(*eta), 1e-8)
    q_enu_back = fr.quat_ned_frd_to_enu_flu(q_ned_via_quat)
    assert_angles_close(fr.euler_from_quat(q_enu_back), eta, 1e-8)


# --------------------------------------------------------------------------------------------
# Angular rates and Euler kinematics
# --------------------------------------------------------------------------------------------


def test_h_matrix_matches_finite_difference_kinematics() -> None:
    """Sanity check of the reference H: R(eta + eta_dot dt) ~= R(eta) expm([omega]x dt)."""
    eta = (0.4, -0.6, 1.9)
    omega = (0.7, -0.3, 1.1)
    eta_dot = matvec(h_matrix(eta[0], eta[1]), omega)
    dt = 1e-6
    r_p = r_zyx(*(e + d * dt for e, d in zip(eta, eta_dot, strict=True)))
    r_m = r_zyx(*(e - d * dt for e, d in zip(eta, eta_dot, strict=True)))
    r_dot = tuple(tuple((r_p[i][j] - r_m[i][j]) / (2.0 * dt) for j in range(3)) for i in range(3))
    skew = matmul(transpose(r_zyx(*eta)), r_dot)  # = [omega]x
    assert_vec_close((skew[2][1], skew[0][2], skew[1][0]), omega, 1e-6)


@FAST
@given(euler, vec3)
def test_body_rates_consistent_with_euler_kinematics(
    eta: tuple[float, float, float], omega_flu: tuple[float, float, float]
) -> None:
    # eta_ned = (phi, -theta, pi/2 - psi) => eta_dot_ned = (phi_dot, -theta_dot, -psi_dot)
    phi_dot, theta_dot, psi_dot = matvec(h_matrix(eta[0], eta[1]), omega_flu)
    eta_ned = fr.euler_enu_to_ned(*eta)
    omega_frd = fr.flu_to_frd(omega_flu)
    eta_dot_ned = matvec(h_matrix(eta_ned[0], eta_ned[1]), omega_frd)
    scale = 1.0 + max(abs(phi_dot), abs(theta_dot), abs(psi_dot))
    assert_vec_close(eta_dot_ned, (phi_dot, -theta_dot, -psi_dot), 1e-9 * scale)
    assert fr.frd_to_flu(omega_frd) == omega_flu


def test_geodetic_round_trip_and_scale():
    from fcu.frames import enu_to_geodetic, geodetic_to_enu

    lat0, lon0, alt0 = 47.397742, 8.545594, 488.0
    assert geodetic_to_enu(lat0, lon0, alt0, lat0, lon0, alt0) == (0.0, 0.0, 0.0)
    e, n, u = geodetic_to_enu(lat0 + 1e-5, lon0, alt0 + 2.0, lat0, lon0, alt0)
    assert abs(n - 1.113195) < 1e-5 and abs(e) < 1e-12 and u == 2.0  # 1e-5 deg ~ 1.11 m
    e, n, u = geodetic_to_enu(lat0, lon0 + 1e-5, alt0, lat0, lon0, alt0)
    assert abs(e - 1.113195 * math.cos(math.radians(lat0))) < 1e-5
    for enu in [(3.0, -4.0, 1.5), (-120.0, 250.0, -3.0)]:
        back = geodetic_to_enu(*enu_to_geodetic(*enu, lat0, lon0, alt0), lat0, lon0, alt0)
        assert all(abs(a - b) < 1e-6 for a, b in zip(back, enu, strict=True))
