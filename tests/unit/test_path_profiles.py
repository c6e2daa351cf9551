"""Tests for fcu.reference.path and fcu.reference.profiles.

Every analytic derivative is compared against central finite differences of the value, and the
paper's Section 5 path, speed assignment and yaw reference against their closed forms written
out here. The bounds (second_derivative_bound, min_tangent_norm) are checked against dense
numpy sampling with an evaluator written independently in this file.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fcu.reference.path import (
    FUNCTIONS,
    Axis,
    Path,
    Term,
    axis_derivatives_array,
    axis_eval,
    min_tangent_norm,
    path_eval,
    second_derivative_bound,
)
from fcu.reference.profiles import SpeedProfile, YawReference, speed_eval, yaw_eval

SETTINGS = settings(max_examples=100, deadline=None, derandomize=True)

PAPER_PATH = Path(
    x=Axis(0.0, (Term("cos", 1.0, 0.1),)),
    y=Axis(0.0, (Term("sin", 2.0, 0.1),)),
    z=Axis(1.0, (Term("atan", 2.0, 0.2),)),
)

# --------------------------------------------------------------------------------------------
# Independent numpy evaluator of a path axis (value, first, second derivative)
# --------------------------------------------------------------------------------------------

_NP_F = {
    "lin": (lambda s: s, lambda s: np.ones_like(s), lambda s: np.zeros_like(s)),
    "sin": (np.sin, np.cos, lambda s: -np.sin(s)),
    "cos": (np.cos, lambda s: -np.sin(s), lambda s: -np.cos(s)),
    "atan": (np.arctan, lambda s: 1.0 / (1.0 + s * s), lambda s: -2.0 * s / (1.0 + s * s) ** 2),
    "tanh": (np.tanh, lambda s: 1.0 / np.cosh(s) ** 2,
             lambda s: -2.0 * np.tanh(s) / np.cosh(s) ** 2),
}


def np_axis(axis: Axis, rho: np.ndarray, order: int) -> np.ndarray:
    rho = np.asarray(rho, dtype=float)
    out = np.full_like(rho, axis.const if order == 0 else 0.0)
    for t in axis.terms:
        out = out + t.a * t.b ** order * _NP_F[t.f][order](t.b * rho + t.c)
    return out


def np_path(path: Path, rho: np.ndarray, order: int) -> np.ndarray:
    """(3, N) array of the order-th derivative of r_d at the points rho."""
    return np.stack([np_axis(a, rho, order) for a in path.axes()])


def value(path: Path, rho: float) -> np.ndarray:
    return np.array(path_eval(path, rho)[0])


def d1(path: Path, rho: float) -> np.ndarray:
    return np.array(path_eval(path, rho)[1])


def d2(path: Path, rho: float) -> np.ndarray:
    return np.array(path_eval(path, rho)[2])


def central(fun, x: float, h: float) -> np.ndarray:
    return (np.asarray(fun(x + h)) - np.asarray(fun(x - h))) / (2.0 * h)


def second_central(fun, x: float, h: float) -> np.ndarray:
    return (np.asarray(fun(x + h)) - 2.0 * np.asarray(fun(x)) + np.asarray(fun(x - h))) / h**2


# --------------------------------------------------------------------------------------------
# Strategies
# --------------------------------------------------------------------------------------------

coef_a = st.floats(-3.0, 3.0, allow_nan=False)
coef_b = st.floats(-2.0, 2.0, allow_nan=False)
coef_c = st.floats(-3.0, 3.0, allow_nan=False)
rhos = st.floats(-20.0, 20.0, allow_nan=False)
terms = st.builds(Term, st.sampled_from(FUNCTIONS), coef_a, coef_b, coef_c)
axes = st.builds(Axis, st.floats(-5.0, 5.0, allow_nan=False),
                 st.lists(terms, min_size=0, max_size=4).map(tuple))
paths = st.builds(Path, axes, axes, axes)


def _fd_check(path: Path, rho: float) -> None:
    h = 1e-5
    r1 = d1(path, rho)
    r2 = d2(path, rho)
    scale1 = 1.0 + np.abs(r1).max()
    scale2 = 1.0 + np.abs(r2).max()
    np.testing.assert_allclose(r1, central(lambda x: value(path, x), rho, h),
                               rtol=0, atol=1e-7 * scale1 * 10)
    np.testing.assert_allclose(r2, central(lambda x: d1(path, x), rho, h),
                               rtol=0, atol=1e-7 * scale2 * 10)
    # Second difference of the value itself (independent of r_d^rho), looser tolerance.
    np.testing.assert_allclose(r2, second_central(lambda x: value(path, x), rho, 1e-3),
                               rtol=0, atol=1e-4 * scale2 * 10)


@pytest.mark.parametrize("f", FUNCTIONS)
@SETTINGS
@given(a=coef_a, b=coef_b, c=coef_c, rho=rhos)
def test_single_term_derivatives_match_finite_differences(f, a, b, c, rho):
    ax = Axis(0.3, (Term(f, a, b, c),))
    _fd_check(Path(ax, ax, ax), rho)


@SETTINGS
@given(path=paths, rho=rhos)
def test_multi_term_derivatives_match_finite_differences(path, rho):
    _fd_check(path, rho)


@SETTINGS
@given(path=paths, rho=st.lists(rhos, min_size=1, max_size=20))
def test_axis_derivatives_array_matches_axis_eval(path, rho):
    """The array form used by the dense checks and the controller's scalar form agree."""
    r = np.array(rho)
    for axis in path.axes():
        d1, d2 = axis_derivatives_array(axis, r)
        for i, x in enumerate(rho):
            _, e1, e2 = axis_eval(axis, x)
            assert d1[i] == pytest.approx(e1, rel=1e-12, abs=1e-12)
            assert d2[i] == pytest.approx(e2, rel=1e-12, abs=1e-12)


