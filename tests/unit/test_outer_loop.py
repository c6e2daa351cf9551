"""Tests for fcu.control.outer_loop: (3.2)-(3.3), (3.5)-(3.6), (3.10), (3.11), (4.11), App. A.

References are written here from the paper's formulas (numpy), and the error dynamics are
checked by finite differences along explicit trajectories, so a wrong sign or a wrong
derivative in the library shows up as a mismatch, not as a self-consistent answer.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from fcu.control.kinematics import thrust_axis
from fcu.control.outer_loop import (
    SAT_FZ,
    SAT_THRUST,
    SAT_TILT,
    attitude_planner,
    k_hat_rate,
    k_hat_rate_projected,
    k_hat_step,
    outer_terms,
    path_step,
    w_s_rate,
)
from fcu.modules.controller import config_from_params
from fcu.reference.path import Axis, Path, Term, path_eval
from fcu.reference.profiles import SpeedProfile, speed_eval

SETTINGS = settings(max_examples=100, deadline=None, derandomize=True)
G = 9.8
E3 = np.array([0.0, 0.0, 1.0])
LIM = config_from_params({}).limits  # the parameter table's guards
WIDE = replace(LIM, thrust_max=1e9)  # thrust limits out of the way

PAPER_PATH = Path(
    x=Axis(0.0, (Term("cos", 1.0, 0.1),)),
    y=Axis(0.0, (Term("sin", 2.0, 0.1),)),
    z=Axis(1.0, (Term("atan", 2.0, 0.2),)),
)
WIGGLY_PATH = Path(
    x=Axis(0.5, (Term("lin", 0.7, 1.0), Term("sin", 0.3, 1.3, 0.2))),
    y=Axis(-1.0, (Term("tanh", 1.5, 0.4, -0.3), Term("cos", 0.2, 2.0))),
    z=Axis(2.0, (Term("atan", 0.8, 0.6, 0.1),)),
)
PAPER_SPEED = SpeedProfile(mode="speed", amp=0.2, omega=0.05)
RATE_SPEED = SpeedProfile(mode="rate", amp=0.4, omega=0.7, phase=0.3, bias=0.1)


def R_np(phi: float, theta: float, psi: float) -> np.ndarray:
    """R(eta) = Rz(psi) Ry(theta) Rx(phi), written independently of the library."""
    cf, sf, ct, s_t, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                               math.cos(psi), math.sin(psi))
    Rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1.0]])
    Ry = np.array([[ct, 0, s_t], [0, 1.0, 0], [-s_t, 0, ct]])
    Rx = np.array([[1.0, 0, 0], [0, cf, -sf], [0, sf, cf]])
    return Rz @ Ry @ Rx


small = st.floats(-3.0, 3.0, allow_nan=False)
vec3 = st.tuples(small, small, small)
angle = st.floats(-math.pi, math.pi, allow_nan=False)

# --------------------------------------------------------------------------------------------
# (3.3) inverts (3.2)
# --------------------------------------------------------------------------------------------


@SETTINGS
@given(fz=st.floats(0.6, 30.0), tilt=st.floats(0.0, 0.98 * math.radians(60.0)), az=angle,
       psi=angle, k_hat=st.floats(0.05, 5.0))
def test_planner_inverts_3_2(fz, tilt, az, psi, k_hat):
    fh = fz * math.tan(tilt)
    mu_d = np.array([fh * math.cos(az), fh * math.sin(az), fz - G])
    u, phi_d, theta_d, flags = attitude_planner(tuple(mu_d), psi, k_hat, G, WIDE)
    assert flags == 0
    back = k_hat * u * R_np(phi_d, theta_d, psi) @ E3 - G * E3
    np.testing.assert_allclose(back, mu_d, rtol=0, atol=1e-12 * (1.0 + np.abs(mu_d).max()))
    # and against (3.3) exactly as printed
    u_ref = math.sqrt(mu_d[0] ** 2 + mu_d[1] ** 2 + (mu_d[2] + G) ** 2) / k_hat
    phi_ref = math.asin((mu_d[0] * math.sin(psi) - mu_d[1] * math.cos(psi)) / k_hat / u_ref)
    theta_ref = math.atan((mu_d[0] * math.cos(psi) + mu_d[1] * math.sin(psi)) / (mu_d[2] + G))
    assert u == pytest.approx(u_ref, rel=1e-14)
    assert phi_d == pytest.approx(phi_ref, abs=1e-13)
    assert theta_d == pytest.approx(theta_ref, abs=1e-13)


def test_planner_hover():
    u, phi_d, theta_d, flags = attitude_planner((0.0, 0.0, 0.0), 0.7, 0.5, G, LIM)
    assert (u, phi_d, theta_d, flags) == (pytest.approx(2.0 * G), 0.0, 0.0, 0)


# --------------------------------------------------------------------------------------------
# Appendix A: mu = mu_d + u k~ R e3 + Delta, with the h_i exactly as printed
# --------------------------------------------------------------------------------------------


def h_functions(phi_d, theta_d, pt, tt):
    """h_1..h_5 of Appendix A (pt = phi~, tt = theta~), transcribed from the paper."""
    S, C = math.sin, math.cos
    pm, tm = phi_d + pt / 2, theta_d + tt / 2
    h1 = C(phi_d) * C(tm) - S(pt / 2) * S(pm) * C(tm)
    h2 = -S(theta_d) * S(pm) - S(tt / 2) * S(pm) * C(tm)
    h3 = C(pm)
    h4 = -C(phi_d) * S(tm) + S(pt / 2) * S(pm) * S(tm)
    h5 = -C(theta_d) * S(pm) + S(tt / 2) * S(pm) * S(tm)
    return h1, h2, h3, h4, h5


def delta_appendix_a(phi, theta, psi, phi_d, theta_d, u, k_hat):
    pt, tt = phi - phi_d, theta - theta_d
    h1, h2, h3, h4, h5 = h_functions(phi_d, theta_d, pt, tt)
    cp, sp = math.cos(psi), math.sin(psi)
    M = np.array([[h2 * cp + h3 * sp, h1 * cp], [h2 * sp - h3 * cp, h1 * sp], [h5, h4]])
    return 2.0 * u * k_hat * M @ np.array([math.sin(pt / 2), math.sin(tt / 2)])


@SETTINGS
@given(phi=angle, theta=angle, psi=angle, phi_d=angle, theta_d=angle,
       k=st.floats(0.05, 5.0), k_hat=st.floats(0.05, 5.0), u=st.floats(0.0, 100.0))
def test_appendix_a_identity(phi, theta, psi, phi_d, theta_d, k, k_hat, u):
    Re3 = R_np(phi, theta, psi) @ E3
    mu = k * u * Re3 - G * E3  # (3.1)
    mu_d = u * k_hat * R_np(phi_d, theta_d, psi) @ E3 - G * E3  # (3.2), measured psi
    delta = delta_appendix_a(phi, theta, psi, phi_d, theta_d, u, k_hat)
    np.testing.assert_allclose(mu, mu_d + u * (k - k_hat) * Re3 + delta, rtol=0,
                               atol=1e-12 * (1.0 + u * max(k, k_hat)))
    # (3.4): Delta = u k_hat (R e3 - R_d e3); library thrust_axis gives the same columns
    np.testing.assert_allclose(
        delta, u * k_hat * (np.array(thrust_axis(phi, theta, psi))
                            - np.array(thrust_axis(phi_d, theta_d, psi))),
        rtol=0, atol=1e-12 * (1.0 + u * k_hat))


@SETTINGS
@given(phi_d=angle, theta_d=angle, pt=angle, tt=angle)
def test_appendix_a_h_bounds_used_in_3_12(phi_d, theta_d, pt, tt):
    """(3.12) uses h2^2 + h3^2 + h5^2 <= 1 and h1^2 + h4^2 <= 2 (the latter is even <= 1)."""
    h1, h2, h3, h4, h5 = h_functions(phi_d, theta_d, pt, tt)
    assert h2 * h2 + h3 * h3 + h5 * h5 <= 1.0 + 1e-12
    assert h1 * h1 + h4 * h4 <= 1.0 + 1e-12
    # closed forms behind the bounds (phi = phi_d + pt, theta = theta_d + tt)
    S, C = math.sin, math.cos
    pm, tm, phi, theta = phi_d + pt / 2, theta_d + tt / 2, phi_d + pt, theta_d + tt
    assert h1 == pytest.approx(C(tm) * (C(phi_d) + C(phi)) / 2, abs=1e-12)
    assert h4 == pytest.approx(-S(tm) * (C(phi_d) + C(phi)) / 2, abs=1e-12)
    assert h2 == pytest.approx(-S(pm) * (S(theta_d) + S(theta)) / 2, abs=1e-12)
    assert h5 == pytest.approx(-S(pm) * (C(theta_d) + C(theta)) / 2, abs=1e-12)
    assert h2 * h2 + h3 * h3 + h5 * h5 == pytest.approx(
        C(pm) ** 2 + S(pm) ** 2 * C(tt / 2) ** 2, abs=1e-12)


def test_appendix_a_with_planner_output():
    """Close the loop through the planner: mu_d from outer_terms, (phi_d, theta_d) from (3.3)."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        mu_d = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-4, 4)])
        psi, k, k_hat = rng.uniform(-3, 3), rng.uniform(0.3, 1.0), rng.uniform(0.3, 1.0)
        phi, theta = rng.uniform(-0.5, 0.5, 2)
        u, phi_d, theta_d, flags = attitude_planner(tuple(mu_d), psi, k_hat, G, WIDE)
        assert flags == 0
        Re3 = R_np(phi, theta, psi) @ E3
        mu = k * u * Re3 - G * E3
        delta = delta_appendix_a(phi, theta, psi, phi_d, theta_d, u, k_hat)
        np.testing.assert_allclose(mu, mu_d + u * (k - k_hat) * Re3 + delta, atol=1e-11)


