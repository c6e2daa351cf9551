"""Tests for fcu.reference.spline: the natural cubic waypoint spline and the mission speed.

The spline is checked against its defining properties (interpolation, C² continuity, natural
ends, linear extension), against central finite differences of its own value, and against
scipy.interpolate.CubicSpline(bc_type="natural") on the same chord-length knots. The bounds are
checked against dense sampling. MissionSpeed's analytic v_s^rho is checked against finite
differences of v_s along the path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline

from fcu.reference.spline import MissionSpeed, SplinePath

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True)

SQUARE = [(0, 0, 1), (2, 0, 1), (2, 2, 1), (0, 2, 1), (0, 0, 1)]
BACKTRACK = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.01)]

coord = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord, coord)


@st.composite
def waypoint_lists(draw, min_size: int = 2, max_size: int = 7) -> list[tuple[float, ...]]:
    """Waypoints with every chord at least 0.2 m (so the spline is well conditioned)."""
    pts = draw(st.lists(point, min_size=min_size, max_size=max_size))
    for a, b in zip(pts, pts[1:]):
        assume(math.dist(a, b) >= 0.2)
    return pts


def arr(path: SplinePath, rho: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r, r1, r2 = path.eval(rho)
    return np.array(r), np.array(r1), np.array(r2)


def dense(path: SplinePath, n_per_seg: int = 200) -> np.ndarray:
    k = path.knots
    return np.unique(np.concatenate(
        [np.linspace(k[i], k[i + 1], n_per_seg) for i in range(len(k) - 1)]))


# -------------------------------------------------------------------------------- spline


def test_square_knots_are_chord_lengths():
    p = SplinePath(SQUARE)
    assert p.knots == (0.0, 2.0, 4.0, 6.0, 8.0)
    assert p.length == 8.0
    for w, k in zip(SQUARE, p.knots):
        assert p.eval(k)[0] == tuple(float(c) for c in w)


@SETTINGS
@given(pts=waypoint_lists())
def test_passes_through_waypoints_and_is_c2_at_knots(pts):
    p = SplinePath(pts)
    scale = 1.0 + max(abs(c) for w in pts for c in w)
    for w, k in zip(pts, p.knots):
        np.testing.assert_allclose(p.eval(k)[0], w, rtol=0, atol=1e-12 * scale)
    for i in range(1, len(pts) - 1):  # interior knots: left and right limits agree
        left = p.eval_segment(i - 1, p.knots[i])
        right = p.eval_segment(i, p.knots[i])
        curv = 1.0 + p.max_curvature_accel()
        np.testing.assert_allclose(left[0], right[0], rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(left[1], right[1], rtol=0, atol=1e-11 * curv * scale)
        np.testing.assert_allclose(left[2], right[2], rtol=0, atol=1e-10 * curv * scale)


@SETTINGS
@given(pts=waypoint_lists(), d=st.floats(1e-3, 50.0))
def test_natural_ends_and_linear_extension(pts, d):
    p = SplinePath(pts)
    end = p.length
    curv = 1.0 + p.max_curvature_accel()
    # r'' = 0 at both ends, approached from inside
    np.testing.assert_allclose(p.eval_segment(0, 0.0)[2], 0.0, atol=1e-12)
    np.testing.assert_allclose(p.eval_segment(len(pts) - 2, end)[2], 0.0, atol=1e-10 * curv)
    # the end tangents are the segments' one-sided tangents
    np.testing.assert_allclose(p.start_tangent, p.eval_segment(0, 0.0)[1], atol=1e-15)
    np.testing.assert_allclose(p.end_tangent, p.eval_segment(len(pts) - 2, end)[1], atol=1e-12)
    for rho, w, t in ((-d, pts[0], p.start_tangent), (end + d, pts[-1], p.end_tangent)):
        r, r1, r2 = arr(p, rho)
        assert tuple(r2) == (0.0, 0.0, 0.0)
        assert tuple(r1) == t
        off = rho if rho < 0 else rho - end
        np.testing.assert_allclose(r, np.array(w) + off * np.array(t), rtol=0, atol=1e-12 * 60)


def _fd_check(p: SplinePath, rho: float) -> None:
    h = 1e-6
    r, r1, r2 = arr(p, rho)
    fd1 = (arr(p, rho + h)[0] - arr(p, rho - h)[0]) / (2 * h)
    fd2 = (arr(p, rho + h)[1] - arr(p, rho - h)[1]) / (2 * h)
    curv = 1.0 + p.max_curvature_accel()
    # truncation: r''' is piecewise constant (jumps at knots) -> error <= |r'''| h; rounding
    # ~ eps |r| / h.
    np.testing.assert_allclose(r1, fd1, rtol=0, atol=1e-6 * curv * (1.0 + np.abs(r).max()))
    np.testing.assert_allclose(r2, fd2, rtol=0, atol=1e-4 * curv * curv)


@SETTINGS
@given(pts=waypoint_lists(), frac=st.floats(-0.5, 1.5))
def test_derivatives_match_finite_differences(pts, frac):
    p = SplinePath(pts)
    _fd_check(p, frac * p.length)


@SETTINGS
@given(pts=waypoint_lists(min_size=3), off=st.floats(-1e-4, 1e-4), which=st.integers(0, 20))
def test_derivatives_match_finite_differences_near_knots(pts, off, which):
    p = SplinePath(pts)
    _fd_check(p, p.knots[which % len(p.knots)] + off)


@SETTINGS
@given(pts=waypoint_lists())
def test_agrees_with_scipy_natural_cubic_spline(pts):
    p = SplinePath(pts)
    cs = CubicSpline(np.array(p.knots), np.array(pts, dtype=float), bc_type="natural")
    rho = np.linspace(0.0, p.length, 1000)
    ours = np.array([[np.array(v) for v in p.eval(x)] for x in rho])  # (1000, 3 orders, 3 axes)
    scale = 1.0 + np.abs(np.array(pts)).max()
    for order in range(3):
        np.testing.assert_allclose(ours[:, order, :], cs(rho, order), rtol=0,
                                   atol=1e-12 * scale * (1.0 + p.max_curvature_accel()) ** order)


def test_two_waypoints_is_a_straight_line():
    p = SplinePath([(1.0, 2.0, 3.0), (4.0, 6.0, 3.0)])
    assert p.knots == (0.0, 5.0)
    for rho in (-3.0, 0.0, 1.7, 5.0, 9.0):
        r, r1, r2 = p.eval(rho)
        np.testing.assert_allclose(r, (1.0 + 0.6 * rho, 2.0 + 0.8 * rho, 3.0), atol=1e-14)
        np.testing.assert_allclose(r1, (0.6, 0.8, 0.0), atol=1e-15)
        assert r2 == (0.0, 0.0, 0.0)
    bound, _ = p.min_tangent_norm()
    assert 1.0 - 1e-8 < bound <= 1.0
    assert p.max_curvature_accel() == 0.0


def test_collinear_waypoints_give_unit_speed_line():
    p = SplinePath([(0, 0, 0), (0.5, 0, 0), (3, 0, 0), (3.2, 0, 0), (7, 0, 0)])
    for rho in np.linspace(-1.0, 8.0, 91):
        r, r1, r2 = p.eval(float(rho))
        np.testing.assert_allclose(r, (rho, 0, 0), atol=1e-13)
        np.testing.assert_allclose(r1, (1, 0, 0), atol=1e-13)
        np.testing.assert_allclose(r2, (0, 0, 0), atol=1e-12)
    assert 1.0 - 1e-8 < p.min_tangent_norm()[0] <= 1.0


@SETTINGS
@given(pts=waypoint_lists())
def test_tangent_and_curvature_bounds_against_dense_sampling(pts):
    p = SplinePath(pts)
    rho = dense(p)
    r1 = np.array([p.eval(float(x))[1] for x in rho])
    r2 = np.array([p.eval(float(x))[2] for x in rho])
    n1 = np.linalg.norm(r1, axis=1)
    bound, where = p.min_tangent_norm()
    assert bound <= n1.min()
    # the bound is tight (exact minimum, not a sampled one): within the sampling dip
    assert bound >= n1.min() - p.max_curvature_accel() * np.diff(rho).max() - 1e-8
    assert abs(np.linalg.norm(p.eval(where)[1]) - bound) <= 1e-7 * (1.0 + n1.max())
    assert p.max_tangent_norm() >= n1.max()
    n2 = np.linalg.norm(r2, axis=1)
    np.testing.assert_allclose(p.max_curvature_accel(), n2.max(), rtol=1e-12, atol=1e-12)


def test_min_tangent_norm_small_for_backtracking_path():
    p = SplinePath(BACKTRACK)
    bound, where = p.min_tangent_norm()
    rho = np.linspace(0.0, p.length, 20001)
    n1 = np.array([math.hypot(*p.eval(float(x))[1]) for x in rho])
    assert 0.0 <= bound <= n1.min() < 0.02
    assert abs(where - p.knots[1]) < 0.05  # the turnaround is at the middle waypoint
    gentle = SplinePath([(0, 0, 1), (2, 0.3, 1), (4, 0, 1.2), (6, -0.3, 1)])
    assert gentle.min_tangent_norm()[0] > 0.9
    assert SplinePath(SQUARE).min_tangent_norm()[0] > 0.5


def test_eval_is_pure_floats():
    p = SplinePath(np.array(SQUARE, dtype=float))
    for rho in (-1.0, 0.0, 3.0, 8.0, 9.0):
        out = p.eval(rho)
        assert all(type(c) is float for v in out for c in v)
    assert all(type(k) is float for k in p.knots)


@pytest.mark.parametrize(
    ("pts", "match"),
    [
        ([(0, 0, 0)], "at least 2 waypoints"),
        ([], "at least 2 waypoints"),
        ([(0, 0, 0), (1, 0, 0), (1, 0, 0)], "waypoint 2 duplicates waypoint 1"),
        ([(0, 0, 0), (0, 0, 0)], "waypoint 1 duplicates waypoint 0"),
        ([(0, 0, 0), (1, float("nan"), 0)], "waypoint 1 has a non-finite"),
        ([(0, 0, 0), (1, 0, 0), (2, 0, float("inf"))], "waypoint 2 has a non-finite"),
        ([(0, 0, 0), (1, 0)], "waypoint 1 has 2 coordinates"),
    ],
)
def test_bad_waypoints_rejected(pts, match):
    with pytest.raises(ValueError, match=match):
        SplinePath(pts)


def test_duplicate_non_consecutive_waypoints_allowed():
    p = SplinePath(SQUARE)  # first == last is fine (closed square)
    assert p.eval(p.length)[0] == p.eval(0.0)[0]


# -------------------------------------------------------------------------------- speed

MISSION = SplinePath([(0, 0, 1), (3, 0, 1), (3, 4, 1.5), (0, 4, 2), (0, 8, 2)])
SPEED = MissionSpeed.at_waypoints(MISSION, 1.0, [(1, 2.0), (2, 0.5), (3, 1.5)], blend=0.5,
                                  end_ramp=1.0)


def vs_along(ms: MissionSpeed, p: SplinePath, rho: float) -> tuple[float, float, float]:
    _, r1, r2 = p.eval(rho)
    return ms.eval(rho, r1, r2, 0.0)


def _special_rhos() -> list[float]:
    pts = list(MISSION.knots) + [k + SPEED.blend for k in SPEED.breakpoints]
    pts += [MISSION.length - SPEED.end_ramp]
    return pts


@SETTINGS
@given(rho=st.one_of(st.floats(-3.0, MISSION.length + 3.0),
                     st.tuples(st.sampled_from(_special_rhos()), st.floats(-1e-3, 1e-3))
                     .map(lambda t: t[0] + t[1])))
def test_vs_rho_matches_finite_differences(rho):
    v, v_r, v_t = vs_along(SPEED, MISSION, rho)
    assert v_t == 0.0
    h = 1e-6
    fd = (vs_along(SPEED, MISSION, rho + h)[0] - vs_along(SPEED, MISSION, rho - h)[0]) / (2 * h)
    # v_s is C¹ with a piecewise-continuous second derivative (bounded by ~20 here): |err| <~ 20 h
    assert abs(v_r - fd) <= 1e-4


@SETTINGS
@given(rho=st.floats(-3.0, MISSION.length + 3.0))
def test_speed_and_end_factor_partials_match_finite_differences(rho):
    h = 1e-6
    for fun in (SPEED.speed, SPEED.end_factor, SPEED.along_path_speed):
        fd = (fun(rho + h)[0] - fun(rho - h)[0]) / (2 * h)
        assert abs(fun(rho)[1] - fd) <= 1e-4


def test_speed_levels_away_from_breakpoints():
    k = MISSION.knots
    assert SPEED.speed(-5.0) == (1.0, 0.0)
    assert SPEED.speed(0.5 * k[1]) == (1.0, 0.0)
    assert SPEED.speed(k[1]) == (1.0, 0.0)  # the change starts at the knot ...
    assert SPEED.speed(k[1] + 0.5) == (2.0, 0.0)  # ... and completes blend later
    assert SPEED.speed(0.5 * (k[1] + k[2]) + 0.25) == (2.0, 0.0)
    assert SPEED.speed(k[2] + 1.0) == (0.5, 0.0)
    assert SPEED.speed(k[3] + 1.0) == (1.5, 0.0)
    assert SPEED.speed(100.0) == (1.5, 0.0)
    s_mid, _ = SPEED.speed(k[1] + 0.25)
    assert s_mid == pytest.approx(1.5)  # smoothstep midpoint


def test_end_factor():
    end = MISSION.length
    assert SPEED.end_factor(-10.0) == (1.0, 0.0)
    assert SPEED.end_factor(end - 1.0) == (1.0, 0.0)
    assert SPEED.end_factor(end - 0.5)[0] == pytest.approx(0.5)
    assert SPEED.end_factor(end) == (0.0, 0.0)
    assert SPEED.end_factor(end + 3.0) == (0.0, 0.0)
    for rho in (end, end + 0.1, end + 10.0):
        assert vs_along(SPEED, MISSION, rho) == (0.0, 0.0, 0.0)
    es = [SPEED.end_factor(x)[0] for x in np.linspace(end - 1.0, end, 101)]
    assert all(a >= b for a, b in zip(es, es[1:]))  # monotone ramp


def test_end_ramp_clipped_to_path_length():
    p = SplinePath([(0, 0, 0), (0.4, 0, 0)])
    ms = MissionSpeed(p.length, 1.0, end_ramp=1.0)
    assert ms.end_ramp == pytest.approx(0.4)
    assert ms.end_factor(-1.0) == (1.0, 0.0)
    assert ms.end_factor(0.0) == (1.0, 0.0)
    assert 0.0 < ms.end_factor(0.2)[0] < 1.0


@SETTINGS
@given(rho=st.floats(-3.0, MISSION.length + 3.0))
def test_vs_times_tangent_norm_is_along_path_speed(rho):
    _, r1, r2 = MISSION.eval(rho)
    v, _, _ = SPEED.eval(rho, r1, r2, 7.0)
    g, _ = SPEED.along_path_speed(rho)
    assert v * math.hypot(*r1) == pytest.approx(g, rel=1e-12, abs=1e-15)
    assert 0.0 <= g <= 2.0


def test_vs_bounded_by_bounds():
    k_vs, k_vs_r = SPEED.bounds(MISSION)
    rho = np.linspace(-2.0, MISSION.length + 2.0, 8001)
    vals = np.array([vs_along(SPEED, MISSION, float(x))[:2] for x in rho])
    assert np.isfinite(vals).all()
    assert np.abs(vals[:, 0]).max() <= k_vs
    assert np.abs(vals[:, 1]).max() <= k_vs_r
    assert k_vs < 10.0


def test_overlapping_blends_stay_within_set_speeds():
    ms = MissionSpeed(10.0, 0.0, [(1.0, 3.0), (1.1, 0.0), (1.2, 2.0)], blend=0.5)
    for x in np.linspace(0.0, 3.0, 3001):
        s, _ = ms.speed(float(x))
        assert -1e-12 <= s <= 3.0 + 1e-12
    assert ms.speed(1.7) == (2.0, 0.0)


def test_zero_tangent_gives_zero_speed():
    assert SPEED.eval(1.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.0) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"length": 0.0, "cruise": 1.0}, "length"),
        ({"length": 5.0, "cruise": float("nan")}, "cruise"),
        ({"length": 5.0, "cruise": 1.0, "blend": 0.0}, "blend"),
        ({"length": 5.0, "cruise": 1.0, "end_ramp": -1.0}, "end_ramp"),
        ({"length": 5.0, "cruise": 1.0, "changes": [(2.0, 1.0), (1.0, 2.0)]}, "change 1"),
        ({"length": 5.0, "cruise": 1.0, "changes": [(2.0, -1.0)]}, "change 0"),
    ],
)
def test_bad_speed_inputs_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MissionSpeed(**kwargs)


def test_bad_waypoint_index_for_speed_change():
    with pytest.raises(ValueError, match="waypoint 9"):
        MissionSpeed.at_waypoints(MISSION, 1.0, [(9, 2.0)])
