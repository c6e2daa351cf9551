"""Tests for fcu.control.inner_loop: (3.14), (3.17), (3.20) and the closed rate loop.

H(eta) is built here with numpy from its printed form, H^-1 from numpy.linalg.inv, and the
closed loop with the plant's own right-hand side (sim_bridge.plant.derivatives).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fcu.control.inner_loop import attitude_error, torque, virtual_rate, wrap_pi
from sim_bridge.plant import PlantParams, derivatives, make_state

SETTINGS = settings(max_examples=100, deadline=None, derandomize=True)

val = st.floats(-3.0, 3.0, allow_nan=False)
vec3 = st.tuples(val, val, val)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
pitch = st.floats(-math.pi / 2 + 0.05, math.pi / 2 - 0.05, allow_nan=False)
inertia = st.tuples(*(st.floats(1e-3, 0.5),) * 3)
gain = st.floats(0.01, 10.0)


def H_np(phi: float, theta: float) -> np.ndarray:
    """H(eta) of Section 2, as printed."""
    sf, cf, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


@SETTINGS
@given(eta=st.tuples(angle, angle, angle), ref=st.tuples(angle, angle, angle))
def test_attitude_error_wraps_yaw_only(eta, ref):
    e = attitude_error(eta, ref)
    assert e[0] == eta[0] - ref[0]
    assert e[1] == eta[1] - ref[1]
    d = eta[2] - ref[2]
    assert -math.pi <= e[2] < math.pi
    k = round((d - e[2]) / (2 * math.pi))
    assert abs(d - e[2] - 2 * math.pi * k) < 1e-12  # same angle modulo 2 pi
    assert k in (-1, 0, 1)


def test_attitude_error_yaw_across_pi():
    e = attitude_error((0.0, 0.0, 3.1), (0.0, 0.0, -3.1))
    assert e[2] == pytest.approx(6.2 - 2 * math.pi, abs=1e-15)
    e = attitude_error((0.0, 0.0, -3.1), (0.0, 0.0, 3.1))
    assert e[2] == pytest.approx(2 * math.pi - 6.2, abs=1e-15)
    assert wrap_pi(math.pi) == -math.pi
    assert wrap_pi(0.25) == 0.25
    assert wrap_pi(7 * math.pi / 2) == pytest.approx(-math.pi / 2, abs=1e-15)


@SETTINGS
@given(phi=angle, theta=pitch, eta_err=vec3, a2d_dot=vec3, c3=gain)
def test_virtual_rate_3_17(phi, theta, eta_err, a2d_dot, c3):
    Hi = np.linalg.inv(H_np(phi, theta))
    want = Hi @ (-c3 * np.array(eta_err) + np.array(a2d_dot))
    got = virtual_rate(phi, theta, eta_err, a2d_dot, c3)
    np.testing.assert_allclose(got, want, atol=1e-11 * (1.0 + c3) / math.cos(theta) ** 2)
    # and H alpha_3 is the commanded Euler-rate
    np.testing.assert_allclose(H_np(phi, theta) @ np.array(got),
                               -c3 * np.array(eta_err) + np.array(a2d_dot),
                               atol=1e-11 * (1.0 + c3) / math.cos(theta) ** 2)


@SETTINGS
@given(phi=angle, theta=pitch, omega=vec3, eta_err=vec3, a3d=vec3, a3d_dot=vec3, J=inertia,
       c4=gain)
def test_torque_3_20(phi, theta, omega, eta_err, a3d, a3d_dot, J, c4):
    w, Jm = np.array(omega), np.diag(J)
    w_err = w - np.array(a3d)
    want = Jm @ (-c4 * w_err + np.array(a3d_dot) - H_np(phi, theta).T @ np.array(eta_err)) \
        + np.cross(w, Jm @ w)
    got = torque(phi, theta, omega, eta_err, a3d, a3d_dot, J, c4)
    np.testing.assert_allclose(got, want, atol=1e-12 * (1.0 + c4) / math.cos(theta) * 100)


@SETTINGS
@given(phi=angle, theta=pitch, psi=angle, omega=vec3, eta_err=vec3, a3d=vec3, a3d_dot=vec3,
       J=inertia, c4=gain)
def test_closed_rate_loop_through_plant(phi, theta, psi, omega, eta_err, a3d, a3d_dot, J, c4):
    """J w' from the plant with tau of (3.20) equals J(-c4 w~ + alpha_3d' - H^T eta~)."""
    tau = torque(phi, theta, omega, eta_err, a3d, a3d_dot, J, c4)
    s = make_state(eta=(phi, theta, psi), omega=omega)
    dw = np.array(derivatives(s, 0.0, tau, PlantParams(m=1.0, g=9.8, J=J))[9:12])
    w_err = np.array(omega) - np.array(a3d)
    want = -c4 * w_err + np.array(a3d_dot) - H_np(phi, theta).T @ np.array(eta_err)
    scale = 1.0 + np.abs(want).max() + np.abs(np.array(omega)).max() ** 2 * max(J) / min(J)
    np.testing.assert_allclose(np.array(J) * dw, np.array(J) * want, rtol=0,
                               atol=1e-12 * scale * max(J))
    # equivalently, the error dynamics of (4.14): d/dt w~ = -c4 w~ - H^T eta~ (alpha_3d' known)
    np.testing.assert_allclose(dw - np.array(a3d_dot),
                               -c4 * w_err - H_np(phi, theta).T @ np.array(eta_err),
                               rtol=0, atol=1e-12 * scale)


def test_lyapunov_3_21_rate_loop():
    """V_w = |eta~|^2/2 + |w~|^2/2 with eta~' = H(w~ + alpha_3 + b2) - alpha_2d' and (3.17),
    (3.20): V_w' = -c3 |eta~|^2 - c4 |w~|^2 + eta~' H b2 (b2 = alpha_3d - alpha_3)."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        phi, theta = rng.uniform(-1, 1, 2)
        eta_err, a2d_dot, a3d, a3d_dot, omega = rng.uniform(-1, 1, (5, 3))
        c3, c4 = rng.uniform(0.1, 3, 2)
        Hm = H_np(phi, theta)
        alpha3 = np.array(virtual_rate(phi, theta, tuple(eta_err), tuple(a2d_dot), c3))
        b2 = a3d - alpha3
        w_err = omega - a3d
        eta_err_dot = Hm @ omega - a2d_dot  # eta' - alpha_2d'
        J = (0.005, 0.007, 0.009)
        tau = torque(phi, theta, tuple(omega), tuple(eta_err), tuple(a3d), tuple(a3d_dot), J, c4)
        s = make_state(eta=(phi, theta, 0.3), omega=omega)
        dw = np.array(derivatives(s, 0.0, tau, PlantParams(2.0, 9.8, J))[9:12])
        Vdot = eta_err @ eta_err_dot + w_err @ (dw - a3d_dot)
        want = -c3 * eta_err @ eta_err - c4 * w_err @ w_err + eta_err @ Hm @ b2
        assert Vdot == pytest.approx(want, abs=1e-10)
