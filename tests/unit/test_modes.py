"""The flight modes flown in one process (tests/harness/flight.py: FirmwareCore against the
rigid-body plant from the ground scenario): takeoff, hold, goto, land, return, offboard and
missions from the ground and changed in flight, each a path and speed for the paper's controller;
the refusals; the reference's jerk at every switch. Through MAVLink (gcs verbs, MAVSDK's
examples): tests/e2e/test_modes.py and tests/e2e/test_px4_clients.py.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from fcu.contracts import FlightMode
from fcu.mavlink import px4_modes
from fcu.mavlink.mission_item import MissionItem
from fcu.modules.gcs.offboard import decode
from fcu.modules.navigator.mission import build_plan
from tests.harness.flight import Flight

FAR = 120.0  # [s] longer than any flight here


def airborne(**params: float) -> Flight:
    """The ground scenario armed, taken off to MIS_TAKEOFF_ALT and holding."""
    f = Flight("ground", **params)
    assert f.core.arm() is None
    assert f.core.takeoff() is None
    assert f.until(lambda: f.core.mode is FlightMode.HOLD, 30.0), f.texts
    f.fly(1.0)
    return f


def max_jerk(refs: list[tuple[float, tuple[float, float, float]]]) -> float:
    """The largest jerk [m/s^3] of r_d(t) by third differences of the flown steps."""
    out = 0.0
    for a, b, c, d in zip(refs, refs[1:], refs[2:], refs[3:]):
        dt = b[0] - a[0]
        if not (abs(c[0] - b[0] - dt) < 1e-9 and abs(d[0] - c[0] - dt) < 1e-9):
            continue  # a gap (the flight stopped in between)
        j = [(d[1][i] - 3 * c[1][i] + 3 * b[1][i] - a[1][i]) / dt ** 3 for i in range(3)]
        out = max(out, math.hypot(*j))
    return out


# -- takeoff, hold, goto ---------------------------------------------------------------------
def test_takeoff_climbs_to_mis_takeoff_alt_and_holds_there():
    f = airborne()
    home = f.core.home
    assert f.texts[0].startswith("takeoff to") and "takeoff complete at" in f.texts[1]
    assert f.r[2] - home[2] == pytest.approx(2.5, abs=0.15)  # MIS_TAKEOFF_ALT
    assert math.hypot(f.r[0] - home[0], f.r[1] - home[1]) < 0.05  # straight up
    n = len(f.rows)
    f.fly(5.0)  # and stays there (the sigma-modification offset settling: a few cm)
    assert all(abs(r[3] - home[2] - 2.5) < 0.15 for r in f.rows[n:])
    assert f.core.mode is FlightMode.HOLD


def test_takeoff_altitude_and_speed_are_parameters():
    slow = Flight("ground", MIS_TAKEOFF_ALT=4.0, MPC_TKO_SPEED=0.8)
    fast = Flight("ground", MIS_TAKEOFF_ALT=4.0, MPC_TKO_SPEED=2.0)
    for f in (slow, fast):
        f.core.arm()
        assert f.core.takeoff() is None
        assert f.until(lambda f=f: f.core.mode is FlightMode.HOLD, 40.0)
        assert f.r[2] == pytest.approx(4.0, abs=0.2)
    assert fast.t < slow.t - 2.0  # 4 m at 2 m/s against 0.8 m/s


def test_goto_flies_straight_to_the_target_turning_to_the_yaw():
    f = airborne()
    target = (20.0, -10.0, 6.0)
    assert f.core.goto(target, yaw=math.radians(90.0)) is None
    start, n = f.refs[-1][1], len(f.refs)
    assert f.until(lambda: math.dist(f.r, target) < 0.3 and f.core.navigator.done, 40.0), f.r
    f.fly(3.0)
    assert math.dist(f.r, target) < 0.3 and f.core.mode is FlightMode.HOLD
    assert f.s[8] == pytest.approx(math.radians(90.0), abs=0.05)  # psi, ENU
    # along the line: every flown reference point within 0.2 m of the segment start-target
    u = [target[i] - start[i] for i in range(3)]
    length = math.sqrt(sum(c * c for c in u))
    off = []
    for _, p in f.refs[n:]:
        w = [p[i] - start[i] for i in range(3)]
        s = sum(w[i] * u[i] for i in range(3)) / length
        off.append(math.sqrt(max(0.0, sum(c * c for c in w) - s * s)))
    assert max(off) < 0.02  # the straight line (the join: a few mm from where it stopped)
    # the horizontal speed kept MPC_XY_CRUISE
    speeds = [math.hypot(b[1][0] - a[1][0], b[1][1] - a[1][1]) / (b[0] - a[0])
              for a, b in zip(f.refs[n:], f.refs[n + 1:])]
    assert max(speeds) <= 5.0 * 1.02


def test_goto_refusals():
    f = Flight("ground")
    assert f.core.goto((1.0, 1.0, 3.0)) == "goto refused: not armed"
    f.core.arm()
    assert f.core.goto((1.0, 1.0, 3.0)) == "goto refused: not flying (take off first)"
    f = airborne()
    assert "below the ground" in f.core.goto((0.0, 0.0, -1.0))
    assert f.core.goto((math.nan, 0.0, 3.0)) == "goto refused: the target is not a position"


def test_takeoff_refused_while_flying_and_when_disarmed():
    f = Flight("ground")
    assert "not armed" in f.core.takeoff()
    f = airborne()
    reason = f.core.takeoff()
    assert reason and reason.startswith("takeoff refused")


# -- land and return -------------------------------------------------------------------------
def test_land_goes_down_where_it_is_and_disarms_com_disarm_land_later():
    f = airborne(COM_DISARM_LAND=1.0)
    here = f.r
    assert f.core.land() is None
    assert f.until(lambda: not f.core.armed, 30.0), f.texts
    assert any(t.startswith("landed at") for t in f.texts)
    assert math.hypot(f.r[0] - here[0], f.r[1] - here[1]) < 0.1
    landed = next(t for t, text in f.said if text.startswith("landed at"))
    disarmed = next(t for t, text in f.said if text.startswith("disarmed"))
    assert disarmed - landed == pytest.approx(1.0, abs=0.05)


def test_rtl_climbs_flies_home_and_lands_there():
    f = airborne(RTL_RETURN_ALT=8.0, RTL_DESCEND_ALT=4.0)
    home = f.core.home
    assert f.core.goto((15.0, 10.0, 3.0)) is None
    assert f.until(lambda: f.core.navigator.done, 40.0)
    assert f.core.rtl() is None and f.core.mode is FlightMode.RTL
    zmax = [0.0]

    def down() -> bool:
        zmax[0] = max(zmax[0], f.r[2])
        return not f.core.armed

    assert f.until(down, 90.0), f.texts
    assert zmax[0] == pytest.approx(home[2] + 8.0, abs=0.3)  # climbed to RTL_RETURN_ALT
    assert math.hypot(f.r[0] - home[0], f.r[1] - home[1]) < 0.2  # landed at home
    assert any(t.startswith("landed at") for t in f.texts)


# -- missions --------------------------------------------------------------------------------
def _items(*points: tuple[float, float, float], rtl: bool = False) -> list[MissionItem]:
    items = [MissionItem.waypoint(i, *p) for i, p in enumerate(points)]
    if rtl:
        items.append(MissionItem(len(items), M.MAV_FRAME_MISSION,
                                 M.MAV_CMD_NAV_RETURN_TO_LAUNCH))
    return items


def test_mission_from_the_ground_takes_off_flies_and_returns():
    f = Flight("ground", RTL_RETURN_ALT=5.0, RTL_DESCEND_ALT=3.0)
    plan = build_plan(_items((0.0, 0.0, 3.0), (10.0, 0.0, 3.0), (10.0, 10.0, 3.0), rtl=True),
                      f.core.values)
    assert not isinstance(plan, str), plan
    f.core.set_mission(plan)
    f.core.arm()
    assert f.core.start() is None
    assert f.until(lambda: not f.core.armed, FAR), f.texts
    assert f.texts[0].startswith("mission: takeoff to")
    assert f.core.navigator.reached[:3] == [0, 1, 2]  # every waypoint, in order
    assert math.hypot(f.r[0], f.r[1]) < 0.2 and f.r[2] < 0.05  # landed at home


def test_a_mission_uploaded_in_flight_is_flown_from_where_the_vehicle_is():
    f = airborne()
    first = build_plan(_items((0.0, 0.0, 3.0), (30.0, 0.0, 3.0)), f.core.values)
    f.core.set_mission(first)
    assert f.core.start() is None
    f.fly(4.0)
    second = build_plan(_items((0.0, 5.0, 4.0), (0.0, 15.0, 4.0)), f.core.values)
    assert f.core.set_mission(second) is True  # it switched the flying mission
    assert f.until(lambda: math.dist(f.r, (0.0, 15.0, 4.0)) < 0.3
                   and f.core.navigator.done, 60.0), f.r
    assert max(r[1] for r in f.rows) < 25.0  # it never finished the first
    assert max_jerk(f.refs) < 30.0


# -- offboard --------------------------------------------------------------------------------
def test_offboard_needs_a_stream_then_follows_position_and_velocity_setpoints():
    f = airborne(COM_OF_LOSS_T=1.0)
    assert "no setpoint stream" in f.core.offboard()
    f.core.offboard_setpoint((5.0, 0.0, 3.0), None, None)
    assert f.core.offboard() is None and f.core.mode is FlightMode.OFFBOARD
    for _ in range(20):  # the stream at 2 Hz
        f.core.offboard_setpoint((5.0, 0.0, 3.0), None, None)
        f.fly(0.5)
    assert math.dist(f.refs[-1][1], (5.0, 0.0, 3.0)) < 0.05
    assert math.dist(f.r, (5.0, 0.0, 3.0)) < 0.25  # settling, and the offset above (~0.12 m)
    x0 = f.r[0]
    for _ in range(16):  # 1 m/s north (ENU y) for 8 s
        f.core.offboard_setpoint(None, (0.0, 1.0, 0.0), None)
        f.fly(0.5)
    assert f.r[1] > 4.0 and abs(f.r[0] - x0) < 0.2
    vy = (f.refs[-1][1][1] - f.refs[-101][1][1]) / (f.refs[-1][0] - f.refs[-101][0])
    assert vy == pytest.approx(1.0, abs=0.05)
    # the stream stops: after COM_OF_LOSS_T the vehicle holds
    f.fly(1.5)
    assert f.core.mode is FlightMode.HOLD and any("setpoints lost" in t for t in f.texts)
    y = f.r[1]
    f.fly(5.0)
    assert abs(f.r[1] - y) < 1.5  # it stopped


def _target(frame: int, mask: int, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), yaw=0.0):
    return M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, *pos, *vel, 0.0, 0.0, 0.0, yaw, 0.0)


POS_ONLY = 0b0000_1111_1111_1000  # everything but x, y, z ignored (yaw too)
VEL_YAW = 0b0000_1001_1100_0111  # vx, vy, vz and yaw


def test_decode_set_position_target_local_ned_in_both_frames():
    here = (10.0, 20.0, 5.0)
    sp = decode(_target(M.MAV_FRAME_LOCAL_NED, POS_ONLY, (1.0, 2.0, -3.0)), here, 0.0)
    assert sp == (pytest.approx((2.0, 1.0, 3.0)), None, None)  # NED -> ENU, no yaw
    sp = decode(_target(M.MAV_FRAME_LOCAL_OFFSET_NED, POS_ONLY, (1.0, 2.0, -3.0)), here, 0.0)
    assert sp[0] == pytest.approx((12.0, 21.0, 8.0))  # relative to the vehicle
    sp = decode(_target(M.MAV_FRAME_LOCAL_NED, POS_ONLY, (1.0, 2.0, 4.0)), here, 0.0)
    assert sp[0][2] == 0.0  # below the ground: raised to LND_ALT
    pos, vel, yaw = decode(_target(M.MAV_FRAME_LOCAL_NED, VEL_YAW, vel=(1.0, 0.0, -0.5),
                                   yaw=math.pi / 2), here, 0.0)
    assert pos is None and vel == pytest.approx((0.0, 1.0, 0.5))  # north, climbing
    assert yaw == pytest.approx(0.0)  # yaw east (NED pi/2) is ENU 0


def test_decode_refuses_what_it_cannot_fly_with_a_reason():
    assert "frame 4 is not supported" in decode(_target(M.MAV_FRAME_LOCAL_ENU, POS_ONLY),
                                                (0.0, 0.0, 0.0), 0.0)
    assert "neither a position nor a velocity" in decode(
        _target(M.MAV_FRAME_LOCAL_NED, 0b0000_1111_1111_1111), (0.0, 0.0, 0.0), 0.0)
    assert "not finite" in decode(_target(M.MAV_FRAME_LOCAL_NED, POS_ONLY,
                                          (math.nan, 0.0, 0.0)), (0.0, 0.0, 0.0), 0.0)


# -- the PX4 modes ---------------------------------------------------------------------------
def test_mode_of_maps_every_mode_and_refuses_the_others():
    for mode, (main, sub) in px4_modes.FOR_MODE.items():
        assert px4_modes.mode_of(main, sub) is mode
    assert px4_modes.mode_of(px4_modes.OFFBOARD, 7) is FlightMode.OFFBOARD
    assert px4_modes.mode_of(1, 0) is None  # MANUAL
    assert px4_modes.mode_of(px4_modes.AUTO, 8) is None  # FOLLOW_TARGET
    assert px4_modes.name(px4_modes.custom_mode_of(FlightMode.RTL)) == "AUTO.RTL"


# -- every switch ----------------------------------------------------------------------------
def test_every_switch_keeps_the_reference_jerk_bounded():
    """takeoff, goto, goto back, hold, return: r_d(t) has bounded jerk throughout (the stop
    before and the join after every switch)."""
    f = airborne()
    f.core.goto((10.0, 0.0, 3.0))
    f.fly(3.0)
    f.core.goto((0.0, 10.0, 5.0), yaw=1.0)  # in the middle of the first
    f.fly(3.0)
    f.core.hold()
    f.fly(2.0)
    f.core.rtl()
    f.until(lambda: not f.core.armed, FAR)
    # measured 28 m/s^3, at the hold: a stop that begins during the second goto's start
    # ramp (it keeps the ramp's slope, so the acceleration does not jump; 490 before it did)
    assert max_jerk(f.refs) < 40.0