# --------------------------------------------------------------------------------------------
# outer_terms: (3.5), (3.6), (3.10), NOTES items 1-3, gradient of (4.11)
# --------------------------------------------------------------------------------------------


@SETTINGS
@given(r=vec3, v=vec3, rd=vec3, rd1=vec3, rd2=vec3, vs=small, vs_rho=small, vs_t=small,
       c1=st.floats(0.01, 5.0), c2=st.floats(0.01, 5.0))
def test_outer_terms_formulas(r, v, rd, rd1, rd2, vs, vs_rho, vs_t, c1, c2):
    ot = outer_terms(r, v, rd, rd1, rd2, vs, vs_rho, vs_t, c1, c2)
    r, v, rd, rd1, rd2 = map(np.array, (r, v, rd, rd1, rd2))
    r_err = r - rd  # (3.5)
    alpha1 = -c1 * r_err + rd1 * vs  # (3.6)
    v_err = v - alpha1  # (3.5)
    a1_rho = rd2 * vs + rd1 * vs_rho  # NOTES 2
    a1_t = rd1 * vs_t
    mu_d = -(c1 + c2) * v_err - (1 - c1**2) * r_err + a1_rho * vs + a1_t  # (3.10)
    grad = r_err @ rd1 + c1 * v_err @ rd1 + v_err @ a1_rho  # (4.11)
    tol = 1e-12 * (1.0 + c1 + c2) ** 2 * 100
    np.testing.assert_allclose(ot.r_err, r_err, atol=tol)
    np.testing.assert_allclose(ot.v_err, v_err, atol=tol)
    np.testing.assert_allclose(ot.alpha1_rho, a1_rho, atol=tol)
    np.testing.assert_allclose(ot.mu_d, mu_d, atol=tol * 10)
    assert ot.grad == pytest.approx(grad, abs=tol * 10)


