"""Tests for fcu.control.filters: the double dynamic filter (3.15).

The continuous filter is written out here (zeta_1' = kappa (zeta_2 - zeta_1),
zeta_2' = kappa (alpha - zeta_2)) and integrated with scipy, independently of the module.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from fcu.control.filters import filter_derivatives, filter_output_rate, filter_step

SETTINGS = settings(max_examples=100, deadline=None, derandomize=True)

val = st.floats(-3.0, 3.0, allow_nan=False)
vec3 = st.tuples(val, val, val)


def rhs(kappa, alpha):
    alpha = np.asarray(alpha, dtype=float)

    def f(t, y):
        z1, z2 = y[:3], y[3:]
        return np.concatenate([kappa * (z2 - z1), kappa * (alpha - z2)])

    return f


def run(kappa, z1, z2, alpha, h, n):
    for _ in range(n):
        z1, z2 = filter_step(kappa, z1, z2, alpha, h)
    return np.array(z1), np.array(z2)


def test_steady_state_constant_input():
    kappa, alpha = 20.0, (0.3, -1.2, 2.5)
    z1, z2 = run(kappa, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), alpha, 0.01, 300)  # kappa t = 60
    np.testing.assert_allclose(z1, alpha, atol=1e-12)
    np.testing.assert_allclose(z2, alpha, atol=1e-12)
    np.testing.assert_allclose(filter_output_rate(kappa, tuple(z1), tuple(z2)), 0.0, atol=1e-10)


def test_constant_input_is_a_fixed_point():
    alpha = (0.3, -1.2, 2.5)
    for h in (1e-4, 0.01, 1.0, 100.0):
        z1, z2 = filter_step(20.0, alpha, alpha, alpha, h)
        assert z1 == alpha and z2 == alpha


@pytest.mark.parametrize("kappa", [5.0, 20.0, 80.0])
def test_ramp_lag_two_over_kappa(kappa):
    """alpha = a t: zeta_1 -> a (t - 2/kappa), zeta_2 -> a (t - 1/kappa), alpha_d' -> a."""
    a = np.array([0.7, -1.3, 2.0])
    h = 1e-3
    n = int(round(60.0 / kappa / h))  # kappa t = 60: transients (1 + kappa t) e^-kappa t ~ 0
    z1, z2 = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for i in range(n):
        alpha = tuple(a * (i + 0.5) * h)  # input held at the mid-point of each step
        z1, z2 = filter_step(kappa, z1, z2, alpha, h)
    t = n * h
    tol = 1e-6 * kappa * np.abs(a).max()
    np.testing.assert_allclose(z1, a * (t - 2.0 / kappa), atol=tol)
    np.testing.assert_allclose(z2, a * (t - 1.0 / kappa), atol=tol)
    np.testing.assert_allclose(filter_output_rate(kappa, z1, z2), a, atol=tol * kappa)


def test_ramp_continuous_reference():
    """The continuous filter itself (scipy) from rest: zeta_1 = a (t - 2/k) + a (2/k + t) e^-kt."""
    kappa, a = 20.0, np.array([0.7, -1.3, 2.0])

    def f(t, y):
        z1, z2 = y[:3], y[3:]
        return np.concatenate([kappa * (z2 - z1), kappa * (a * t - z2)])

    T = 1.5
    sol = solve_ivp(f, (0.0, T), np.zeros(6), method="DOP853", rtol=1e-12, atol=1e-14)
    z1 = a * (T - 2 / kappa) + a * (2 / kappa + T) * math.exp(-kappa * T)
    np.testing.assert_allclose(sol.y[:3, -1], z1, atol=1e-10)
    np.testing.assert_allclose(kappa * (sol.y[3:, -1] - sol.y[:3, -1]), a, atol=1e-9)


@SETTINGS
@given(kappa=st.floats(0.01, 1e4), kh=st.one_of(st.floats(1e-4, 50.0), st.just(50.0)),
       z1=vec3, z2=vec3, alpha=vec3)
def test_filter_step_matches_continuous_filter(kappa, kh, z1, z2, alpha):
    h = kh / kappa
    got1, got2 = filter_step(kappa, z1, z2, alpha, h)
    # integrate in scaled time tau = kappa t (same trajectory, kappa = 1)
    sol = solve_ivp(rhs(1.0, alpha), (0.0, kh), np.array(z1 + z2), method="DOP853",
                    rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(got1, sol.y[:3, -1], atol=1e-10)
    np.testing.assert_allclose(got2, sol.y[3:, -1], atol=1e-10)


@pytest.mark.parametrize("kappa,h", [(20.0, 2.5), (1e4, 5e-3), (0.5, 100.0)])
def test_filter_step_stiff_kappa_h_50(kappa, h):
    assert kappa * h == pytest.approx(50.0)
    z1, z2, alpha = (1.0, -2.0, 0.5), (-0.5, 3.0, 0.0), (0.2, 0.4, -0.6)
    got1, got2 = filter_step(kappa, z1, z2, alpha, h)
    sol = solve_ivp(rhs(kappa, alpha), (0.0, h), np.array(z1 + z2), method="DOP853",
                    rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(got1, sol.y[:3, -1], atol=1e-10)
    np.testing.assert_allclose(got2, sol.y[3:, -1], atol=1e-10)
    np.testing.assert_allclose(got1, alpha, atol=1e-15)  # (1 + 50) e^-50 ~ 1e-20


@SETTINGS
@given(kh=st.floats(1e-3, 50.0), n=st.integers(1, 40))
def test_step_from_rest_no_overshoot(kh, n):
    """Critically damped: a unit step from rest rises monotonically to 1, never beyond."""
    kappa = 20.0
    h = kh / kappa
    z1, z2 = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    prev = 0.0
    for _ in range(n):
        z1, z2 = filter_step(kappa, z1, z2, (1.0, 1.0, 1.0), h)
        assert prev - 1e-15 <= z1[0] <= 1.0
        assert 0.0 <= z2[0] <= 1.0
        assert filter_output_rate(kappa, z1, z2)[0] >= 0.0
        prev = z1[0]
    t = n * h
    assert z1[0] == pytest.approx(1.0 - (1.0 + kappa * t) * math.exp(-kappa * t), abs=1e-12)


@SETTINGS
@given(kappa=st.floats(0.01, 1e4), z1=vec3, z2=vec3, alpha=vec3)
def test_filter_derivatives_formula(kappa, z1, z2, alpha):
    d1, d2 = filter_derivatives(kappa, z1, z2, alpha)
    a1, a2, aa = map(np.array, (z1, z2, alpha))
    np.testing.assert_allclose(d1, kappa * (a2 - a1), rtol=1e-15, atol=1e-15 * kappa)
    np.testing.assert_allclose(d2, kappa * (aa - a2), rtol=1e-15, atol=1e-15 * kappa)
    np.testing.assert_allclose(filter_output_rate(kappa, z1, z2), kappa * (a2 - a1),
                               rtol=1e-15, atol=1e-15 * kappa)
    # and the derivatives are the h -> 0 slope of filter_step
    h = 1e-7 / kappa
    s1, s2 = filter_step(kappa, z1, z2, alpha, h)
    np.testing.assert_allclose((np.array(s1) - a1) / h, d1, atol=1e-5 * kappa)
    np.testing.assert_allclose((np.array(s2) - a2) / h, d2, atol=1e-5 * kappa)
