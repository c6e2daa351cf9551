"""The edges a hostile or careless user found (issue 11), in process: a change of the guards in
flight checked against the flight, the scenario's physical bounds and mission capacity, strict
numbers, the longitude wrap at the antimeridian, the stream interval floor and the link's
telemetry budget."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import common as M

from fcu.contracts import Measurement
from fcu.frames import enu_to_geodetic, geodetic_to_enu
from fcu.mavlink.link import UdpLink
from fcu.mavlink.mission_item import MissionItem
from fcu.modules.core import FirmwareCore
from fcu.modules.gcs.links import STREAM_BUDGET, STREAM_BURST, GcsLink
from fcu.modules.gcs.streams import ATTITUDE, MIN_INTERVAL_S, StreamSchedule
from fcu.modules.navigator.mission import MAX_MISSION_ITEMS, build_plan
from fcu.platform.argtypes import parse_float
from sim_bridge.scenario import ScenarioError, load_scenario
from tests.harness.scenarios import write_scenario

HOVER = Measurement((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def flying(values: dict[str, float] | None = None) -> FirmwareCore:
    core = FirmwareCore(values)
    assert core.arm() is None and core.start() is None
    for k in range(5):
        core.step(k * 2000, HOVER)
    return core


# -- guards changed in flight -----------------------------------------------------------------
@pytest.mark.parametrize("name, value, why", [
    ("LIM_THR_MAX", 1.0, "below the"),
    ("LIM_THR_MAX", 1.2e-38, "below the"),  # the raw PARAM_SET of the probe
    ("LIM_THR_MIN", 40.0, "above the"),
    ("LIM_KHAT_MIN", 5.0, "leaves out the current k_hat"),
    ("LIM_FZ_MIN", 20.0, "LIM_FZ_MIN = 20"),  # the flown path's demand, with the new guard
])
def test_a_guard_that_would_drop_the_vehicle_is_refused_in_flight(name, value, why):
    core = flying()
    values = dict(core.values, **{name: value})
    problem = core.in_flight_problem(values, name)
    assert problem is not None and problem.startswith(f"{name}: ") and why in problem, problem
    assert "refused in flight" in problem
    core.disarm()  # PX4's rule: on the ground, the range checks alone decide
    assert core.in_flight_problem(values, name) is None


def test_a_harmless_change_in_flight_is_accepted():
    core = flying()
    for name, value in (("LIM_THR_MAX", 40.0), ("MAN_C1", 0.3), ("LIM_TILT", 1.0)):
        assert core.in_flight_problem(dict(core.values, **{name: value}), name) is None


def test_a_mission_in_flight_is_checked_with_its_own_plan():
    items = [MissionItem.waypoint(i, *w) for i, w in enumerate(
        [(0.0, 0.0, 1.0), (3.0, 0.0, 1.0), (3.0, 3.0, 1.0)])]
    core = FirmwareCore({"MAN_KHAT0": 0.5})
    plan = build_plan(items, core.values)
    core.set_mission(plan)
    assert core.arm() is None and core.start() is None
    core.step(0, HOVER)
    assert core.in_flight_problem(dict(core.values, LIM_TILT=math.radians(20.0)),
                                  "LIM_TILT") is None
    tight = core.in_flight_problem(dict(core.values, LIM_TILT=math.radians(1.0)), "LIM_TILT")
    assert tight is not None and "lateral acceleration" in tight


# -- scenarios --------------------------------------------------------------------------------
@pytest.mark.parametrize("old, new, field", [
    ("m = 2.0", "m = 1e-30", "vehicle.m"),
    ("m = 2.0", "m = 1e30", "vehicle.m"),
    ("J = [0.005, 0.005, 0.005]", "J = [1e30, 0.005, 0.005]", "vehicle.J[0]"),
    ("rate = 500.0", "rate = 1e9", "run.rate"),
])
def test_scenario_values_must_be_physical(tmp_path, paper_toml, old, new, field):
    path = tmp_path / "bad.toml"
    assert old in paper_toml
    path.write_text(paper_toml.replace(old, new, 1))
    with pytest.raises(ScenarioError) as e:
        load_scenario(str(path))
    assert e.value.field == field, e.value


@pytest.mark.parametrize("n", [600, 10_000])
def test_a_mission_bigger_than_the_firmware_stores_is_refused(tmp_path, n):
    wps = ", ".join(f"{{ x = {0.5 * (i % 2)}, y = {0.5 * i}, z = 1.0 }}" for i in range(n))
    path = write_scenario(tmp_path, f"[initial]\nr = [0.0, 0.0, 1.0]\n[mission]\n"
                                    f"waypoints = [{wps}]\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(str(path))
    assert e.value.field == "mission.waypoints" and str(MAX_MISSION_ITEMS) in e.value.message


# -- numbers and the antimeridian -------------------------------------------------------------
@pytest.mark.parametrize("text", ["1_0", "0x10", "1 0", "", "--1", "1e", "½"])
def test_strict_numbers(text):
    with pytest.raises(ValueError):
        parse_float(text)


@pytest.mark.parametrize("text, value", [("10", 10.0), (" -0.5 ", -0.5), ("1e-3", 1e-3),
                                         (".5", 0.5), ("5.", 5.0)])
def test_numbers_people_type(text, value):
    assert parse_float(text) == value


def test_longitude_wraps_at_the_antimeridian():
    # a point 100 m east of a home just west of the antimeridian lies just across it
    lat, lon, alt = enu_to_geodetic(100.0, 0.0, 0.0, -16.0, 179.9995, 10.0)
    assert -180.0 <= lon < -179.99
    e, n, u = geodetic_to_enu(lat, lon, alt, -16.0, 179.9995, 10.0)
    assert e == pytest.approx(100.0, abs=1e-6) and abs(n) < 1e-6
    values = dict(FirmwareCore().values, HOME_LAT_E7=-160000000, HOME_LON_E7=1799995000)
    items = [MissionItem(i, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                         x=-160000000, y=round(lon_e * 1e7), z=1.0)
             for i, lon_e in enumerate([179.9995, -179.9999, -179.9990])]
    plan = build_plan(items, values)
    assert not isinstance(plan, str), plan
    assert plan.path.length < 200.0


# -- streams ----------------------------------------------------------------------------------
def test_no_stream_runs_faster_than_the_floor():
    s = StreamSchedule()
    assert s.set_interval(ATTITUDE, 1.0)  # 1 us asked
    assert s.interval[ATTITUDE] == MIN_INTERVAL_S
    due = [len(s.due(k * 1e-4, k * 1e-4)) for k in range(1000)]  # 100 ms at 10 kHz
    assert sum(due) <= 100 * 7 + 7  # at most one message per stream per millisecond


def test_a_crowd_of_peers_cannot_multiply_the_telemetry():
    link = UdpLink(bind=("127.0.0.1", 0))
    try:
        g = GcsLink(link)
        for i in range(100):
            link.peers[("127.0.0.1", 40000 + i)] = 0.0  # no one listens: sends are cheap
        msg = M.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        t0 = time.monotonic()
        g.refilled = t0
        sent0 = link.stats.tx_messages + link.stats.tx_errors
        while time.monotonic() - t0 < 0.2:
            g.stream(msg, time.monotonic())
        span = time.monotonic() - t0
        sent = link.stats.tx_messages + link.stats.tx_errors - sent0
        assert g.throttled > 0
        assert sent <= STREAM_BUDGET * span + STREAM_BURST + 100
    finally:
        link.close()