def _terms(path, sp, r, v, rho, t, c1, c2):
    rd, rd1, rd2 = path_eval(path, rho)
    vs, vs_rho, vs_t = speed_eval(sp, rd1, rd2, t)
    return outer_terms(tuple(r), tuple(v), rd, rd1, rd2, vs, vs_rho, vs_t, c1, c2), \
        np.array(rd1), vs, vs_t


cases = st.tuples(
    st.sampled_from([(PAPER_PATH, PAPER_SPEED), (WIGGLY_PATH, RATE_SPEED),
                     (WIGGLY_PATH, PAPER_SPEED), (PAPER_PATH, RATE_SPEED)]),
    vec3, vec3, st.floats(-10.0, 10.0), st.floats(0.0, 100.0), st.floats(-1.0, 1.0),
    st.floats(0.05, 2.0), st.floats(0.05, 2.0), vec3,
)


@SETTINGS
@given(case=cases)
def test_position_error_dynamics(case):
    """NOTES 1: d/dt r~ = v~ - c1 r~ + r_d^rho w_s along r(t) = r + v t, rho' = v_s - w_s."""
    (path, sp), r, v, rho, t, w_s, c1, c2, _ = case
    r, v = np.array(r), np.array(v)
    ot, rd1, vs, _ = _terms(path, sp, r, v, rho, t, c1, c2)
    rho_dot = vs - w_s
    h = 1e-6

    def r_err(tau):
        return np.array(_terms(path, sp, r + v * tau, v, rho + rho_dot * tau, t + tau,
                               c1, c2)[0].r_err)

    fd = (r_err(h) - r_err(-h)) / (2 * h)
    want = np.array(ot.v_err) - c1 * np.array(ot.r_err) + rd1 * w_s
    np.testing.assert_allclose(fd, want, atol=1e-7)


