"""Tests for fcu.control.kinematics: R(eta), R(eta) e3, H(eta), H(eta)^-1.

References are built here with numpy from elementary rotations, and the Euler-rate kinematics
eta' = H(eta) omega is checked against the rotation-matrix ODE R' = R S(omega).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from fcu.control.kinematics import H, H_inv, matTvec, matvec, rotation, thrust_axis

SETTINGS = settings(max_examples=100, deadline=None, derandomize=True)

angles = st.floats(-math.pi, math.pi, allow_nan=False)
pitches = st.floats(-math.pi / 2 + 0.05, math.pi / 2 - 0.05, allow_nan=False)
rates = st.floats(-3.0, 3.0, allow_nan=False)
vec3 = st.tuples(rates, rates, rates)


def Rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def Ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def Rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def R_ref(phi: float, theta: float, psi: float) -> np.ndarray:
    return Rz(psi) @ Ry(theta) @ Rx(phi)


def skew(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def H_ref(phi: float, theta: float) -> np.ndarray:
    """H(eta) derived independently: omega = E(eta) eta_dot with the ZYX Euler axes
    (x_body for phi_dot, Rx(phi)^T y for theta_dot, Rx^T Ry^T z for psi_dot), so H = E^-1."""
    ex, ey, ez = np.eye(3)
    E = np.column_stack([ex, Rx(phi).T @ ey, Rx(phi).T @ Ry(theta).T @ ez])
    return np.linalg.inv(E)


@SETTINGS
@given(phi=angles, theta=pitches)
def test_H_times_H_inv_is_identity(phi, theta):
    Hm = np.array(H(phi, theta))
    Hi = np.array(H_inv(phi, theta))
    np.testing.assert_allclose(Hm @ Hi, np.eye(3), atol=1e-12 / math.cos(theta))
    np.testing.assert_allclose(Hi @ Hm, np.eye(3), atol=1e-12 / math.cos(theta))


@SETTINGS
@given(phi=angles, theta=pitches)
def test_H_matches_independent_derivation(phi, theta):
    np.testing.assert_allclose(np.array(H(phi, theta)), H_ref(phi, theta),
                               atol=1e-11 / math.cos(theta) ** 2)
    np.testing.assert_allclose(np.array(H_inv(phi, theta)), np.linalg.inv(H_ref(phi, theta)),
                               atol=1e-11 / math.cos(theta) ** 2)


def test_H_inv_defined_at_singularity():
    Hi = np.array(H_inv(0.3, math.pi / 2))
    assert np.all(np.isfinite(Hi))
    assert abs(np.linalg.det(Hi)) < 1e-15  # H^-1 is singular where H does not exist


@SETTINGS
@given(phi=angles, theta=angles, psi=angles)
def test_rotation_orthonormal_and_zyx(phi, theta, psi):
    Rm = np.array(rotation(phi, theta, psi))
    np.testing.assert_allclose(Rm.T @ Rm, np.eye(3), atol=1e-14)
    assert abs(np.linalg.det(Rm) - 1.0) < 1e-14
    np.testing.assert_allclose(Rm, R_ref(phi, theta, psi), atol=1e-15)


@SETTINGS
@given(phi=angles, theta=angles, psi=angles)
def test_thrust_axis_is_third_column(phi, theta, psi):
    Rm = np.array(rotation(phi, theta, psi))
    np.testing.assert_allclose(thrust_axis(phi, theta, psi), Rm[:, 2], atol=1e-15)
    np.testing.assert_allclose(thrust_axis(phi, theta, psi),
                               R_ref(phi, theta, psi) @ [0.0, 0.0, 1.0], atol=1e-15)


def test_rotation_physical_meaning():
    # yaw 90 deg: body x (nose) points to world y (north in ENU)
    np.testing.assert_allclose(np.array(rotation(0.0, 0.0, math.pi / 2)) @ [1, 0, 0],
                               [0, 1, 0], atol=1e-15)
    # positive pitch tips the thrust axis toward +x (nose down in FLU/ENU)
    assert thrust_axis(0.0, 0.2, 0.0)[0] > 0.0
    # positive roll tips the thrust axis toward -y
    assert thrust_axis(0.2, 0.0, 0.0)[1] < 0.0


@SETTINGS
@given(phi=angles, theta=angles, psi=angles, v=vec3)
def test_matvec_and_matTvec(phi, theta, psi, v):
    M = rotation(phi, theta, psi)
    Mn = np.array(M)
    np.testing.assert_allclose(matvec(M, v), Mn @ v, atol=1e-14)
    np.testing.assert_allclose(matTvec(M, v), Mn.T @ v, atol=1e-14)


@SETTINGS
@given(phi=angles, theta=pitches, psi=angles, w=vec3)
def test_euler_rate_kinematics_finite_difference(phi, theta, psi, w):
    """With eta' = H(eta) omega, d/dt R(eta(t)) = R S(omega) (body rates)."""
    eta = np.array([phi, theta, psi])
    eta_dot = np.array(H(phi, theta)) @ np.array(w)
    h = 1e-6
    Rp = np.array(rotation(*(eta + h * eta_dot)))
    Rm = np.array(rotation(*(eta - h * eta_dot)))
    fd = (Rp - Rm) / (2 * h)
    want = np.array(rotation(phi, theta, psi)) @ skew(w)
    scale = 1.0 + np.abs(eta_dot).max() ** 2
    np.testing.assert_allclose(fd, want, atol=1e-7 * scale)


def _integrate_euler(eta0, w, T):
    sol = solve_ivp(lambda t, e: np.array(H(e[0], e[1])) @ w, (0.0, T), eta0,
                    method="DOP853", rtol=1e-12, atol=1e-12)
    return sol.y[:, -1]


def test_euler_rate_integration_matches_rotation_ode():
    """Integrate eta' = H(eta) omega for constant omega and compare R(eta(T)) with the exact
    solution of R' = R S(omega): R(T) = R(0) expm(T S(omega))."""
    rng = np.random.default_rng(7)
    for _ in range(5):
        eta0 = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8), rng.uniform(-3, 3)])
        w = rng.uniform(-0.6, 0.6, 3)
        T = 0.5
        eta_T = _integrate_euler(eta0, w, T)
        assert abs(eta_T[1]) < math.pi / 2 - 0.05
        want = np.array(rotation(*eta0)) @ expm(T * skew(w))
        np.testing.assert_allclose(np.array(rotation(*eta_T)), want, atol=1e-9)


@SETTINGS
@given(phi=angles, theta=pitches)
def test_frobenius_norms_used_in_proof(phi, theta):
    """Section 4: |H| = sqrt(1 + 2 sec^2 theta), |H^-1| = sqrt(3)."""
    assert math.isclose(np.linalg.norm(np.array(H(phi, theta))),
                        math.sqrt(1.0 + 2.0 / math.cos(theta) ** 2), rel_tol=1e-12)
    assert math.isclose(np.linalg.norm(np.array(H_inv(phi, theta))), math.sqrt(3.0),
                        rel_tol=1e-14)