@SETTINGS
@given(path=paths, rho=rhos)
def test_path_eval_matches_independent_numpy_evaluator(path, rho):
    r0, r1, r2 = path_eval(path, rho)
    for order, got in enumerate((r0, r1, r2)):
        want = np_path(path, np.array([rho]), order)[:, 0]
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("rho", [0.0, 1.0, -3.5, 7.25, 31.4159, -100.0])
def test_paper_path_closed_form(rho):
    r0, r1, r2 = path_eval(PAPER_PATH, rho)
    q = 1.0 + 0.04 * rho * rho
    want0 = [math.cos(0.1 * rho), 2.0 * math.sin(0.1 * rho), 1.0 + 2.0 * math.atan(0.2 * rho)]
    want1 = [-0.1 * math.sin(0.1 * rho), 0.2 * math.cos(0.1 * rho), 0.4 / q]
    want2 = [-0.01 * math.cos(0.1 * rho), -0.02 * math.sin(0.1 * rho), -0.032 * rho / q**2]
    np.testing.assert_allclose(r0, want0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(r1, want1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(r2, want2, rtol=0, atol=1e-15)


def test_paper_path_start_point():
    r0, r1, _ = path_eval(PAPER_PATH, 0.0)
    assert r0 == (1.0, 0.0, 1.0)
    np.testing.assert_allclose(r1, [0.0, 0.2, 0.4], atol=1e-16)


def test_unknown_function_rejected():
    with pytest.raises(ValueError):
        Term("exp", 1.0, 1.0)


# --------------------------------------------------------------------------------------------
# Bounds
# --------------------------------------------------------------------------------------------


@SETTINGS
@given(path=paths, rho=rhos)
def test_second_derivative_bound_bounds(path, rho):
    bound = second_derivative_bound(path)
    grid = np.linspace(rho - 10.0, rho + 10.0, 501)
    norms = np.linalg.norm(np_path(path, grid, 2), axis=0)
    assert norms.max() <= bound * (1.0 + 1e-12) + 1e-12
    assert np.linalg.norm(path_eval(path, rho)[2]) <= bound * (1.0 + 1e-12) + 1e-12


@pytest.mark.parametrize("f", FUNCTIONS)
def test_second_derivative_bound_tight_for_one_term(f):
    """For a single term the bound is the true sup |a b^2 f''|, so it must be attained."""
    a, b, c = -1.7, 1.3, 0.4
    path = Path(Axis(0.0, (Term(f, a, b, c),)), Axis(), Axis())
    grid = np.linspace(-20.0, 20.0, 200001)
    dense = np.abs(np_axis(path.x, grid, 2)).max()
    bound = second_derivative_bound(path)
    assert bound >= dense - 1e-12
    assert bound == pytest.approx(dense, rel=1e-6, abs=1e-12)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(path=paths, lo=st.floats(-20.0, 20.0), span=st.floats(0.1, 30.0))
def test_min_tangent_norm_is_a_lower_bound(path, lo, span):
    hi = lo + span
    n = 201
    lb, where = min_tangent_norm(path, lo, hi, n=n)
    grid = np.linspace(lo, hi, 50001)
    norms = np.linalg.norm(np_path(path, grid, 1), axis=0)
    dense_min = norms.min()
    M = second_derivative_bound(path)
    h, h_dense = span / (n - 1), span / (len(grid) - 1)
    assert lb <= dense_min + 1e-12
    # not vacuous: at most (M h / 2) below the true minimum
    assert lb >= dense_min - M * (h + h_dense) / 2.0 - 1e-9
    assert lo - 1e-12 <= where <= hi + 1e-12
    assert np.linalg.norm(d1(path, where)) - lb <= M * h / 2.0 + 1e-12


def test_min_tangent_norm_flags_vanishing_tangent():
    path = Path(Axis(0.0, (Term("cos", 1.0, 1.0),)), Axis(), Axis())  # r' = -sin(rho)
    lb, where = min_tangent_norm(path, -1.0, 1.0)
    assert lb <= 0.0
    assert abs(where) < 1e-3
    # same path on a window where the tangent stays away from zero
    lb2, _ = min_tangent_norm(path, 0.5, 2.5)
    assert 0.0 < lb2 <= math.sin(0.5) + 1e-12
    assert lb2 == pytest.approx(math.sin(0.5), abs=1e-3)


def test_min_tangent_norm_paper_path():
    lb, _ = min_tangent_norm(PAPER_PATH, -200.0, 200.0, n=4001)
    grid = np.linspace(-200.0, 200.0, 400001)
    dense_min = np.linalg.norm(np_path(PAPER_PATH, grid, 1), axis=0).min()
    assert 0.0 < lb <= dense_min


def test_min_tangent_norm_degenerate_interval():
    lb, where = min_tangent_norm(PAPER_PATH, 3.0, 3.0)
    assert where == 3.0
    assert lb == pytest.approx(np.linalg.norm(d1(PAPER_PATH, 3.0)), rel=1e-15)


# --------------------------------------------------------------------------------------------
# Speed assignment
# --------------------------------------------------------------------------------------------

profiles = st.builds(
    SpeedProfile,
    mode=st.sampled_from(("rate", "speed")),
    amp=st.floats(-2.0, 2.0),
    omega=st.floats(-1.0, 1.0),
    phase=st.floats(-3.0, 3.0),
    bias=st.floats(-1.0, 1.0),
)


def explicit_vs(sp: SpeedProfile, path: Path, rho: float, t: float) -> float:
    """v_s(rho, t) built directly from the definition (module docstring of profiles)."""
    s = sp.bias + sp.amp * math.sin(sp.omega * t + sp.phase)
    if sp.mode == "rate":
        return s
    return s / float(np.linalg.norm(d1(path, rho)))


@SETTINGS
@given(sp=profiles, path=paths, rho=rhos, t=st.floats(0.0, 200.0))
def test_speed_eval_matches_finite_differences(sp, path, rho, t):
    r1 = d1(path, rho)
    if np.linalg.norm(r1) < 0.05 or np.linalg.norm(r1) > 1e3:
        return  # speed mode is undefined near a vanishing tangent (caller guarantees > 0)
    rd1 = tuple(path_eval(path, rho)[1])
    rd2 = tuple(path_eval(path, rho)[2])
    vs, vs_rho, vs_t = speed_eval(sp, rd1, rd2, t)
    assert vs == pytest.approx(explicit_vs(sp, path, rho, t), rel=1e-12, abs=1e-14)
    h = 1e-5
    fd_rho = (explicit_vs(sp, path, rho + h, t) - explicit_vs(sp, path, rho - h, t)) / (2 * h)
    fd_t = (explicit_vs(sp, path, rho, t + h) - explicit_vs(sp, path, rho, t - h)) / (2 * h)
    scale = 1.0 + abs(vs) / np.linalg.norm(r1) ** 2 * (1.0 + np.linalg.norm(rd2)) ** 2
    assert vs_rho == pytest.approx(fd_rho, abs=1e-6 * scale)
    assert vs_t == pytest.approx(fd_t, abs=1e-6 * (1.0 + abs(vs)))
    if sp.mode == "rate":
        assert vs_rho == 0.0


@pytest.mark.parametrize("rho,t", [(0.0, 0.0), (0.0, 10.0), (5.0, 31.0), (-12.0, 77.0)])
def test_paper_speed_assignment(rho, t):
    sp = SpeedProfile(mode="speed", amp=0.2, omega=0.05)
    q = 1.0 + 0.04 * rho * rho
    r1 = np.array([-0.1 * math.sin(0.1 * rho), 0.2 * math.cos(0.1 * rho), 0.4 / q])
    r2 = np.array([-0.01 * math.cos(0.1 * rho), -0.02 * math.sin(0.1 * rho),
                   -0.032 * rho / q**2])
    n = np.linalg.norm(r1)
    vs, vs_rho, vs_t = speed_eval(sp, tuple(r1), tuple(r2), t)
    assert vs == pytest.approx(0.2 * math.sin(0.05 * t) / n, rel=1e-13, abs=1e-16)
    assert vs_t == pytest.approx(0.2 * 0.05 * math.cos(0.05 * t) / n, rel=1e-13, abs=1e-16)
    assert vs_rho == pytest.approx(-0.2 * math.sin(0.05 * t) * float(r1 @ r2) / n**3,
                                   rel=1e-12, abs=1e-16)


def test_speed_mode_rejected():
    with pytest.raises(ValueError):
        SpeedProfile(mode="fast")


# --------------------------------------------------------------------------------------------
# Yaw reference
# --------------------------------------------------------------------------------------------

yaws = st.builds(YawReference, amp=st.floats(-3.0, 3.0), omega=st.floats(-2.0, 2.0),
                 phase=st.floats(-3.0, 3.0), bias=st.floats(-3.0, 3.0))


@SETTINGS
@given(yr=yaws, t=st.floats(0.0, 500.0))
def test_yaw_eval_derivatives_match_finite_differences(yr, t):
    def psi(x):
        return yr.bias + yr.amp * math.cos(yr.omega * x + yr.phase)

    p0, p1, p2 = yaw_eval(yr, t)
    assert p0 == pytest.approx(psi(t), abs=1e-13)
    h = 1e-4
    assert p1 == pytest.approx((psi(t + h) - psi(t - h)) / (2 * h), abs=1e-7)
    assert p1 == pytest.approx((yaw_eval(yr, t + h)[0] - yaw_eval(yr, t - h)[0]) / (2 * h),
                               abs=1e-7)
    assert p2 == pytest.approx((yaw_eval(yr, t + h)[1] - yaw_eval(yr, t - h)[1]) / (2 * h),
                               abs=1e-7)
    assert p2 == pytest.approx((psi(t + h) - 2 * psi(t) + psi(t - h)) / h**2, abs=1e-4)


@pytest.mark.parametrize("t", [0.0, 1.0, 15.7, 100.0])
def test_paper_yaw_reference(t):
    p0, p1, p2 = yaw_eval(YawReference(amp=0.1, omega=0.1), t)
    assert p0 == pytest.approx(0.1 * math.cos(0.1 * t), abs=1e-16)
    assert p1 == pytest.approx(-0.01 * math.sin(0.1 * t), abs=1e-16)
    assert p2 == pytest.approx(-0.001 * math.cos(0.1 * t), abs=1e-16)