@SETTINGS
@given(case=cases)
def test_velocity_error_dynamics(case):
    """(3.7) as corrected: d/dt v~ = mu + c1 d/dt r~ - alpha_1^rho rho' - alpha_1^t, for any
    acceleration mu (here random), with alpha_1^rho per NOTES item 2."""
    (path, sp), r, v, rho, t, w_s, c1, c2, mu = case
    r, v, mu = np.array(r), np.array(v), np.array(mu)
    ot, rd1, vs, vs_t = _terms(path, sp, r, v, rho, t, c1, c2)
    rho_dot = vs - w_s
    h = 1e-5

    def v_err(tau):
        return np.array(_terms(path, sp, r + v * tau + 0.5 * mu * tau**2, v + mu * tau,
                               rho + rho_dot * tau, t + tau, c1, c2)[0].v_err)

    fd = (v_err(h) - v_err(-h)) / (2 * h)
    r_err_dot = np.array(ot.v_err) - c1 * np.array(ot.r_err) + rd1 * w_s
    want = mu + c1 * r_err_dot - np.array(ot.alpha1_rho) * rho_dot - rd1 * vs_t
    np.testing.assert_allclose(fd, want, atol=1e-6)


@SETTINGS
@given(case=cases)
def test_lyapunov_derivative_with_mu_equal_mu_d(case):
    """With mu = mu_d (k~ = 0, Delta = 0), V = |r~|^2/2 + |v~|^2/2 obeys
    V' = -c1 |r~|^2 - c2 |v~|^2 + w_s * grad, grad being the bracket of (4.11)."""
    (path, sp), r, v, rho, t, w_s, c1, c2, _ = case
    r, v = np.array(r), np.array(v)
    ot, _, vs, _ = _terms(path, sp, r, v, rho, t, c1, c2)
    mu = np.array(ot.mu_d)
    rho_dot = vs - w_s
    h = 1e-5

    def V(tau):
        o = _terms(path, sp, r + v * tau + 0.5 * mu * tau**2, v + mu * tau,
                   rho + rho_dot * tau, t + tau, c1, c2)[0]
        return 0.5 * (np.dot(o.r_err, o.r_err) + np.dot(o.v_err, o.v_err))

    fd = (V(h) - V(-h)) / (2 * h)
    re, ve = np.array(ot.r_err), np.array(ot.v_err)
    want = -c1 * re @ re - c2 * ve @ ve + w_s * ot.grad
    assert fd == pytest.approx(want, abs=1e-6 * (1.0 + abs(want)))


@SETTINGS
@given(case=cases, k=st.floats(0.2, 2.0), k_hat=st.floats(0.2, 2.0))
def test_lyapunov_derivative_with_adaptation(case, k, k_hat):
    """(3.8)-(3.13) without the coupling (eta = eta_d, so Delta = 0): with the true plant
    mu = k u R_d e3 - g e3 and k_hat' from (3.11),
    d/dt (|r~|^2/2 + |v~|^2/2 + k~^2/(2p)) = -c1|r~|^2 - c2|v~|^2 + w_s grad + k~ k_hat."""
    (path, sp), r, v, rho, t, w_s, c1, c2, _ = case
    r, v = np.array(r), np.array(v)
    ot, _, vs, _ = _terms(path, sp, r, v, rho, t, c1, c2)
    psi, p = 0.4, 0.05
    u, phi_d, theta_d, flags = attitude_planner(ot.mu_d, psi, k_hat, G, WIDE)
    assume(not flags)  # guards active: (3.2) no longer holds exactly
    Re3 = R_np(phi_d, theta_d, psi) @ E3
    mu = k * u * Re3 - G * E3
    rho_dot = vs - w_s
    h = 1e-5

    def V(tau):
        o = _terms(path, sp, r + v * tau + 0.5 * mu * tau**2, v + mu * tau,
                   rho + rho_dot * tau, t + tau, c1, c2)[0]
        return 0.5 * (np.dot(o.r_err, o.r_err) + np.dot(o.v_err, o.v_err))

    drive = u * float(np.array(ot.v_err) @ Re3)
    k_tilde = k - k_hat
    Vdot = (V(h) - V(-h)) / (2 * h) + k_tilde * (-k_hat_rate(p, drive, k_hat)) / p
    re, ve = np.array(ot.r_err), np.array(ot.v_err)
    want = -c1 * re @ re - c2 * ve @ ve + w_s * ot.grad + k_tilde * k_hat
    assert Vdot == pytest.approx(want, abs=1e-5 * (1.0 + abs(want) + abs(drive)))


