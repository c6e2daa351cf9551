"""Landing (the gcs-loss action "land", MAV_CMD_NAV_LAND) and the plant's ground plane.

In one process: FirmwareCore.land stops the reference on the path and flies a landing leg
straight down (MPC_LAND_SPEED near the ground), the vehicle follows it down, the controller stops
at touchdown and the vehicle disarms COM_DISARM_LAND later; the ground plane stops what reaches
it and leaves everything above it alone. Through the real stack (a silent ground station with
--gcs-loss-action land, MAV_CMD_NAV_LAND): tests/e2e/test_landing.py.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fcu.modules.core import FirmwareCore
from fcu.modules.navigator import LAND_TOUCH_M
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


def fly_and_land(land_at_s: float, values: dict[str, float] | None = None):
    """The paper scenario flown in process (as gcs simulate), land() at ``land_at_s``."""
    sc = load_scenario("paper")
    texts: list[str] = []
    rows: list[tuple[float, ...]] = []
    params = dict(sc.params, **(values or {}))
    core = FirmwareCore(params, sc.rate, log_row=rows.append,
                        notify=lambda text, severity=None: texts.append(text))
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


def test_land_stops_on_the_path_descends_and_disarms_after_touchdown():
    core, rows, texts, s = fly_and_land(10.0)
    assert not core.armed and not core.running
    assert texts[0] == "landing" and texts[1].startswith("landed at t = ")
    assert "disarming in 2 s (COM_DISARM_LAND)" in texts[1]
    assert texts[2] == "disarmed 2 s after landing (COM_DISARM_LAND)" and len(texts) == 3
    assert s[2] <= LAND_TOUCH_M
    at_land = next(r for r in rows if r[0] >= 10.0)
    # from about 1.7 m at MPC_LAND_SPEED 0.7 m/s after a stop on the path: measured 4.4 s
    assert 2.0 < core.landed_at - 10.0 < 8.0, core.landed_at
    later = [r for r in rows if r[0] >= 10.0]
    # x and y stay near where the landing began (the reference stops, then goes straight down)
    assert max(math.dist(r[1:3], at_land[1:3]) for r in later) < 0.3
    assert rows[-1][3] < 0.1 and all(math.isfinite(x) for r in later for x in r)


def test_land_disarms_at_once_with_com_disarm_land_0():
    core, _, texts, _ = fly_and_land(10.0, {"COM_DISARM_LAND": 0.0})
    assert not core.armed
    assert texts[-1].startswith("landed at t = ") and texts[-1].endswith(": disarmed")


def test_land_needs_a_flight_and_faster_is_quicker():
    core = FirmwareCore()
    assert core.land() == "land refused: not flying"
    slow, _, _, _ = fly_and_land(10.0, {"MPC_LAND_SPEED": 0.3})
    fast, _, _, _ = fly_and_land(10.0, {"MPC_LAND_SPEED": 1.0})
    assert fast.landed_at < slow.landed_at


def test_a_scenario_may_not_start_below_the_ground(tmp_path):
    bad = tmp_path / "under.toml"
    bad.write_text('name = "under"\n[initial]\nr = [0.0, 0.0, -0.5]\n')
    with pytest.raises(ScenarioError, match=r"initial\.r\[2\].*ground"):
        load_scenario(str(bad))
