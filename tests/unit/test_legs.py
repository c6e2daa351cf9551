"""The legs the flight modes fly (fcu.reference.legs): the C3 step of the join, the yaw turn, the
join of a new leg onto the old reference, the speeds of a line and the tail that arrives.

Pure functions, no plant: the flown modes are in tests/unit/test_modes.py.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fcu.reference import legs as L
from fcu.reference.profiles import SpeedScale
from fcu.reference.spline import MissionSpeed, SplinePath

unit = st.floats(0.0, 1.0, allow_nan=False)


@given(x=st.floats(0.001, 0.999))
def test_step7_derivatives_are_its_slope_and_curvature(x):
    h = 1e-6
    s, s1, s2 = L.step7(x)
    assert 0.0 <= s <= 1.0
    assert s1 == pytest.approx((L.step7(x + h)[0] - L.step7(x - h)[0]) / (2 * h), abs=1e-5)
    assert s2 == pytest.approx((L.step7(x + h)[1] - L.step7(x - h)[1]) / (2 * h), abs=1e-4)
    assert s1 >= 0.0  # monotonic


def test_step7_is_flat_at_both_ends():
    assert L.step7(-1.0) == (0.0, 0.0, 0.0) and L.step7(2.0) == (1.0, 0.0, 0.0)
    for x, value in ((1e-4, 0.0), (1.0 - 1e-4, 1.0)):
        s, s1, s2 = L.step7(x)
        assert s == pytest.approx(value, abs=1e-12)
        assert abs(s1) < 1e-9 and abs(s2) < 1e-5
    assert L.step7(0.5)[0] == pytest.approx(0.5)


@settings(max_examples=100, deadline=None)
@given(psi0=st.floats(-3.0, 3.0), rate0=st.floats(-0.5, 0.5), acc0=st.floats(-0.5, 0.5),
       target=st.floats(-10.0, 10.0))
def test_yaw_turn_starts_on_the_state_and_ends_at_rest_on_the_target(psi0, rate0, acc0,
                                                                     target):
    rate_max = math.radians(45.0)
    turn = L.yaw_turn(2.0, (psi0, rate0, acc0), target, rate_max)
    # starts where the yaw is, with its rate and acceleration (C2 in time)
    assert turn.eval(2.0) == pytest.approx((psi0, rate0, acc0), abs=1e-9)
    # the short way round, at rest at the end
    psi1, r1, a1 = turn.eval(2.0 + turn.T)
    assert abs(psi1 - psi0) <= math.pi + 1e-9
    assert math.cos(psi1 - target) == pytest.approx(1.0) and abs(r1) < 1e-9 and abs(a1) < 1e-9
    assert turn.eval(2.0 + turn.T + 5.0) == (pytest.approx(psi1), 0.0, 0.0)
    # from rest, the peak rate is the limit (or less, for turns shorter than 1 s)
    rest = L.yaw_turn(0.0, (psi0, 0.0, 0.0), target, rate_max)
    peak = max(abs(rest.eval(rest.T * i / 200)[1]) for i in range(201))
    assert peak <= rate_max * 1.001


def test_yaw_turn_derivatives_are_consistent():
    turn = L.yaw_turn(1.0, (0.3, 0.2, -0.1), 2.5, math.radians(45.0))
    h = 1e-5
    for i in range(1, 50):
        t = 1.0 + turn.T * i / 50
        p, r, a = turn.eval(t)
        assert r == pytest.approx((turn.eval(t + h)[0] - turn.eval(t - h)[0]) / (2 * h),
                                  abs=1e-6)
        assert a == pytest.approx((turn.eval(t + h)[1] - turn.eval(t - h)[1]) / (2 * h),
                                  abs=1e-5)


def test_yaw_turn_to_none_holds_the_heading():
    turn = L.yaw_turn(0.0, (1.0, 0.0, 0.0), None, 1.0)
    assert turn.eval(0.5) == pytest.approx((1.0, 0.0, 0.0)) and turn.eval(9.0)[0] == 1.0


def _line_leg(start, end, rho0, join, cruise=2.0):
    path = SplinePath([start, end])
    speed = MissionSpeed(path.length, cruise, end_ramp=1.0, tail="linear")
    yaw = L.YawTurn(0.0, 0.0, 0.0)
    return L.LegReference(path, speed, yaw, rho0, join, SpeedScale(join.t0 + join.T, 0.0, 1.0,
                                                                   1.0) if join else None)


def test_join_keeps_the_old_geometry_at_the_switch_and_hands_over_after_join_t():
    # the old reference: a line east, stopped at rho0 = 3 (r_d = (3, 0, 2)); the new leg turns
    # north
    old = _line_leg((0.0, 0.0, 2.0), (10.0, 0.0, 2.0), 0.0, None)
    rho0, t0 = 3.0, 7.0
    p, d1, d2 = old.geometry(rho0, t0)
    new = _line_leg(p, (3.0, 5.0, 2.0), rho0, L.TimeJoin(t0, L.JOIN_T, p, d1, d2))
    for rho in (rho0, rho0 + 0.01):
        g_old, g_new = old.geometry(rho, t0), new.geometry(rho, t0)
        for a, b in zip(g_old, g_new):
            assert a == pytest.approx(b, abs=1e-12)  # value, tangent, curvature unchanged
    after = new.geometry(rho0 + 0.5, t0 + L.JOIN_T)
    assert after == new.path.eval(0.5)
    # v_s is the new leg's alone, and zero until the blend is over (the ramp starts then)
    assert new.eval(rho0, t0).v_s == 0.0 and new.eval(rho0, t0 + L.JOIN_T).v_s == 0.0
    assert new.eval(rho0, t0 + L.JOIN_T + 2.0).v_s == pytest.approx(2.0)  # cruise, |G'| = 1


def _flown(old, new, rho, t_switch, steps=4000, dt=1e-3):
    """r_d(t) at 1 kHz from t = 0, on ``old`` until ``t_switch`` and then on ``new(rho, t)``,
    rho integrated as rho' = v_s plus a creep that dies away (the filter-gradient term that
    moves rho while the reference is at rest)."""
    pos, t, ref = [], 0.0, old
    for k in range(steps):
        if k == int(round(t_switch / dt)):
            ref = new(rho, t)
        s = ref.eval(rho, t)
        pos.append(s.r_d)
        rho += (s.v_s + 0.05 * math.exp(-t / 0.3)) * dt
        t += dt
    return pos


def _differences(pos, dt=1e-3):
    vel = [[(b[i] - a[i]) / dt for i in range(3)] for a, b in zip(pos, pos[1:])]
    acc = [[(b[i] - a[i]) / dt for i in range(3)] for a, b in zip(vel, vel[1:])]
    jerk = [[(b[i] - a[i]) / dt for i in range(3)] for a, b in zip(acc, acc[1:])]
    return vel, acc, jerk


@pytest.mark.parametrize("target", [(3.0, -4.0, 5.0), (3.0, 4.0, 2.0), (0.0, 0.0, 2.0)])
def test_a_switch_keeps_r_d_continuous_with_bounded_jerk(target):
    """A leg that turns away (or back) from a reference at rest whose rho still creeps: r_d(t)
    has no jump in position or velocity across the switch and a bounded jerk; without the
    join the velocity jumps by the creep's change of direction."""
    old = _line_leg((0.0, 0.0, 2.0), (10.0, 0.0, 2.0), 0.0, None).with_scale(
        SpeedScale(0.0, 0.0, 0.0, 1.0))  # at rest: v_s = 0, only the creep moves rho

    def joined(rho, t):
        p, d1, d2 = old.geometry(rho, t)
        return _line_leg(p, target, rho, L.TimeJoin(t, L.JOIN_T, p, d1, d2))

    def unjoined(rho, t):
        return replace(joined(rho, t), join=None)

    pos = _flown(old, joined, 3.0, 0.2)
    vel, acc, jerk = _differences(pos)
    assert max(math.dist(a, b) for a, b in zip(pos, pos[1:])) < 5e-3  # < 5 m/s, no jump
    assert max(math.dist(a, b) for a, b in zip(vel, vel[1:])) < 0.01
    assert max(math.hypot(*j) for j in jerk) < 50.0
    assert math.dist(pos[-1], target) < 0.5 * math.dist(pos[0], target)
    vel_bare, _, _ = _differences(_flown(old, unjoined, 3.0, 0.2))
    assert max(math.dist(a, b) for a, b in zip(vel_bare, vel_bare[1:])) > 0.02