# --------------------------------------------------------------------------------------------
# Guards of the attitude planner
# --------------------------------------------------------------------------------------------


def _thrust_dir(phi_d, theta_d, psi):
    return R_np(phi_d, theta_d, psi) @ E3


def test_fz_min_guard():
    lim = LIM
    for mu_d in [(1.0, 2.0, -15.0), (0.0, 0.0, -20.0), (0.1, -0.1, -G)]:
        u, phi_d, theta_d, flags = attitude_planner(mu_d, 0.4, 0.5, G, lim)
        assert flags & SAT_FZ
        assert math.isfinite(phi_d) and math.isfinite(theta_d) and math.isfinite(u)
        b3 = _thrust_dir(phi_d, theta_d, 0.4)
        assert b3[2] > 0.0  # thrust points up
        # vertical part of k_hat u R_d e3 is exactly fz_min
        assert 0.5 * u * b3[2] == pytest.approx(lim.fz_min, rel=1e-12)
    u, phi_d, theta_d, flags = attitude_planner((0.0, 0.0, -20.0), 0.4, 0.5, G, lim)
    assert flags == SAT_FZ and phi_d == 0.0 and theta_d == 0.0
    assert u == pytest.approx(lim.fz_min / 0.5)


@SETTINGS
@given(az=angle, psi=angle, tilt_max=st.floats(math.radians(5.0), math.radians(85.0)),
       excess=st.floats(1.05, 50.0), fz=st.floats(1.0, 20.0))
def test_tilt_guard(az, psi, tilt_max, excess, fz):
    lim = replace(LIM, tilt_max=tilt_max, thrust_max=1e9)
    fh = fz * math.tan(tilt_max) * excess
    mu_d = (fh * math.cos(az), fh * math.sin(az), fz - G)
    k_hat = 0.7
    u, phi_d, theta_d, flags = attitude_planner(mu_d, psi, k_hat, G, lim)
    assert flags & SAT_TILT
    b3 = _thrust_dir(phi_d, theta_d, psi)
    assert math.acos(min(1.0, b3[2])) == pytest.approx(tilt_max, abs=1e-9)
    # the horizontal direction is kept, the vertical part too
    f = k_hat * u * b3
    assert f[2] == pytest.approx(fz, rel=1e-12)
    np.testing.assert_allclose(f[:2] / np.hypot(f[0], f[1]), [math.cos(az), math.sin(az)],
                               atol=1e-9)


def test_thrust_guards():
    u, phi_d, theta_d, flags = attitude_planner((0.0, 0.0, 100.0), 0.0, 1.0, G, LIM)
    assert flags == SAT_THRUST and u == 60.0 and phi_d == 0.0 and theta_d == 0.0
    lim = replace(LIM, thrust_min=5.0)
    u, _, _, flags = attitude_planner((0.0, 0.0, -9.0), 0.0, 1.0, G, lim)
    assert flags == SAT_THRUST and u == 5.0
    # clipping keeps the direction
    u, phi_d, theta_d, flags = attitude_planner((3.0, -2.0, 80.0), 1.1, 1.0, G, LIM)
    assert flags == SAT_THRUST and u == 60.0
    d = _thrust_dir(phi_d, theta_d, 1.1)
    np.testing.assert_allclose(d, np.array([3.0, -2.0, 80.0 + G]) / math.hypot(3, 2, 80 + G),
                               atol=1e-12)


# --------------------------------------------------------------------------------------------
# k_hat law (3.11) with projection
# --------------------------------------------------------------------------------------------


