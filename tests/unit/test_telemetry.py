"""The telemetry PX4 clients rely on (issue 12), in process: the simulated battery, the stream
builders (every one packs, reports in NED/geodetic as MAVLink defines, and is client-settable),
SYS_STATUS health, the firmware version's encoding."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as M

from fcu import frames
from fcu import params as ptable
from fcu.contracts import FlightMode, LandedState, Measurement, VehicleStatus
from fcu.control.controller import ControllerState
from fcu.modules import battery as bat
from fcu.modules.gcs import streams

ORIGIN = (47.397742, 8.545594, 488.0)  # HOME_LAT_E7, HOME_LON_E7, HOME_ALT defaults


def defaults() -> dict[str, float]:
    return {p.name: p.default for p in ptable.PARAMS}


def snapshot(meas: Measurement | None = None, **kw) -> streams.Snapshot:
    base = dict(status=VehicleStatus(FlightMode.HOLD, False, False,
                                     landed=LandedState.ON_GROUND),
                meas=meas, ev=None, st=ControllerState(k_hat=0.5), thrust_max=40.0,
                plant_alive=True, load_permille=100, dropped=0, drop_rate_permyriad=0,
                missed=0, duplicates=0, resets=0, overruns=0, sat_count=0, lockstep=True,
                jitter_us=0.0, row=None, row_usec=0, origin=ORIGIN, home=(0.0, 0.0, 0.0),
                time_usec=1_000_000, armable=True)
    base.update(kw)
    return streams.Snapshot(**base)


def at(r=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), psi=0.0) -> Measurement:
    return Measurement(r, v, (0.0, 0.0, psi), (0.0, 0.0, 0.0))


def only(mid: int, snap: streams.Snapshot) -> M.MAVLink_message:
    msgs = streams.build(mid, snap, 1234)
    assert len(msgs) == 1
    mav = M.MAVLink(None, 1, 1)
    msgs[0].pack(mav)  # every field within its wire type's range
    return msgs[0]


# -- the battery ---------------------------------------------------------------------------------
def test_battery_draws_nothing_disarmed_and_drains_armed() -> None:
    b = bat.Battery(defaults())
    full = b.state
    assert full.remaining == 1.0 and full.voltage == pytest.approx(4 * 4.05)
    b.step(10.0, 20.0, armed=False)
    assert b.state == full
    b.step(3600.0, 10.0, armed=True)  # an hour at 10 N: I = 0.5 + 1.2 * 10 = 12.5 A
    s = b.state
    assert s.current == pytest.approx(12.5) and s.used_mah == pytest.approx(12500.0)
    assert s.remaining == pytest.approx(0.5)  # floored at SIM_BAT_MIN_PCT = 50 %
    assert s.voltage == pytest.approx(4 * (3.5 + 0.55 * 0.5) - 0.005 * 12.5)


@given(st.integers(1, 30), st.floats(0.0, 40.0))
def test_battery_voltage_and_charge_never_rise_under_load(steps, u0) -> None:
    values = defaults() | {"SIM_BAT_MIN_PCT": 0.0, "BAT1_CAPACITY": 100.0}
    b = bat.Battery(values)
    b.step(1.0, u0, armed=True)
    last = b.state
    for _ in range(steps):
        b.step(1.0, u0, armed=True)  # the same load: only the charge changes
        s = b.state
        assert s.remaining <= last.remaining and s.voltage <= last.voltage + 1e-12
        assert 0.0 <= s.remaining <= 1.0
        last = s


def test_battery_status_reports_the_pack_and_its_charge_state() -> None:
    for remaining, state in ((0.9, M.MAV_BATTERY_CHARGE_STATE_OK),
                             (0.1, M.MAV_BATTERY_CHARGE_STATE_LOW),
                             (0.05, M.MAV_BATTERY_CHARGE_STATE_CRITICAL)):
        s = bat.BatteryState(15.1, 12.5, 400.0, remaining)
        m = only(M.MAVLINK_MSG_ID_BATTERY_STATUS, snapshot(battery=s))
        assert m.voltages[0] == 15100 and m.voltages[1:] == [65535] * 9
        assert (m.current_battery, m.current_consumed) == (1250, 400)
        assert m.battery_remaining == round(remaining * 100) and m.charge_state == state


# -- positions ---------------------------------------------------------------------------------
@given(st.floats(-5000, 5000), st.floats(-5000, 5000), st.floats(-100, 1000),
       st.floats(-20, 20), st.floats(-20, 20), st.floats(-5, 5))
def test_global_position_is_the_enu_position_about_the_origin(e, n, u, ve, vn, vu) -> None:
    m = only(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
             snapshot(at((e, n, u), (ve, vn, vu)), home=(0.0, 0.0, 2.0)))
    back = frames.geodetic_to_enu(m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0, *ORIGIN)
    assert math.dist(back, (e, n, u)) < 0.02  # 1e-7 deg is about 1 cm
    assert m.relative_alt == round((u - 2.0) * 1000.0)  # above home [mm]
    assert (m.vx, m.vy, m.vz) == (round(vn * 100), round(ve * 100), round(-vu * 100))  # NED


def test_heading_is_clockwise_from_north() -> None:
    for psi_enu, hdg in ((math.pi / 2, 0), (0.0, 9000), (-math.pi / 2, 18000), (math.pi, 27000)):
        m = only(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, snapshot(at(psi=psi_enu)))
        assert m.hdg == hdg


def test_home_position_and_gps() -> None:
    m = only(M.MAVLINK_MSG_ID_HOME_POSITION, snapshot(home=(10.0, 0.0, 0.0)))
    assert (m.x, m.y, m.z) == pytest.approx((0.0, 10.0, 0.0))  # NED
    assert m.longitude > round(ORIGIN[1] * 1e7) and m.latitude == round(ORIGIN[0] * 1e7)
    assert streams.build(M.MAVLINK_MSG_ID_HOME_POSITION, snapshot(home=None), 0) == []
    g = only(M.MAVLINK_MSG_ID_GPS_RAW_INT, snapshot(at((0.0, 0.0, 1.0), (0.0, 3.0, 0.0))))
    assert g.fix_type == M.GPS_FIX_TYPE_3D_FIX and g.satellites_visible == 10
    assert (g.vel, g.cog, g.alt) == (300, 0, 489000)  # 3 m/s north, AMSL [mm]
    nofix = only(M.MAVLINK_MSG_ID_GPS_RAW_INT, snapshot(None))
    assert nofix.fix_type == M.GPS_FIX_TYPE_NO_FIX


def test_altitude_and_vfr_hud() -> None:
    snap = snapshot(at((0.0, 0.0, 5.0), (3.0, 4.0, 0.5)), home=(0.0, 0.0, 1.0), ground_z=0.2)
    a = only(M.MAVLINK_MSG_ID_ALTITUDE, snap)
    assert (a.altitude_amsl, a.altitude_local, a.altitude_relative) == \
        pytest.approx((493.0, 5.0, 4.0))
    assert a.bottom_clearance == pytest.approx(4.8)
    h = only(M.MAVLINK_MSG_ID_VFR_HUD, snap)
    assert (h.groundspeed, h.alt, h.climb) == pytest.approx((5.0, 493.0, 0.5))


@pytest.mark.parametrize("landed", list(LandedState))
def test_extended_sys_state_says_the_landed_state(landed) -> None:
    m = only(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
             snapshot(status=VehicleStatus(FlightMode.HOLD, True, False, landed=landed)))
    assert m.landed_state == int(landed)


# -- SYS_STATUS health -----------------------------------------------------------------------
def test_sys_status_health_bits() -> None:
    ok = only(M.MAVLINK_MSG_ID_SYS_STATUS, snapshot())
    assert ok.onboard_control_sensors_present == ok.onboard_control_sensors_enabled \
        == ok.onboard_control_sensors_health == streams.PRESENT
    for kw, lost in ((dict(plant_alive=False), streams.SENSORS | streams.CONTROL),
                     (dict(store_ok=False), M.MAV_SYS_STATUS_LOGGING),
                     (dict(battery=bat.BatteryState(14.0, 0.0, 0.0, 0.1)),
                      M.MAV_SYS_STATUS_SENSOR_BATTERY),
                     (dict(armable=False), M.MAV_SYS_STATUS_PREARM_CHECK)):
        m = only(M.MAVLINK_MSG_ID_SYS_STATUS, snapshot(**kw))
        assert m.onboard_control_sensors_health == streams.PRESENT & ~lost, kw
    armed = VehicleStatus(FlightMode.MANEUVER, True, True, landed=LandedState.IN_AIR)
    m = only(M.MAVLINK_MSG_ID_SYS_STATUS, snapshot(armable=False, status=armed))
    assert m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK  # armed: passed
    assert (m.voltage_battery, m.battery_remaining) == (16200, 100)


def test_every_stream_is_client_settable() -> None:
    sched = streams.StreamSchedule()
    for mid in streams._BUILDERS:
        assert sched.set_interval(mid, 200_000), mid
        assert sched.set_interval(mid, -1), mid  # -1: off
    assert not sched.set_interval(M.MAVLINK_MSG_ID_POWER_STATUS, 200_000)


def test_firmware_version_encodes_the_package_version() -> None:
    from importlib.metadata import version

    from fcu.app import firmware_version

    major, minor, patch = (int(x) for x in version("maneuver-sitl").split(".")[:3])
    assert firmware_version() == major << 24 | minor << 16 | patch << 8 | 255
