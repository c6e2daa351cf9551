"""Tests for sim_bridge.plant: the rigid-body model (2.1) and its RK4 integrator.

The right-hand side is rebuilt here with numpy (R from elementary rotations, H as printed,
omega x J omega with numpy.cross), and the integrator is checked against exact solutions and
against a tight scipy solve_ivp reference.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from sim_bridge.plant import PlantParams, VehicleState, derivatives, make_state, rk4_step

SETTINGS = settings(max_examples=100, deadline=None, derandomize=True)

val = st.floats(-3.0, 3.0, allow_nan=False)
vec3 = st.tuples(val, val, val)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
pitch = st.floats(-math.pi / 2 + 0.05, math.pi / 2 - 0.05, allow_nan=False)
params = st.builds(PlantParams, m=st.floats(0.1, 10.0), g=st.floats(1.0, 20.0),
                   J=st.tuples(*(st.floats(1e-3, 0.5),) * 3))


def R_np(phi, theta, psi):
    cf, sf, ct, s_t, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                               math.cos(psi), math.sin(psi))
    Rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1.0]])
    Ry = np.array([[ct, 0, s_t], [0, 1.0, 0], [-s_t, 0, ct]])
    Rx = np.array([[1.0, 0, 0], [0, cf, -sf], [0, sf, cf]])
    return Rz @ Ry @ Rx


def H_np(phi, theta):
    sf, cf, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def rhs_np(s, u, tau, P: PlantParams) -> np.ndarray:
    """(2.1) written with numpy, independently of the module."""
    s = np.asarray(s, dtype=float)
    v, eta, w = s[3:6], s[6:9], s[9:12]
    e3 = np.array([0.0, 0.0, 1.0])
    Jm = np.diag(P.J)
    vdot = (u * R_np(*eta) @ e3 - P.m * P.g * e3) / P.m
    etadot = H_np(eta[0], eta[1]) @ w
    wdot = np.linalg.solve(Jm, -np.cross(w, Jm @ w) + np.asarray(tau))
    return np.concatenate([v, vdot, etadot, wdot])


@SETTINGS
@given(r=vec3, v=vec3, phi=angle, theta=pitch, psi=angle, w=vec3, u=st.floats(0.0, 100.0),
       tau=vec3, P=params)
def test_derivatives_match_2_1(r, v, phi, theta, psi, w, u, tau, P):
    s = make_state(r, v, (phi, theta, psi), w)
    got = np.array(derivatives(s, u, tau, P))
    want = rhs_np(s, u, tau, P)
    scale = 1.0 + np.abs(want).max()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)


def test_make_state_layout():
    s = make_state((1, 2, 3), (4, 5, 6), (7, 8, 9), (10, 11, 12))
    assert s == tuple(float(i) for i in range(1, 13))
    assert all(isinstance(x, float) for x in s)


@pytest.mark.parametrize("dt,substeps", [(0.01, 1), (0.1, 1), (0.5, 3)])
def test_free_fall_exact(dt, substeps):
    P = PlantParams.default()
    z0, vz0 = 10.0, 1.5
    s = make_state(r=(1.0, -2.0, z0), v=(0.3, 0.0, vz0), eta=(0.2, -0.1, 0.5))
    n = 40
    for _ in range(n):
        s = rk4_step(s, 0.0, (0.0, 0.0, 0.0), P, dt, substeps)
    t = n * dt
    assert s[2] == pytest.approx(z0 + vz0 * t - 0.5 * P.g * t * t, abs=1e-10)
    assert s[5] == pytest.approx(vz0 - P.g * t, abs=1e-11)
    assert s[0] == pytest.approx(1.0 + 0.3 * t, abs=1e-11)
    assert s[6:9] == (0.2, -0.1, 0.5)  # no rates, no torque: the attitude does not move


def test_hover_stays():
    P = PlantParams.default()
    s0 = make_state(r=(0.5, -1.0, 2.0), eta=(0.0, 0.0, 0.8))
    s = s0
    for _ in range(1000):
        s = rk4_step(s, P.m * P.g, (0.0, 0.0, 0.0), P, 0.01)
    np.testing.assert_allclose(s, s0, atol=1e-12)


@pytest.mark.parametrize("J,w0", [((0.005, 0.005, 0.005), (1.0, -2.0, 0.5)),
                                  ((0.004, 0.004, 0.009), (0.0, 0.0, 3.0)),
                                  ((0.003, 0.007, 0.011), (0.0, 2.5, 0.0))])
def test_torque_free_body_keeps_omega(J, w0):
    """Spherical body: any omega; axisymmetric or principal axis: spin about that axis."""
    P = PlantParams(2.0, 9.8, J)
    s = make_state(eta=(0.1, 0.2, 0.3), omega=w0)
    for _ in range(200):
        s = rk4_step(s, P.m * P.g, (0.0, 0.0, 0.0), P, 0.005)
    np.testing.assert_allclose(s[9:12], w0, atol=1e-13)


def test_torque_free_asymmetric_conserves_energy_and_momentum():
    P = PlantParams(2.0, 9.8, (0.003, 0.007, 0.011))
    w0 = np.array([1.0, 0.3, -0.7])
    s = make_state(omega=tuple(w0))
    for _ in range(500):
        s = rk4_step(s, 0.0, (0.0, 0.0, 0.0), P, 0.002)
    J, w = np.array(P.J), np.array(s[9:12])
    assert 0.5 * J @ (w * w) == pytest.approx(0.5 * J @ (w0 * w0), rel=1e-9)
    assert np.linalg.norm(J * w) == pytest.approx(np.linalg.norm(J * w0), rel=1e-9)
    assert not np.allclose(w, w0, atol=1e-3)  # it really tumbles


def _reference(s0, u, tau, P, T):
    sol = solve_ivp(lambda t, y: rhs_np(y, u, tau, P), (0.0, T), np.array(s0),
                    method="DOP853", rtol=1e-13, atol=1e-13)
    return sol.y[:, -1]


def test_rk4_fourth_order():
    P = PlantParams(2.0, 9.8, (0.004, 0.006, 0.008))
    s0 = make_state(r=(0.0, 0.0, 1.0), v=(0.5, -0.3, 0.2), eta=(0.2, -0.15, 0.4),
                    omega=(1.5, -1.0, 0.8))
    u, tau, T = 21.0, (2e-3, -1e-3, 1.5e-3), 1.0
    ref = _reference(s0, u, tau, P, T)
    errs = []
    for n in (20, 40, 80):
        s = s0
        for _ in range(n):
            s = rk4_step(s, u, tau, P, T / n)
        errs.append(np.abs(np.array(s) - ref).max())
    assert errs[-1] > 1e-10  # well above the reference's own error
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    for p in orders:
        assert 3.7 < p < 4.3, (errs, orders)


@SETTINGS
@given(phi=st.floats(-1.0, 1.0), theta=st.floats(-1.0, 1.0), psi=angle, w=vec3,
       u=st.floats(0.0, 40.0), tau=st.tuples(*(st.floats(-0.01, 0.01),) * 3),
       dt=st.floats(1e-4, 0.05), n=st.integers(2, 5))
def test_substeps_equivalence(phi, theta, psi, w, u, tau, dt, n):
    P = PlantParams.default()
    s0 = make_state(r=(1.0, 2.0, 3.0), v=(0.1, -0.2, 0.3), eta=(phi, theta, psi), omega=w)
    a = rk4_step(s0, u, tau, P, dt, substeps=n)
    b = s0
    for _ in range(n):
        b = rk4_step(b, u, tau, P, dt / n)
    assert a == b


def rk4_textbook(s, u, tau, P: PlantParams, h: float):
    """One classical RK4 step written plainly: the reference the fast rk4_step must equal."""
    k1 = derivatives(s, u, tau, P)
    k2 = derivatives(tuple(x + 0.5 * h * d for x, d in zip(s, k1)), u, tau, P)
    k3 = derivatives(tuple(x + 0.5 * h * d for x, d in zip(s, k2)), u, tau, P)
    k4 = derivatives(tuple(x + h * d for x, d in zip(s, k3)), u, tau, P)
    return tuple(x + (h / 6.0) * (a + 2.0 * b + 2.0 * c + d)
                 for x, a, b, c, d in zip(s, k1, k2, k3, k4))


@SETTINGS
@given(r=vec3, v=vec3, phi=angle, theta=pitch, psi=angle, w=vec3, u=st.floats(0.0, 100.0),
       tau=vec3, P=params, dt=st.floats(1e-5, 0.05))
def test_rk4_step_is_bit_identical_to_the_textbook_form(r, v, phi, theta, psi, w, u, tau, P,
                                                        dt):
    s = make_state(r, v, (phi, theta, psi), w)
    got = rk4_step(s, u, tau, P, dt)
    assert type(got) is VehicleState and got == rk4_textbook(s, u, tau, P, dt)