@SETTINGS
@given(p=st.floats(0.0, 100.0), drive=st.floats(-1e3, 1e3),
       k_hat=st.floats(LIM.k_hat_min, LIM.k_hat_max), h=st.floats(0.0, 10.0))
def test_k_hat_step_stays_in_interval(p, drive, k_hat, h):
    k, projected = k_hat_step(p, drive, k_hat, h, LIM)
    assert LIM.k_hat_min <= k <= LIM.k_hat_max
    free = drive + (k_hat - drive) * math.exp(-p * h)
    assert projected == (free < LIM.k_hat_min or free > LIM.k_hat_max)
    if not projected:
        assert k == pytest.approx(free, rel=1e-14, abs=1e-14)


def test_k_hat_rate_projected_at_bounds():
    p = 0.05
    kmax, kmin = LIM.k_hat_max, LIM.k_hat_min
    assert k_hat_rate_projected(p, kmax + 5.0, kmax, LIM) == 0.0
    assert k_hat_rate_projected(p, kmin - 5.0, kmin, LIM) == 0.0
    assert k_hat_rate_projected(p, kmax - 5.0, kmax, LIM) == pytest.approx(-5.0 * p)
    assert k_hat_rate_projected(p, kmin + 5.0, kmin, LIM) == pytest.approx(5.0 * p)
    assert k_hat_rate_projected(p, 3.0, 1.0, LIM) == pytest.approx(2.0 * p)
    # (3.11): k_hat' = -p (k_hat - drive)
    assert k_hat_rate(p, 3.0, 1.0) == pytest.approx(-p * (1.0 - 3.0))


@settings(max_examples=30, deadline=None, derandomize=True)
@given(p=st.floats(0.001, 5.0), drive=st.floats(0.05, 10.0), k_hat=st.floats(0.05, 10.0),
       h=st.floats(0.001, 3.0))
def test_k_hat_step_matches_integration(p, drive, k_hat, h):
    sol = solve_ivp(lambda t, k: -p * (k - drive), (0.0, h), [k_hat], method="DOP853",
                    rtol=1e-12, atol=1e-13)
    k, projected = k_hat_step(p, drive, k_hat, h, LIM)
    assert not projected
    assert k == pytest.approx(sol.y[0, -1], abs=1e-10)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(lam=st.floats(0.01, 3.0), gamma=st.floats(0.01, 3.0), d1=st.floats(0.5, 50.0),
       grad=st.floats(-5.0, 5.0), w_s=st.floats(-2.0, 2.0), v_s=st.floats(-2.0, 2.0),
       rho=st.floats(-50.0, 50.0), h=st.floats(0.001, 2.0))
def test_path_step_matches_integration(lam, gamma, d1, grad, w_s, v_s, rho, h):
    def rhs(t, y):
        w = y[0]
        return [-lam * w - lam * gamma * (grad + 2.0 / d1 * w), v_s - w]  # (4.11), (3.5)

    sol = solve_ivp(rhs, (0.0, h), [w_s, rho], method="DOP853", rtol=1e-12, atol=1e-13)
    w_new, rho_new = path_step(lam, gamma, d1, grad, w_s, v_s, rho, h)
    assert w_new == pytest.approx(sol.y[0, -1], abs=1e-10)
    assert rho_new == pytest.approx(sol.y[1, -1], abs=1e-10)
    assert w_s_rate(lam, gamma, d1, grad, w_s) == pytest.approx(rhs(0.0, [w_s, rho])[0],
                                                                rel=1e-13, abs=1e-15)


def test_path_step_euler_substeps_paper_gains():
    """Same check with a plain 10^4-substep explicit Euler at the paper's gains."""
    lam, gamma, d1, grad, w_s, v_s, rho, h = 0.5, 0.4, 5.0, 1.3, 0.2, 0.15, 3.0, 0.5
    n = 10_000
    dt = h / n
    w, r = w_s, rho
    for _ in range(n):
        w, r = w + dt * (-lam * w - lam * gamma * (grad + 2.0 * w / d1)), r + dt * (v_s - w)
    w_new, rho_new = path_step(lam, gamma, d1, grad, w_s, v_s, rho, h)
    assert w_new == pytest.approx(w, abs=1e-5)
    assert rho_new == pytest.approx(r, abs=1e-5)
