"""Waypoint missions: fcu.modules.navigator.mission.build_plan (items -> a checked spline
plan or a refusal
reason) and the square scenario flown in one process (groundstation.analysis.simulate). Through
the real SITL stack (gcs sitl, the mission commands against a running firmware):
tests/e2e/test_mission.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from fcu import params as ptable
from fcu.frames import geodetic_to_enu
from fcu.mavlink.mission_item import MissionItem
from fcu.modules.navigator.mission import MissionPlan, build_plan
from groundstation.analysis.simulate import run_closed_loop
from groundstation.analysis.telemetry import COLUMNS
from sim_bridge.scenario import load_scenario
from tests.harness.missions import BACKTRACK, SQUARE, WP, mission, waypoint_seqs

COL = {name: i for i, name in enumerate(COLUMNS)}


def values(**over: float) -> dict[str, float]:
    v = ptable.defaults()
    v.update(over)
    return v


def refused(items: list[MissionItem], **over: float) -> str:
    plan = build_plan(items, values(**over))
    assert isinstance(plan, str), f"expected a refusal, got {plan!r}"
    return plan


# -- build_plan ------------------------------------------------------------------------------
def test_square_is_accepted():
    sc = load_scenario("square")
    items = sc.mission_items()
    assert len(items) == 7 and waypoint_seqs(items) == [0, 1, 2, 4, 6]
    plan = build_plan(items, sc.params)
    assert isinstance(plan, MissionPlan), plan
    assert plan.waypoint_seqs == (0, 1, 2, 4, 6)
    assert plan.knots == pytest.approx((0.0, 2.0, 4.0, 6.0, 8.0))
    for rho, w in zip(plan.knots, SQUARE):
        assert plan.path.eval(rho)[0] == pytest.approx(w, abs=1e-12)
    assert plan.speed.speeds == pytest.approx((0.5, 0.8, 0.5))
    assert plan.speed.breakpoints == pytest.approx((4.0, 6.0))  # from waypoints 2 and 3 on
    assert plan.items == tuple(items)


def _global_items(frame: int, v: dict[str, float]):
    """The square about home in a global frame (x/y = lat/lon * 1e7), and the ENU points the
    firmware should make of it (from the encoded integers, so no rounding is in between)."""
    lat0, lon0 = v["HOME_LAT_E7"], v["HOME_LON_E7"]
    dlat = [0, 0, 180, 180, 0]  # 1e-7 deg of latitude ~ 1.1 cm
    dlon = [0, 265, 265, 0, 0]  # ... of longitude ~ 0.75 cm at 47 deg N
    up = [1.0, 1.0, 1.5, 1.0, 1.0]
    alt0 = 0.0 if frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT else v["HOME_ALT"]
    items, enu = [], []
    for i in range(5):
        x, y, z = int(lat0) + dlat[i], int(lon0) + dlon[i], alt0 + up[i]
        items.append(MissionItem(i, frame, WP, x=x, y=y, z=z))
        enu.append(geodetic_to_enu(x * 1e-7, y * 1e-7, items[-1].z, lat0 * 1e-7, lon0 * 1e-7,
                                   alt0))
    return items, enu


@pytest.mark.parametrize("frame", [M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_INT])
def test_global_frame_gives_the_local_spline(frame):
    v = values()
    g_items, enu = _global_items(frame, v)
    assert max(abs(e) for e, _, _ in enu) == pytest.approx(2.0, abs=0.05)  # about a 2 m square
    assert max(abs(n) for _, n, _ in enu) == pytest.approx(2.0, abs=0.05)
    g_plan = build_plan(g_items, v)
    l_plan = build_plan([MissionItem.waypoint(i, *p) for i, p in enumerate(enu)], v)
    assert isinstance(g_plan, MissionPlan), g_plan
    assert isinstance(l_plan, MissionPlan), l_plan
    assert g_plan.knots == pytest.approx(l_plan.knots, abs=1e-3)
    for kg, kl, w in zip(g_plan.knots, l_plan.knots, enu):
        pg, pl = g_plan.path.eval(kg)[0], l_plan.path.eval(kl)[0]
        assert np.allclose(pg, pl, atol=1e-3, rtol=0), (pg, pl)
        assert np.allclose(pg, w, atol=1e-9, rtol=0)
    for rho in np.linspace(0.0, l_plan.path.length, 41):  # and in between
        assert np.allclose(g_plan.path.eval(rho)[0], l_plan.path.eval(rho)[0], atol=1e-3,
                           rtol=0)


def test_local_ned_gives_the_enu_spline():
    v = values()
    ned = [MissionItem.waypoint(i, *p, frame=M.MAV_FRAME_LOCAL_NED) for i, p in enumerate(SQUARE)]
    a, b = build_plan(ned, v), build_plan(mission(SQUARE), v)
    assert isinstance(a, MissionPlan) and isinstance(b, MissionPlan)
    assert a.path.waypoints == b.path.waypoints and a.knots == b.knots


def test_one_waypoint_is_a_leg_and_nothing_to_fly_is_refused():
    plan = build_plan(mission(SQUARE[:1]), values())
    assert isinstance(plan, MissionPlan) and plan.path is None  # flown as a leg, not a spline
    assert [s.kind for s in plan.steps] == ["waypoints"] and plan.waypoint_seqs == (0,)
    reason = refused([MissionItem(0, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, param2=1.0)])
    assert "nothing to fly" in reason  # a speed item is no waypoint


def test_takeoff_land_loiter_and_return_items_are_steps():
    items = [MissionItem(0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_TAKEOFF, z=5.0),
             *mission(SQUARE[:2], first_seq=1),
             MissionItem(3, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_LOITER_TIME,
                         param1=3.0),
             MissionItem(4, M.MAV_FRAME_MISSION, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    plan = build_plan(items, values())
    assert isinstance(plan, MissionPlan), plan
    assert [s.kind for s in plan.steps] == ["takeoff", "waypoints", "wait", "rtl"]
    assert plan.steps[0].z == pytest.approx(5.0) and plan.steps[2].seconds == 3.0
    assert plan.path is None and plan.waypoint_seqs == (1, 2)
def test_unsupported_frame_is_refused():
    items = mission(SQUARE)
    items[1] = MissionItem(1, M.MAV_FRAME_BODY_FRD, WP, x=20000, y=0, z=0.0)
    reason = refused(items)
    assert reason.startswith("item 1:") and "frame" in reason and "not supported" in reason


def test_unsupported_command_is_refused_by_name():
    items = mission(SQUARE)
    items[2] = MissionItem(2, M.MAV_FRAME_LOCAL_ENU, M.MAV_CMD_DO_SET_SERVO)
    reason = refused(items)
    assert reason.startswith("item 2:") and "MAV_CMD_DO_SET_SERVO is not supported" in reason


def test_consecutive_duplicate_waypoints_are_refused():
    reason = refused(mission([SQUARE[0], SQUARE[1], SQUARE[1], SQUARE[2]]))
    assert reason.startswith("item 2:") and "repeats the previous" in reason
    # a DO_CHANGE_SPEED in between does not hide it
    reason = refused(mission([SQUARE[0], SQUARE[1], SQUARE[1], SQUARE[2]], {1: 0.6}))
    assert reason.startswith("item 3:") and "repeats the previous" in reason
    # the same point again later (a closed loop) is fine
    assert isinstance(build_plan(mission(SQUARE), values()), MissionPlan)


def test_sharp_backtrack_is_refused_for_its_vanishing_tangent():
    reason = refused(mission(BACKTRACK))
    assert "tangent" in reason and "turn back too sharply" in reason
    assert "near item 1 (waypoint 1, rho = 2 m)" in reason  # at the turning waypoint
    # with a speed item before it, the turning waypoint is item 2
    assert "near item 2 (waypoint 1," in refused(mission(BACKTRACK, {0: 0.5}))


def test_speed_above_mis_speed_max_is_limited_with_a_note():
    plan = build_plan(mission(SQUARE, {1: 2.0}), values(MIS_SPEED_MAX=1.5))
    assert isinstance(plan, MissionPlan), plan
    assert plan.notes == ("item 2: speed 2 m/s limited to MIS_SPEED_MAX = 1.5 m/s",)
    assert max(plan.speed.speeds) == 1.5
    reason = refused(mission(SQUARE, {1: 6.0}))  # limited to 5 m/s: still too fast to turn
    assert "turns need" in reason and "at 5 m/s" in reason
    reason = refused(mission(SQUARE, {1: 0.0}))  # zero: never arrives
    assert reason.startswith("item 2:") and "is not a speed" in reason


def test_turn_too_tight_for_the_tilt_limit_is_refused():
    assert isinstance(build_plan(mission(SQUARE, {0: 2.0}), values()), MissionPlan)
    reason = refused(mission(SQUARE, {0: 4.0}))  # within MIS_SPEED_MAX = 5, but the corners
    assert "lateral acceleration" in reason and "4 m/s" in reason and "LIM_TILT" in reason
    items = mission(SQUARE, {0: 4.0})
    corners = [f"near item {it.seq} (waypoint {k}," for k, it in
               enumerate(it for it in items if it.command == WP)][1:-1]  # no turn at the ends
    assert any(c in reason for c in corners), reason
    # the same turn is fine with more tilt allowed
    assert isinstance(build_plan(mission(SQUARE, {0: 4.0}), values(LIM_TILT=math.radians(80))),
                      MissionPlan)


def test_path_refusals_name_the_item():
    assert "item 1" in refused(mission(BACKTRACK))
    assert "item" in refused(mission(SQUARE, {0: 4.0}))


# -- the square flown in one process ------------------------------------------------------
@pytest.fixture(scope="module")
def square_flight():
    sc = load_scenario("square")
    rows, sat = run_closed_loop(sc, sc.duration, sc.rate)
    return sc, np.array(rows), sat


def test_square_in_process_passes_every_waypoint_and_holds_at_the_end(square_flight):
    sc, a, sat = square_flight
    assert sat == 0
    t = a[:, COL["t"]]
    assert t[-1] == pytest.approx(sc.duration)
    r = a[:, [COL["x"], COL["y"], COL["z"]]]
    for i, (w, _) in enumerate(sc.waypoints):
        d = np.linalg.norm(r - np.array(w), axis=1)
        if np.allclose(w, sc.waypoints[0][0]):  # where it starts: look once it has left
            d = d[t > 5.0]
        # the sigma-modification bias keeps the vehicle about 0.1 m above the path
        assert d.min() < 0.2, f"waypoint {i} {w}: closest {d.min():.3f} m"
    z_err = (a[:, COL["z"]] - a[:, COL["z_d"]])[t > 10.0]
    assert 0.05 < z_err.mean() < 0.15
    # holds at the last waypoint: v_s -> 0, rho stops just short of rho_end, the vehicle still
    last = t > sc.duration - 5.0
    assert np.abs(a[last, COL["v_s"]]).max() < 0.01
    assert np.abs(a[last, COL["rho_dot"]]).max() < 0.01
    assert 8.0 - 0.1 < a[-1, COL["rho"]] <= 8.0 + 1e-9
    dt = t[1] - t[0]
    vel = np.linalg.norm(np.diff(r[last], axis=0), axis=1) / dt
    assert vel.max() < 0.01
    assert np.linalg.norm(r[-1] - np.array(sc.waypoints[-1][0])) < 0.2


def test_square_in_process_derivatives_are_consistent(square_flight):
    sc, a, _ = square_flight
    t, rho, rho_dot, v_s = (a[:, COL[n]] for n in ("t", "rho", "rho_dot", "v_s"))
    ramp = sc.params["SPD_RAMP_T"]
    drho = np.diff(rho)
    assert drho[t[1:] > ramp].min() >= 0.0  # rho monotone after the start ramp
    assert drho.min() >= -1e-9  # (and during it)
    dt = t[1] - t[0]
    assert np.abs(drho / dt - rho_dot[:-1]).max() < 1e-4  # rho integrates the rho_dot logged
    plan = build_plan(sc.mission_items(), sc.params)
    assert isinstance(plan, MissionPlan)
    for k in range(0, len(t), 97):
        r_d, r1, r2 = plan.path.eval(rho[k])
        assert np.allclose(r_d, a[k, [COL["x_d"], COL["y_d"], COL["z_d"]]], atol=1e-12)
        if t[k] > ramp:  # after the ramp v_s is the plan's speed assignment
            assert v_s[k] == pytest.approx(plan.speed.eval(rho[k], r1, r2, t[k])[0], abs=1e-12)
    assert np.abs(rho_dot - v_s)[t > 10.0].max() < 0.02


def test_turn_needing_more_thrust_than_the_limit_is_refused():
    # the tilt is allowed (LIM_TILT 80 deg) but the thrust for the turn is not
    reason = refused(mission(SQUARE, {0: 4.0}), LIM_TILT=math.radians(80), LIM_THR_MAX=25.0,
                     MAN_KHAT0=0.5)
    assert "N of thrust" in reason and "LIM_THR_MAX = 25 N" in reason and "near item" in reason
    assert isinstance(build_plan(mission(SQUARE, {0: 4.0}), values(
        LIM_TILT=math.radians(80), LIM_THR_MAX=400.0)), MissionPlan)
