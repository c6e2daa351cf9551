"""Ground-station telemetry: which messages stream at what interval, and how they are built.

Builders read a ``Snapshot`` of the firmware's state, never the firmware itself. Every stream
runs on the firmware clock (the plant's clock in lockstep, the wall clock in real time) and
waits at least its interval of wall time between sends; HEARTBEAT is sent at 1 Hz of wall time
so a ground station sees the vehicle even before the plant connects. Intervals are per link and
settable with MAV_CMD_SET_MESSAGE_INTERVAL (interval in us; -1 disables; 0 restores the
default); no stream runs faster than MIN_INTERVAL_S.

What a PX4 ground station or MAVSDK needs, at PX4's default rates (mavlink_main.cpp, "normal"
mode): GLOBAL_POSITION_INT 5 Hz, GPS_RAW_INT 1 Hz (a simulated 3D fix: 10 satellites, HDOP 1),
HOME_POSITION 0.5 Hz (and on request), EXTENDED_SYS_STATE 1 Hz (the landed state), BATTERY_STATUS
0.5 Hz (fcu.modules.battery), VFR_HUD 4 Hz, ALTITUDE 1 Hz, SYS_STATUS 1 Hz with the sensor,
battery and pre-arm bits MAVSDK's health() reads. Geodetic positions are the local ENU position
about the origin HOME_LAT_E7/HOME_LON_E7/HOME_ALT (fcu.frames.enu_to_geodetic); home is the
first position fix unless MAV_CMD_DO_SET_HOME moved it.

Frames: positions and attitudes are sent in NED/FRD as MAVLink defines them (fcu.frames).
NAMED_VALUE_FLOAT carries m_hat [kg], rho [-], w_s [1/s], v_s [1/s], sat_count (steps on
which a guard saturated, fcu.control.outer_loop.SAT_*) and dropped (datagrams and messages
dropped on every link, the count SYS_STATUS errors_comm clips at 65535); in real time also
jitter_us (the largest period error since the previous report [us]) and overruns (a count).
DEBUG_FLOAT_ARRAY named "maneuver" (off by default) carries one full telemetry row
(groundstation.analysis.telemetry columns t..tau_z, t in data[0]) in float32, which ``gcs
record`` asks for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from fcu import frames
from fcu.contracts import Measurement, Vec3, VehicleStatus
from fcu.control import ControllerState, Evaluation
from fcu.mavlink import px4_modes
from fcu.modules.battery import CRITICAL, LOW, BatteryState

M = mavlink
HEARTBEAT = M.MAVLINK_MSG_ID_HEARTBEAT
SYS_STATUS = M.MAVLINK_MSG_ID_SYS_STATUS
ATTITUDE = M.MAVLINK_MSG_ID_ATTITUDE
LOCAL_POSITION_NED = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
ATTITUDE_TARGET = M.MAVLINK_MSG_ID_ATTITUDE_TARGET
POSITION_TARGET_LOCAL_NED = M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED
NAMED_VALUE_FLOAT = M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT
DEBUG_FLOAT_ARRAY = M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY
GLOBAL_POSITION_INT = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
GPS_RAW_INT = M.MAVLINK_MSG_ID_GPS_RAW_INT
HOME_POSITION = M.MAVLINK_MSG_ID_HOME_POSITION
EXTENDED_SYS_STATE = M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
BATTERY_STATUS = M.MAVLINK_MSG_ID_BATTERY_STATUS
VFR_HUD = M.MAVLINK_MSG_ID_VFR_HUD
ALTITUDE = M.MAVLINK_MSG_ID_ALTITUDE

#: Default intervals [s] per message id (0 = off unless requested).
DEFAULT_INTERVALS: dict[int, float] = {
    SYS_STATUS: 1.0,
    ATTITUDE: 0.02,
    LOCAL_POSITION_NED: 0.02,
    ATTITUDE_TARGET: 0.05,
    POSITION_TARGET_LOCAL_NED: 0.05,
    NAMED_VALUE_FLOAT: 0.1,
    DEBUG_FLOAT_ARRAY: 0.0,
    GLOBAL_POSITION_INT: 0.2,
    GPS_RAW_INT: 1.0,
    HOME_POSITION: 2.0,
    EXTENDED_SYS_STATE: 1.0,
    BATTERY_STATUS: 2.0,
    VFR_HUD: 0.25,
    ALTITUDE: 1.0,
}
STREAMABLE = set(DEFAULT_INTERVALS) | {HEARTBEAT}
MIN_INTERVAL_S = 0.001  # no stream runs faster than 1 kHz, whatever a client asks

class StreamSchedule:
    """Per-link message intervals and due times on the firmware clock [s]."""

    def __init__(self) -> None:
        self.interval: dict[int, float] = dict(DEFAULT_INTERVALS)
        self.next_due: dict[int, float] = {mid: 0.0 for mid in self.interval}
        self.next_wall: dict[int, float] = {mid: 0.0 for mid in self.interval}

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """Apply MAV_CMD_SET_MESSAGE_INTERVAL; False if the message cannot be streamed. An
        interval below MIN_INTERVAL_S is raised to it (PX4 likewise caps a stream's rate)."""
        if msg_id not in STREAMABLE or msg_id == HEARTBEAT:
            return False
        if interval_us == 0:
            self.interval[msg_id] = DEFAULT_INTERVALS[msg_id]
        elif interval_us < 0:
            self.interval[msg_id] = 0.0
        else:
            self.interval[msg_id] = max(MIN_INTERVAL_S, interval_us / 1e6)
        self.next_due[msg_id] = 0.0
        self.next_wall[msg_id] = 0.0
        return True

    def due(self, now: float, wall: float) -> list[int]:
        """Message ids due at firmware time ``now`` [s]; reschedules them.

        A stream also waits one interval of wall time ``wall`` [s] between sends, so a lockstep
        flight at many times real time does not flood ground stations; the telemetry row
        (DEBUG_FLOAT_ARRAY, which recorders ask for) follows the firmware clock alone.
        """
        out = []
        for mid, iv in self.interval.items():
            if iv > 0.0 and now >= self.next_due[mid]:
                if mid != DEBUG_FLOAT_ARRAY:
                    if wall < self.next_wall[mid]:
                        continue
                    self.next_wall[mid] = wall + iv
                out.append(mid)
                nd = self.next_due[mid] + iv
                self.next_due[mid] = nd if nd > now else now + iv
        return out

    def reset_clock(self) -> None:
        for mid in self.next_due:
            self.next_due[mid] = 0.0
            self.next_wall[mid] = 0.0


@dataclass(frozen=True, slots=True)
class Snapshot:
    """What the streams report, read once from the firmware when something is due: the vehicle
    status, the latest measurement and (while a maneuver runs) evaluation, the controller state,
    link and loop health. Builders only read it."""

    status: VehicleStatus
    meas: Measurement | None
    ev: Evaluation | None  # None unless a maneuver runs
    st: ControllerState
    thrust_max: float  # [N] LIM_THR_MAX, ATTITUDE_TARGET's thrust is u / thrust_max
    plant_alive: bool
    load_permille: int
    dropped: int  # datagrams and messages dropped on every link
    drop_rate_permyriad: int
    missed: int
    duplicates: int
    resets: int
    overruns: int
    sat_count: int
    lockstep: bool
    jitter_us: float  # real time: the largest period error since the last report [us]
    row: tuple[float, ...] | None  # the latest telemetry row
    row_usec: int
    store_ok: bool = True  # the parameter store saves (SYS_STATUS LOGGING health)
    battery: BatteryState = field(default_factory=lambda: BatteryState(16.2, 0.0, 0.0, 1.0))
    home: Vec3 | None = None  # ENU [m]
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)  # lat, lon [deg], alt AMSL [m]
    ground_z: float = 0.0  # [m] ENU up: where the ground is (LND_ALT)
    armable: bool = False  # the arming checks pass (SYS_STATUS PREARM_CHECK)
    time_usec: int = 0  # the firmware clock [us]

    def geodetic(self, r: Vec3) -> tuple[int, int, int]:
        """(lat, lon [deg 1e7], alt AMSL [mm]) of an ENU position."""
        lat, lon, alt = frames.enu_to_geodetic(r[0], r[1], r[2], *self.origin)
        return round(lat * 1e7), round(lon * 1e7), round(alt * 1000.0)


