"""Landing (the gcs-loss action "land", MAV_CMD_NAV_LAND) and the plant's ground plane.

In one process: FirmwareCore.land holds the path point and lowers the reference at LND_SPEED,
the vehicle follows it down and disarms on touchdown; the ground plane stops what reaches it and
leaves everything above it alone. Through the real stack (a silent ground station with
--gcs-loss-action land, MAV_CMD_NAV_LAND): tests/e2e/test_landing.py.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fcu.modules.core import FirmwareCore
from fcu.modules.navigator import LAND_TOUCH_M
from fcu.reference.profiles import Descent
from sim_bridge.plant import GROUND_Z, ground_contact, rk4_step
from sim_bridge.scenario import ScenarioError, load_scenario

val = st.floats(-50.0, 50.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(s=st.tuples(*[val] * 12))
def test_ground_contact(s):
    g = ground_contact(s)
    if s[2] > GROUND_Z or (s[2] == GROUND_Z and s[5] >= 0.0):
        assert g is s  # above the ground: untouched, the very same state
    else:
        assert g == (s[0], s[1], GROUND_Z, 0.0, 0.0, 0.0, 0.0, 0.0, s[8], 0.0, 0.0, 0.0)
    assert ground_contact(g) == g  # resting on the ground stays there


def test_descent_profile_is_c1():
    d = Descent(t0=3.0, speed=0.5, T=2.0)
    assert d.eval(2.0) == (0.0, 0.0) and d.eval(3.0) == (0.0, 0.0)
    assert d.eval(4.0) == pytest.approx((0.125, 0.25))
    for t in (5.0 - 1e-9, 5.0, 5.0 + 1e-9):  # no jump in dz or its rate at the blend's end
        assert d.eval(t) == pytest.approx((0.5, 0.5), abs=1e-8)
    assert d.eval(9.0) == pytest.approx((2.5, 0.5))


def fly_and_land(land_at_s: float, values: dict[str, float] | None = None):
    """The paper scenario flown in process (as gcs simulate), land() at ``land_at_s``."""
    sc = load_scenario("paper")
    texts: list[str] = []
    rows: list[tuple[float, ...]] = []
    params = dict(sc.params, **(values or {}))
    core = FirmwareCore(params, sc.rate, log_row=rows.append, notify=texts.append)
    core.arm()
    assert core.start() is None
    s, dt_us = sc.initial, int(round(1e6 / sc.rate))
    k = 0
    while core.armed and k < 60 * sc.rate:
        if k == int(land_at_s * sc.rate):
            assert core.land() is None
            assert core.land() == "land refused: already landing"
            assert core.resume() == "continue refused: landing"
        w = core.step(k * dt_us, s.measurement())
        if core.armed:
            s = ground_contact(rk4_step(s, w.u, w.tau, sc.plant, dt_us / 1e6))
        k += 1
    return core, rows, texts, s


def test_land_descends_from_the_held_point_and_disarms_on_touchdown():
    core, rows, texts, s = fly_and_land(10.0)
    assert not core.armed and not core.running
    assert len(texts) == 1 and texts[0].startswith("landed at t = ") and "disarmed" in texts[0]
    assert s[2] <= LAND_TOUCH_M
    at_land = next(r for r in rows if r[0] >= 10.0)
    # about 1.5 m down at 0.5 m/s (reached over SPD_RAMP_T = 2 s), the vehicle trailing the
    # reference (its rate is not fed forward): measured 7.2 s
    assert 3.5 < core.landed_at - 10.0 < 10.0, core.landed_at
    later = [r for r in rows if r[0] >= 10.0]
    # x and y stay near where the landing began (the path point is held: v_s ramps to zero)
    assert max(math.dist(r[1:3], at_land[1:3]) for r in later) < 0.3
    assert all(r[15] <= at_land[15] + 1e-12 for r in later[1000:])  # v_s ramped down to 0
    assert rows[-1][3] < 0.1 and all(math.isfinite(x) for r in later for x in r)


def test_land_needs_a_running_maneuver_and_faster_is_quicker():
    core = FirmwareCore()
    assert core.land() == "land refused: the maneuver is not running"
    slow, _, _, _ = fly_and_land(10.0, {"LND_SPEED": 0.3})
    fast, _, _, _ = fly_and_land(10.0, {"LND_SPEED": 1.0})
    assert fast.landed_at < slow.landed_at


def test_a_scenario_may_not_start_below_the_ground(tmp_path):
    bad = tmp_path / "under.toml"
    bad.write_text('name = "under"\n[initial]\nr = [0.0, 0.0, -0.5]\n')
    with pytest.raises(ScenarioError, match=r"initial\.r\[2\].*ground"):
        load_scenario(str(bad))