def test_linear_tail_arrives_at_the_end_in_finite_time():
    """rho' = v_s with the leg's linear tail reaches the end (the smooth tail only tends to
    it); v_s never turns negative and stays within the cruise speed."""
    path = SplinePath([(0.0, 0.0, 0.0), (0.0, 0.0, 4.0)])
    for tail, arrives in (("linear", True), ("smooth", False)):
        speed = MissionSpeed(path.length, 1.5, end_ramp=1.5, tail=tail)
        rho, dt = 0.0, 1e-3
        vs_max = 0.0
        for _ in range(30_000):
            _, g1, g2 = path.eval(rho)
            vs = speed.eval(rho, g1, g2, 0.0)[0]
            assert vs >= 0.0
            vs_max = max(vs_max, vs)
            rho += vs * dt
        assert vs_max <= 1.5 + 1e-9  # rho is the chord length: |G^rho| = 1
        assert (path.length - rho < 1e-3) is arrives, (tail, path.length - rho)
        assert rho <= path.length + 1e-9


@settings(max_examples=200, deadline=None)
@given(d=st.tuples(*[st.floats(-100.0, 100.0)] * 3), cruise=st.floats(0.1, 20.0),
       up=st.floats(0.1, 10.0), down=st.floats(0.1, 10.0))