def heartbeat(status: VehicleStatus) -> M.MAVLink_heartbeat_message:
    """HEARTBEAT for the ground stations: PX4's custom mode of the commander's mode;
    MAV_STATE_CRITICAL while the plant-link failsafe holds the vehicle."""
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED \
        | M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_AUTO_ENABLED
    if status.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    state = M.MAV_STATE_ACTIVE if status.armed else M.MAV_STATE_STANDBY
    if status.failsafe:
        state = M.MAV_STATE_CRITICAL
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base,
                                       px4_modes.custom_mode_of(status.mode), state, 3)


#: What SYS_STATUS says is present (and enabled): the simulated sensors and the controllers.
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_AHRS)
CONTROL = (M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
PRESENT = (SENSORS | CONTROL | M.MAV_SYS_STATUS_LOGGING | M.MAV_SYS_STATUS_SENSOR_BATTERY
           | M.MAV_SYS_STATUS_PREARM_CHECK)


def _health(snap: Snapshot) -> int:
    """Sensors and control healthy while the plant's state arrives (and the loop runs), the
    store while it saves, the battery while it is not low, pre-arm while arming would pass
    (always while armed, as MAVLink defines it)."""
    bits = (SENSORS | CONTROL) if snap.plant_alive else 0
    if snap.store_ok:
        bits |= M.MAV_SYS_STATUS_LOGGING
    if snap.battery.healthy:
        bits |= M.MAV_SYS_STATUS_SENSOR_BATTERY
    if snap.armable or snap.status.armed:
        bits |= M.MAV_SYS_STATUS_PREARM_CHECK
    return bits


def _sys_status(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    b = snap.battery
    return [M.MAVLink_sys_status_message(
        onboard_control_sensors_present=PRESENT, onboard_control_sensors_enabled=PRESENT,
        onboard_control_sensors_health=_health(snap), load=min(1000, snap.load_permille),
        voltage_battery=min(65535, round(b.voltage * 1000.0)),
        current_battery=min(32767, round(b.current * 100.0)),
        battery_remaining=round(b.remaining * 100.0),
        drop_rate_comm=min(10000, snap.drop_rate_permyriad),
        errors_comm=min(65535, snap.dropped), errors_count1=min(65535, snap.missed),
        errors_count2=min(65535, snap.duplicates), errors_count3=min(65535, snap.resets),
        errors_count4=snap.overruns & 0xFFFF)]


def _heading_cdeg(m: Measurement) -> int:
    """Heading [cdeg, 0..35999] from the ENU yaw (north = 0, east = 9000)."""
    return round(math.degrees(frames.euler_enu_to_ned(*m.eta)[2]) * 100.0) % 36000


def _global_position(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    m = snap.meas
    lat, lon, alt = snap.geodetic(m.r)
    home_z = snap.home[2] if snap.home is not None else 0.0
    vx, vy, vz = frames.enu_to_ned(m.v)
    return [M.MAVLink_global_position_int_message(
        t_ms, lat, lon, alt, round((m.r[2] - home_z) * 1000.0), round(vx * 100.0),
        round(vy * 100.0), round(vz * 100.0), _heading_cdeg(m))]


def _gps_raw(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    m = snap.meas
    if m is None:  # a receiver without a fix
        return [M.MAVLink_gps_raw_int_message(snap.time_usec, M.GPS_FIX_TYPE_NO_FIX, 0, 0, 0,
                                              65535, 65535, 0, 65535, 0)]
    lat, lon, alt = snap.geodetic(m.r)
    ground = math.hypot(m.v[0], m.v[1])
    cog = round(math.degrees(math.atan2(m.v[0], m.v[1])) * 100.0) % 36000 if ground > 0.1 \
        else 65535
    return [M.MAVLink_gps_raw_int_message(
        snap.time_usec, M.GPS_FIX_TYPE_3D_FIX, lat, lon, alt, 100, 150, round(ground * 100.0),
        cog, 10, alt, 500, 800, 200, 0, 0)]


def _home_position(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    if snap.home is None:
        return []
    lat, lon, alt = snap.geodetic(snap.home)
    x, y, z = frames.enu_to_ned(snap.home)
    return [M.MAVLink_home_position_message(lat, lon, alt, x, y, z, [1.0, 0.0, 0.0, 0.0],
                                            0.0, 0.0, 0.0, snap.time_usec)]


def _extended_sys_state(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    return [M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED,
                                                 int(snap.status.landed))]


def _battery_status(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    b = snap.battery
    state = (M.MAV_BATTERY_CHARGE_STATE_CRITICAL if b.remaining <= CRITICAL
             else M.MAV_BATTERY_CHARGE_STATE_LOW if b.remaining <= LOW
             else M.MAV_BATTERY_CHARGE_STATE_OK)
    voltages = [min(65534, round(b.voltage * 1000.0))] + [65535] * 9  # the pack in cell 0
    return [M.MAVLink_battery_status_message(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, voltages,
        min(32767, round(b.current * 100.0)), round(b.used_mah), -1,
        round(b.remaining * 100.0), 0, state, [0, 0, 0, 0], 0, 0)]


def _vfr_hud(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    m = snap.meas
    ground = math.hypot(m.v[0], m.v[1])
    throttle = round(100.0 * snap.ev.u / snap.thrust_max) if snap.ev is not None and \
        snap.thrust_max > 0 else 0
    return [M.MAVLink_vfr_hud_message(ground, ground, _heading_cdeg(m) // 100,
                                      max(0, min(100, throttle)), snap.origin[2] + m.r[2],
                                      m.v[2])]


def _altitude(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    z = snap.meas.r[2]
    amsl = snap.origin[2] + z
    home_z = snap.home[2] if snap.home is not None else 0.0
    return [M.MAVLink_altitude_message(snap.time_usec, amsl, amsl, z, z - home_z, math.nan,
                                       z - snap.ground_z)]


def _attitude(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    m = snap.meas
    phi, theta, psi = frames.euler_enu_to_ned(*m.eta)
    p, q, r = frames.flu_to_frd(m.omega)
    return [M.MAVLink_attitude_message(t_ms, phi, theta, psi, p, q, r)]


def _local_position(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    m = snap.meas
    x, y, z = frames.enu_to_ned(m.r)
    vx, vy, vz = frames.enu_to_ned(m.v)
    return [M.MAVLink_local_position_ned_message(t_ms, x, y, z, vx, vy, vz)]


def _attitude_target(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    ev = snap.ev
    q = frames.quat_enu_flu_to_ned_frd(frames.quat_from_euler(ev.phi_d, ev.theta_d, ev.psi_d))
    tmax = snap.thrust_max
    thrust = ev.u / tmax if tmax > 0 else 0.0
    # body rates are not commanded by this message: ignore them (type_mask bits 0-2)
    return [M.MAVLink_attitude_target_message(t_ms, 0b00000111, list(q), 0.0, 0.0, 0.0,
                                              thrust)]


def _position_target(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    x, y, z = frames.enu_to_ned(snap.ev.r_d)
    mask = 0b0000_1111_1111_1000  # position only
    return [M.MAVLink_position_target_local_ned_message(
        t_ms, M.MAV_FRAME_LOCAL_NED, mask, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0)]


def _debug_row(snap: Snapshot, t_ms: int) -> list[M.MAVLink_message]:
    row = snap.row
    if row is None:
        return []
    data = list(row) + [0.0] * (58 - len(row))
    return [M.MAVLink_debug_float_array_message(snap.row_usec, b"maneuver", 1, data)]


#: stream -> (what the snapshot must hold: "" always, "meas" a measurement, "ev" a running
#: maneuver's evaluation; the builder)
_BUILDERS = {
    SYS_STATUS: ("", _sys_status),
    GPS_RAW_INT: ("", _gps_raw),
    HOME_POSITION: ("", _home_position),
    EXTENDED_SYS_STATE: ("", _extended_sys_state),
    BATTERY_STATUS: ("", _battery_status),
    GLOBAL_POSITION_INT: ("meas", _global_position),
    VFR_HUD: ("meas", _vfr_hud),
    ALTITUDE: ("meas", _altitude),
    ATTITUDE: ("meas", _attitude),
    LOCAL_POSITION_NED: ("meas", _local_position),
    ATTITUDE_TARGET: ("ev", _attitude_target),
    POSITION_TARGET_LOCAL_NED: ("ev", _position_target),
    NAMED_VALUE_FLOAT: ("ev", lambda snap, t_ms: _named_values(snap, snap.ev, t_ms)),
    DEBUG_FLOAT_ARRAY: ("ev", _debug_row),
}


def build(mid: int, snap: Snapshot, time_boot_ms: int) -> list[M.MAVLink_message]:
    """Messages for stream ``mid`` from a snapshot of the firmware's state (none when the
    snapshot lacks what the stream reports)."""
    entry = _BUILDERS.get(mid)
    if entry is None:
        return []
    needs, builder = entry
    if (needs and snap.meas is None) or (needs == "ev" and snap.ev is None):
        return []
    return builder(snap, time_boot_ms)


def _named_values(snap: Snapshot, ev: Evaluation, time_boot_ms: int) -> list[M.MAVLink_message]:
    st = snap.st
    nv = M.MAVLink_named_value_float_message
    out = [nv(time_boot_ms, b"m_hat", 1.0 / st.k_hat), nv(time_boot_ms, b"rho", st.rho),
           nv(time_boot_ms, b"w_s", st.w_s), nv(time_boot_ms, b"v_s", ev.v_s),
           nv(time_boot_ms, b"sat_count", float(snap.sat_count)),
           # every datagram or message dropped on any link (SYS_STATUS errors_comm stops at 65535)
           nv(time_boot_ms, b"dropped", float(snap.dropped))]
    if not snap.lockstep:  # real time: the loop's health since the last report
        out.append(nv(time_boot_ms, b"jitter_us", snap.jitter_us))
        out.append(nv(time_boot_ms, b"overruns", float(snap.overruns)))
    return out