def test_line_speed_keeps_every_limit_and_reaches_one(d, cruise, up, down):
    n = math.sqrt(sum(c * c for c in d))
    s = L.line_speed(d, cruise, up, down)
    if n == 0.0:
        assert s == 0.0
        return
    h, vz = s * math.hypot(d[0], d[1]) / n, s * d[2] / n
    assert h <= cruise * (1 + 1e-9) and vz <= up * (1 + 1e-9) and -vz <= down * (1 + 1e-9)
    assert max(h / cruise, vz / up, -vz / down) == pytest.approx(1.0, rel=1e-9) or \
        math.isinf(s)


def test_ramps_respect_their_minimum_and_the_acceleration():
    assert L.end_ramp(0.5, 3.0, 1.0) == 1.0 and L.end_ramp(6.0, 3.0, 1.0) == pytest.approx(14.4)
    assert L.ramp_time(0.5, 3.0, 2.0) == 2.0 and L.ramp_time(12.0, 3.0, 2.0) == pytest.approx(6.0)


def test_leg_path_merges_near_points_and_has_nothing_to_fly_at_the_start():
    a = (1.0, 2.0, 3.0)
    assert L.leg_path(a, [a]) is None and L.leg_path(a, []) is None
    p = L.leg_path(a, [(1.0, 2.0, 3.0005), (4.0, 2.0, 3.0)])
    assert p is not None and len(p.waypoints) == 2 and p.waypoints[-1] == (4.0, 2.0, 3.0)
    spline = L.leg_path(a, [(4.0, 2.0, 3.0), (4.0, 6.0, 3.0)])
    assert spline is not None and spline.length > 7.0 - 1e-9


@settings(max_examples=200, deadline=None)
@given(k0=st.floats(0.0, 1.0), rate=st.floats(-2.0, 2.0), k1=st.sampled_from([0.0, 1.0]),
       T=st.floats(0.5, 5.0))
def test_a_ramp_that_replaces_one_under_way_starts_with_its_slope(k0, rate, k1, T):
    """SpeedScale with rate0 (a stop during a start ramp, a continue during a pause): k and
    k' continuous at the switch, at rest on k_to at the end, never negative, and k' is k's
    slope throughout."""
    s = SpeedScale(1.0, k0, k1, T, rate)
    assert s.eval(1.0) == (k0, rate)
    k, kdot = s.eval(1.0 + 1e-7)
    if k > 1e-6:  # (where the Hermite would go below zero, k is held at 0)
        assert k == pytest.approx(k0, abs=1e-6) and kdot == pytest.approx(rate, abs=1e-5)
    assert s.eval(1.0 + T) == (k1, 0.0)
    h = 1e-6
    for i in range(1, 40):
        t = 1.0 + T * i / 40
        k, kdot = s.eval(t)
        assert k >= -1e-15  # (the smoothstep from k0 to 0 may round to -0.5 ulp)
        if k > 1e-3:
            fd = (s.eval(t + h)[0] - s.eval(t - h)[0]) / (2 * h)
            assert kdot == pytest.approx(fd, abs=1e-4)
    x = 0.3  # without rate0: the smoothstep
    assert SpeedScale(1.0, k0, k1, T).eval(1.0 + x * T)[0] == pytest.approx(
        k0 + (k1 - k0) * x * x * (3.0 - 2.0 * x))
