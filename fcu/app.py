"""``fcu``: the firmware process, as wiring and a loop. The modules it wires: the core
(fcu.modules.core: commander, navigator, controller), the plant link
(fcu.modules.plant_link), the ground-station links and servers (fcu.modules.gcs: commands,
streams, parameters, missions) and the onboard logger (fcu.modules.logger).

    fcu [--mode lockstep|realtime] [--rate HZ] [--plant HOST:PORT] [--plant-api native|px4]
        [--sysid 1] [--bind ADDR] [--remote-host HOST] [--gcs-port 14550] [--api-port 14540+i]
        [--gcs-local-port 18570+i] [--api-local-port 14580+i] [--params FILE] [--log-dir DIR]
        [--plant-timeout S] [--gcs-timeout S] [--gcs-loss-action continue|hold|land]
        [--signing-key FILE] [--uid N]

Links (MAVLink 2, common dialect); instance i = sysid - 1, as PX4 SITL numbers them:
  plant   --plant-api native (UDP): sends HEARTBEAT (1 Hz wall) to the bridge at --plant;
          receives ODOMETRY, answers each with one HIL_ACTUATOR_CONTROLS (lockstep) or sends one
          per tick (real-time). --plant-api px4 (TCP, lockstep): PX4's simulator API to the
          simulator listening at --plant (fcu.modules.plant_link_px4): HIL_SENSOR and
          HIL_STATE_QUATERNION in, HIL_ACTUATOR_CONTROLS with motor commands out.
  gcs     UDP local 18570 + i, remote 14550 (QGroundControl listens there)
  api     UDP local 14580 + i, remote 14540 + i (MAVSDK listens there)
          Each sends HEARTBEAT (1 Hz) and its telemetry streams (fcu.modules.gcs.streams) to its
          remote port from boot, and answers whoever talks to its local port: the parameter
          and mission protocols, COMMAND_LONG and COMMAND_INT (fcu.modules.gcs.commands),
          offboard setpoints (SET_POSITION_TARGET_LOCAL_NED).

Lockstep: the plant owns time; the firmware's clock is the time_usec of the last state, and it
runs exactly one control step per new state. Real-time: a fixed-rate loop on the wall clock
that uses the newest state and counts overruns and period jitter.

Link failsafes (docs/faults.md): no state from the plant for --plant-timeout seconds (wall)
drops the SYS_STATUS health bits; in real time, while a maneuver runs, it also enters the
failsafe of fcu.modules.core (controller and maneuver clock frozen, hover thrust, zero torque),
announced by STATUSTEXT "plant link lost: failsafe" and HEARTBEAT system_status
MAV_STATE_CRITICAL, until states arrive again ("plant link back: continuing"). No message from any
ground station for --gcs-timeout seconds (wall in real time, firmware clock = simulated time in
lockstep) while a maneuver runs triggers --gcs-loss-action: continue, hold (pause: v_s ramps to
zero, the vehicle holds on the path until MAV_CMD_DO_PAUSE_CONTINUE) or land (as
MAV_CMD_NAV_LAND: stop on the path, descend straight down, disarm COM_DISARM_LAND after
touchdown; fcu.modules.core.FirmwareCore.land).

Each maneuver is logged onboard (fcu.modules.logger) into --log-dir. On SIGTERM/SIGINT the firmware
closes the log, prints one summary line on stderr and exits 0.
"""

from __future__ import annotations

import argparse
import math
import secrets
import select
import signal
import sys
import time
from array import array
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from fcu.contracts import ActuatorOutputs, Severity
from fcu.frames import geodetic_to_enu
from fcu.mavlink.link import Addr, UdpLink
from fcu.modules.control_allocator import allocation_input, allocation_problem, motor_output
from fcu.modules.core import FirmwareCore
from fcu.modules.gcs import offboard, streams
from fcu.modules.gcs.commands import CommandDispatcher
from fcu.modules.gcs.links import Endpoint, GcsLink, GroundStations, px4_endpoints
from fcu.modules.gcs.missions import Missions
from fcu.modules.gcs.param_server import ParamServer
from fcu.modules.logger import Logger
from fcu.modules.navigator.param_path import table_problem
from fcu.modules.options import PLANT_TIMEOUT_S, add_failsafe_options
from fcu.modules.plant_link import NativePlantLink, PlantLink
from fcu.modules.plant_link_px4 import Px4PlantLink
from fcu.platform.argtypes import (
    OneLineParser,
    bounded,
    hostport,
    int_range,
    rate_hz,
    sysid,
    udp_port,
)
from fcu.platform.scheduling import add_scheduling_options, apply_scheduling

M = mavlink
DEFAULT_SPIN_US = 200.0  # default --spin-us: real time, polling awake before each tick [us]
TICK_MARGIN_S = 50e-6  # real time: ground-station decoding stops this long before a tick [s]
STALL_REPORT_S = 5.0  # after a stall, SYS_STATUS shows the control unhealthy this long [s]
#: What AUTOPILOT_VERSION says the firmware does (only what it does: MAVSDK and QGroundControl
#: choose their protocols by these bits)
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2)


def firmware_version() -> int:
    """AUTOPILOT_VERSION.flight_sw_version of this package's version: major << 24 | minor << 16
    | patch << 8 | FIRMWARE_VERSION_TYPE_OFFICIAL, as PX4 encodes its own."""
    try:
        from importlib.metadata import version

        parts = [int(p) for p in version("maneuver-sitl").split(".")[:3]]
    except Exception:  # noqa: BLE001 - not installed: a development build
        parts = [0, 0, 0]
    major, minor, patch = (parts + [0, 0, 0])[:3]
    return (major & 0xFF) << 24 | (minor & 0xFF) << 16 | (patch & 0xFF) << 8 | 255


@dataclass
class LoopStats:
    """The real-time loop's health: overruns, period errors, the share of time spent busy."""

    overruns: int = 0
    jitter_us: array = field(default_factory=lambda: array("f"))
    jitter_window_max: float = 0.0  # largest |period error| [us] since the last report
    busy: float = 0.0  # [s] spent handling datagrams since the last housekeeping
    busy_since: float = field(default_factory=time.monotonic)
    load_permille: int = 0
    stalls: int = 0  # ticks later than a plant timeout: the loop itself stopped
    stalled_until: float = -math.inf  # [s monotonic] SYS_STATUS shows control unhealthy

    def period(self, err_us: float) -> None:
        self.jitter_us.append(err_us)
        a = abs(err_us)
        if a > self.jitter_window_max:
            self.jitter_window_max = a

    def take_load(self, now: float) -> None:
        span = now - self.busy_since
        if span > 0:
            self.load_permille = int(1000 * self.busy / span)
        self.busy, self.busy_since = 0.0, now

    def percentiles(self) -> str:
        js = sorted(abs(x) for x in self.jitter_us)
        if not js:
            return ""
        p = lambda q: js[min(len(js) - 1, int(q * (len(js) - 1)))]  # noqa: E731
        return (f"overruns {self.overruns}, period error p50 {p(0.5):.0f} us, "
                f"p99 {p(0.99):.0f} us, max {js[-1]:.0f} us")


class Firmware:
    """The firmware process: its modules, wired to its links and clocks."""

    def __init__(self, mode: str = "lockstep", rate: float = 500.0,
                 plant: Addr = ("127.0.0.1", 4560), bind: str = "127.0.0.1",
                 endpoints: tuple[Endpoint, ...] | None = None, sysid: int = 1,
                 params_file: Path | None = None, log_dir: Path | None = None,
                 plant_timeout: float = PLANT_TIMEOUT_S, gcs_timeout: float = 0.0,
                 gcs_loss_action: str = "hold", signing_key: bytes | None = None,
                 uid: int | None = None, plant_api: str = "native") -> None:
        self.mode = mode
        self.lockstep = mode == "lockstep"
        self.rate = rate
        self.sysid = sysid
        self.signing = signing_key is not None
        # this boot's identity in AUTOPILOT_VERSION: a launcher knows the firmware it started
        self.uid = uid if uid is not None else secrets.randbits(64)
        self.plant_timeout = plant_timeout
        self.gcs_timeout = gcs_timeout  # 0 = off
        self.gcs_loss_action = gcs_loss_action
        self.fw_time = 0.0  # firmware clock [s]: the plant's in lockstep, the wall's in real time
        self.stop_requested = False
        self.handler_errors = 0  # messages whose handling raised (counted, dropped)
        self._setpoint_refused = -math.inf  # when a refused setpoint was last reported
        self.loop = LoopStats()
        self.spin = DEFAULT_SPIN_US / 1e6  # real time: [s] before a tick spent polling, awake
        self.gcs_heard_ever = False  # a ground station has talked to us since start-up
        self.gcs_heard_wall = -math.inf  # [s monotonic] of the last ground-station message
        self.gcs_silence_fw = 0.0  # lockstep: firmware-clock seconds since that message
        self.last_row: tuple[float, ...] | None = None
        self.last_row_usec = 0
        self.logger = Logger(log_dir)
        self.gcs = GroundStations(endpoints or px4_endpoints(sysid - 1, bind), sysid,
                                  signing_key, greet=self._greet, on_heard=self._gcs_heard)
        self.params_file = params_file
        self._boot()
        self.plant: PlantLink
        if plant_api == "px4":
            if not self.lockstep:
                raise ValueError("--plant-api px4 runs in lockstep only: the simulator's "
                                 "HIL_SENSOR time is the firmware's clock")
            self.plant = Px4PlantLink(plant, sysid, self.core.expected_dt_us,
                                      step=self._plant_step, hold=self._plant_hold,
                                      on_reset=self._plant_reset, heartbeat=self.heartbeat)
        else:
            self.plant = NativePlantLink(UdpLink(bind=(bind, 0), remote=plant, sysid=sysid,
                                                 compid=1),
                                         self.lockstep, self.core.expected_dt_us,
                                         step=self._plant_step, on_reset=self._plant_reset)
        self.missions = Missions(sysid, lambda: self.core, send=self.gcs.send_to,
                                 broadcast=self.gcs.broadcast, statustext=self.statustext)
        self.commands = CommandDispatcher(sysid, self)
        self._gcs_socks = list(self.gcs.socks())
        self._socks = [self.plant.fileno(), *self._gcs_socks]

    def _boot(self) -> None:
        """Read the parameter store and build the core: at start-up and on reboot."""
        self.params = ParamServer(self.params_file, self.sysid, 1, send=self.gcs.send_to,
                                  on_change=self._params_changed, locked=self._param_locked,
                                  check=self._table_problem, on_store_error=self._store_error)
        for w in self.params.warnings:
            print(f"fcu: {w}", file=sys.stderr)
        self.core = FirmwareCore(self.params.values, self.rate, log_row=self._log_row,
                                 notify=self.statustext)

    # -- what the modules ask of the process (fcu.modules.gcs.commands.CommandTarget) -----
    def plant_alive(self) -> bool:
        return time.monotonic() - self.plant.seen < self.plant_timeout

    def heartbeat(self) -> M.MAVLink_heartbeat_message:
        return streams.heartbeat(self.core.status())

    def statustext(self, text: str, severity: int = Severity.WARNING) -> None:
        self.gcs.statustext(text, severity)

    def maneuver_started(self) -> None:
        self.logger.open({"sysid": self.sysid, "mode": self.mode, "rate_hz": self.rate,
                          "params": self.core.values})

    def maneuver_ended(self) -> None:
        closed = self.logger.close()
        if closed is not None:
            self.statustext(f"log {closed[0].name} {closed[1]} rows", Severity.INFO)

    def reboot(self) -> None:
        """Restart the firmware in place: re-read the persisted parameters, reset the core."""
        self.statustext("rebooting: parameters re-read from storage", Severity.INFO)
        self.maneuver_ended()
        plan = self.core.mission
        self._boot()
        self.core.set_mission(plan)  # the mission store survives, as PX4's dataman does
        self.gcs.reset_schedules()

    def enu_of(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        """A geodetic position [deg, deg, m AMSL] in local ENU metres about the origin."""
        v = self.core.values
        return geodetic_to_enu(lat, lon, alt, v["HOME_LAT_E7"] * 1e-7, v["HOME_LON_E7"] * 1e-7,
                               v["HOME_ALT"])

    def one_shot(self, mid: int) -> list[M.MAVLink_message]:
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return [M.MAVLink_autopilot_version_message(
                CAPABILITIES, firmware_version(), 0, 0, 0, [0] * 8, [0] * 8,
                [0] * 8, 0, 0, self.uid)]
        if mid == streams.HEARTBEAT:
            return [self.heartbeat()]
        if mid in streams.STREAMABLE:
            return streams.build(mid, self._snapshot(), self.time_boot_ms())
        return []

    def _greet(self, link: UdpLink, addr: Addr) -> None:
        """A new ground station: a HEARTBEAT first, then what it must know of the parameter
        store (entries skipped at load, a save that failed), as PX4 reports a failed import."""
        link.send(self.heartbeat(), addr)
        texts = [(t, Severity.WARNING) for t in self.params.load_problems]
        if self.params.save_error:  # (worded apart from the error a failing set answers with)
            texts.append((self.params.save_error.replace(
                "parameter store: ", "parameter store: unsaved changes, the last save failed: ",
                1), Severity.ERROR))
        for text, severity in texts:
            for m in self.gcs.statustext_messages(text, severity):
                link.send(m, addr)

    # -- parameters and the log -----------------------------------------------------------
    def _params_changed(self, values: dict[str, float]) -> None:
        self.core.set_params(values)

    def _table_problem(self, values: dict[str, float], changed: str | None) -> str | None:
        """The parameter server's whole-table check: the path's Assumption 1, and, in flight,
        that the change does not drop the vehicle."""
        problem = table_problem(values, changed)
        if problem is None and (changed is None or allocation_input(changed)):
            problem = allocation_problem(values)
        core = getattr(self, "core", None)  # None while the store loads at boot
        if problem is None and core is not None:
            problem = core.in_flight_problem(values, changed)
        return problem

    def _store_error(self, reason: str | None) -> None:
        if reason is None:
            self.statustext("parameter store: saved again", Severity.NOTICE)
        else:
            self.statustext(f"{reason}; the change holds until a reboot, the next change "
                            "retries the save", Severity.ERROR)

    def _param_locked(self, name: str) -> str | None:
        return self.core.param_locked(name)

    def _log_row(self, row: tuple[float, ...]) -> None:
        self.last_row = row
        self.last_row_usec = self.core.last_usec or 0
        self.logger.write(row)

    # -- telemetry ------------------------------------------------------------------------
    def time_boot_ms(self) -> int:
        return int(self.fw_time * 1000) & 0xFFFFFFFF

    def dropped_total(self) -> int:
        return self.plant.stats.rx_dropped + self.gcs.dropped()

    def _snapshot(self) -> streams.Snapshot:
        core = self.core
        fc = self.plant.clock.c
        rx = self.plant.stats.rx_datagrams + self.gcs.received()
        dropped = self.dropped_total()
        return streams.Snapshot(
            status=core.status(), meas=core.meas, ev=core.ev if core.running else None,
            st=core.st, thrust_max=core.cfg.limits.thrust_max,
            plant_alive=self.plant_alive() and time.monotonic() >= self.loop.stalled_until,
            load_permille=self.loop.load_permille, dropped=dropped,
            drop_rate_permyriad=int(10000 * dropped / rx) if rx else 0, missed=fc.missed,
            duplicates=fc.duplicates, resets=fc.resets, overruns=self.loop.overruns,
            sat_count=sum(core.saturations().values()), lockstep=self.lockstep,
            jitter_us=self.loop.jitter_window_max, row=self.last_row,
            row_usec=self.last_row_usec, store_ok=self.params.save_error is None,
            battery=core.battery.state, home=core.home,
            origin=(core.values["HOME_LAT_E7"] * 1e-7, core.values["HOME_LON_E7"] * 1e-7,
                    core.values["HOME_ALT"]),
            ground_z=core.values["LND_ALT"], armable=core.arming_problem() is None
            and self.plant_alive(), time_usec=int(self.fw_time * 1e6))

    def stream(self) -> None:
        """Send every telemetry stream that is due on the firmware clock."""
        wall = time.monotonic()
        snap = None
        for g in self.gcs.links:
            due = g.sched.due(self.fw_time, wall)
            if not due:
                continue
            if snap is None:
                snap = self._snapshot()
            for mid in due:
                for m in streams.build(mid, snap, self.time_boot_ms()):
                    g.stream(m, wall)
        if snap is not None and not self.lockstep:
            self.loop.jitter_window_max = 0.0  # reported: a new window starts

    def housekeeping(self, now: float) -> None:
        """1 Hz of wall time: HEARTBEAT to the plant and every ground station, peers, load."""
        hb = self.heartbeat()
        self.plant.heartbeat(hb)
        self.gcs.forget_silent_peers(now)
        self.gcs.broadcast(hb)
        if self.missions.server.count:
            self.gcs.broadcast(self.missions.server.mission_current())
        self.loop.take_load(now)

    # -- the plant ------------------------------------------------------------------------
    def _plant_step(self, time_usec: int, meas) -> ActuatorOutputs:
        """Lockstep: one control step for a new frame; the answer the plant link sends."""
        core = self.core
        wrench = core.step(time_usec, meas)
        d = time_usec / 1e6 - self.fw_time
        if 0.0 < d <= 1.0:  # simulated time passed (a bigger jump is a new plant's clock)
            self.gcs_silence_fw += d
        self.fw_time = time_usec / 1e6
        return core.outputs(time_usec, wrench, True, self.motor_output())

    def motor_output(self) -> bool:
        """Whether the plant gets motor commands: always on the PX4 simulator link, on the
        native link when CA_OUT_MODE = 1 (fcu.modules.control_allocator)."""
        return self.plant.motors or motor_output(self.core.values)

    def _plant_hold(self, time_usec: int) -> ActuatorOutputs:
        """A frame that cannot be stepped (no usable state): the last outputs held."""
        core = self.core
        return core.outputs(time_usec, core.reply, True, self.motor_output())

    def _plant_reset(self) -> None:
        self.core.plant_reset()

    def _after_step(self) -> None:
        """What follows a control step: mission progress, the log of a maneuver that ended,
        the ground-station failsafe, telemetry."""
        self.missions.report_progress()
        if self.logger.log is not None and not self.core.running:
            self.maneuver_ended()
        self._check_gcs()
        self.stream()

    def _realtime_step(self, fw_usec: int) -> None:
        core = self.core
        if core.commander.failsafe:
            wrench = core.failsafe_hold()
        elif self.plant.newest is not None:
            wrench = core.step(fw_usec, self.plant.newest[1])
        else:
            self._check_gcs()
            self.stream()
            return
        self.plant.send(core.outputs(fw_usec, wrench, False, self.motor_output()))
        self._after_step()

    def _stalled(self, late: float, now: float) -> None:
        """The real-time loop itself stopped for longer than a plant timeout (the process was
        stopped, or starved): the plant flew on the last output meanwhile."""
        self.loop.stalls += 1
        self.loop.stalled_until = now + STALL_REPORT_S
        self.statustext(f"firmware stalled: its loop ran {late:.2f} s late, the plant flew on "
                        "the last output meanwhile", Severity.CRITICAL)

    def _plant_lost(self) -> None:
        self.core.failsafe_hold()
        self.statustext("plant link lost: failsafe (controller frozen, hover thrust, no "
                        "torque)", Severity.CRITICAL)
        self.gcs.broadcast(self.heartbeat())

    def _plant_back(self) -> None:
        self.core.failsafe_clear()
        self.statustext("plant link back: continuing", Severity.NOTICE)

    # -- the ground-station failsafe ------------------------------------------------------
    def _gcs_heard(self, now: float) -> None:
        self.gcs_heard_ever = True
        self.gcs_heard_wall = now
        self.gcs_silence_fw = 0.0
        self.core.gcs_back()

    def gcs_silence(self, now: float) -> float:
        """Seconds without a ground-station message: firmware clock (simulated) in lockstep,
        wall in real time."""
        return self.gcs_silence_fw if self.lockstep else now - self.gcs_heard_wall

    def _check_gcs(self) -> None:
        if (self.gcs_timeout <= 0.0 or self.core.commander.gcs_lost or not self.gcs_heard_ever
                or self.gcs_silence(time.monotonic()) <= self.gcs_timeout):
            return
        self.core.gcs_lost(self.gcs_loss_action)

    # -- receive --------------------------------------------------------------------------
    def handle_gcs(self, msg: M.MAVLink_message, g: GcsLink, addr: Addr, now: float) -> None:
        mtype = msg.get_type()
        try:
            if mtype in ("COMMAND_LONG", "COMMAND_INT"):
                self.commands.handle(msg, g, addr)
            elif mtype.startswith("PARAM_"):
                self.params.handle(msg, addr, now)
            elif mtype.startswith("MISSION_"):
                self.missions.server.handle(msg, addr, now)
            elif mtype == "SET_POSITION_TARGET_LOCAL_NED":
                self._setpoint(msg)
        except Exception as e:  # noqa: BLE001 - the firmware never dies of a message
            g.link.stats.drop(f"handler-{type(e).__name__}")
            self.handler_errors += 1
            if self.handler_errors <= 3:
                self.statustext(f"{mtype} dropped: {type(e).__name__}: {e}")

    def _setpoint(self, msg: M.MAVLink_message) -> None:
        """An offboard setpoint for this vehicle: to the core (a refusal said once a second)."""
        if msg.target_system not in (0, self.sysid):
            return
        core = self.core
        here = core.meas.r if core.meas is not None else (0.0, 0.0, 0.0)
        sp = offboard.decode(msg, here, core.values["LND_ALT"])
        if isinstance(sp, str):
            now = time.monotonic()
            if now - self._setpoint_refused >= 1.0:
                self._setpoint_refused = now
                self.statustext(sp)
            return
        core.offboard_setpoint(*sp)

    def _poll(self, timeout: float, deadline: float | None = None) -> None:
        """Wait up to ``timeout`` [s] for datagrams and handle them: the plant's first, then
        the ground stations' (decoded until ``deadline`` [s monotonic], the next real-time
        tick; shed after it)."""
        fd = self.plant.fileno()
        if fd != self._socks[0]:  # a TCP plant link connected, or lost its connection
            self._socks = [fd, *self._gcs_socks]
        try:
            ready, _, _ = select.select(self._socks if fd >= 0 else self._gcs_socks, [], [],
                                        max(0.0, timeout))
        except InterruptedError:
            return
        if not ready:
            return
        t0 = time.monotonic()
        if fd >= 0 and fd in ready and self.plant.receive(t0):
            if self.lockstep:
                self._after_step()
            elif self.core.commander.failsafe:
                self._plant_back()
        for msg, g, addr in self.gcs.receive(ready, t0, deadline):
            self.handle_gcs(msg, g, addr, t0)
        self.loop.busy += time.monotonic() - t0

    # -- loops ----------------------------------------------------------------------------
    def run(self) -> None:
        if self.lockstep:
            self._run_lockstep()
        else:
            self._run_realtime()

    def _services(self, now: float, next_hk: float) -> float:
        """Wall-clock work of both loops: 1 Hz housekeeping, parameter and mission protocol
        timers. Returns the next housekeeping time."""
        self.plant.service(now)
        for text in self.plant.notices:
            self.statustext(text, Severity.INFO)
        self.plant.notices.clear()
        if now >= next_hk:
            self.housekeeping(now)
            next_hk = now + 1.0
        self.params.tick(now)
        self.missions.server.tick(now)
        return next_hk

    def _wait_slice(self, until: float) -> float:
        """How long one select may sleep: short while a parameter list streams."""
        return 0.002 if self.params.streaming() else min(0.05, until)

    def _run_lockstep(self) -> None:
        next_hk = time.monotonic()
        while not self.stop_requested:
            now = time.monotonic()
            next_hk = self._services(now, next_hk)
            self._poll(self._wait_slice(next_hk - now))

    def _run_realtime(self) -> None:
        period = 1.0 / self.rate
        start = time.monotonic()
        next_tick = start + period
        next_hk = start
        prev_tick: float | None = None
        while not self.stop_requested:
            now = time.monotonic()
            next_hk = self._services(now, next_hk)
            if now < next_tick:
                # sleep in select() until shortly before the tick, then poll without sleeping:
                # waking a sleeping process costs tens of microseconds of jitter here
                wait = next_tick - now - self.spin
                self._poll(self._wait_slice(wait) if wait > 0.0 else 0.0,
                           next_tick - TICK_MARGIN_S)
                continue
            if prev_tick is not None:
                self.loop.period((now - prev_tick - period) * 1e6)
            prev_tick = now
            late = now - next_tick
            if late > period:
                self.loop.overruns += int(late // period)
                next_tick = now + period
                if late > self.plant_timeout:
                    self._stalled(late, now)
            else:
                next_tick += period
            self.fw_time = now - start
            core = self.core
            if (not core.commander.failsafe and core.running
                    and now - self.plant.seen > self.plant_timeout):
                self._plant_lost()
            self._realtime_step(int(self.fw_time * 1e6))
            self._poll(0.0)

    # -- exit -----------------------------------------------------------------------------
    def summary(self) -> str:
        core = self.core
        fc = self.plant.clock.c
        cc = core.controller.c
        sat = ", ".join(f"{k} {v}" for k, v in core.saturations().items() if v) or "none"
        parts = [f"fcu: {self.mode} exit: frames {fc.frames}, steps {cc.steps}, duplicates "
                 f"{fc.duplicates}, resets {fc.resets}, missed {fc.missed}, late {fc.late}, "
                 f"dropped {self.dropped_total()}, non-finite {cc.nonfinite}, failsafes "
                 f"{core.failsafes}, saturated steps {cc.saturated}, saturations: {sat}"]
        if not self.lockstep:
            jitter = self.loop.percentiles()
            if jitter:
                parts.append(jitter)
            if self.loop.stalls:
                parts.append(f"stalls {self.loop.stalls}")
        if self.signing:
            parts.append(self.gcs.signing_summary())
        extra = self.plant.summary()
        if extra:
            parts.append(extra)
        return "; ".join(parts)

    def close(self) -> None:
        if self.core.running:
            self.core.stop()
        self.maneuver_ended()
        self.plant.close()
        self.gcs.close()


def build_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog="fcu", description="maneuver-sitl firmware")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--rate", type=rate_hz(), default=500.0, help="control rate [Hz]")
    ap.add_argument("--plant", type=hostport, default=("127.0.0.1", 4560),
                    help="the plant's HOST:PORT: the sim-bridge (UDP), or with --plant-api px4 "
                         "the simulator's TCP port")
    ap.add_argument("--plant-api", choices=("native", "px4"), default="native",
                    help="native: this project's plant link (ODOMETRY in, HIL_ACTUATOR_CONTROLS "
                         "out, UDP); px4: PX4's simulator API (HIL_SENSOR and "
                         "HIL_STATE_QUATERNION in, motor commands out, TCP; lockstep)")
    ap.add_argument("--sysid", type=sysid(), default=1,
                    help="MAVLink system id; instance i = sysid - 1 numbers the ports as PX4 "
                         "SITL does (default 1)")
    ap.add_argument("--bind", default="127.0.0.1", help="address the local ports bind to")
    ap.add_argument("--remote-host", default="127.0.0.1", metavar="HOST",
                    help="where the remote ports are (default 127.0.0.1)")
    ap.add_argument("--gcs-port", type=udp_port("--gcs-port"), default=None, metavar="PORT",
                    help="remote port of the ground-station link, where a ground station "
                         "listens (default 14550, QGroundControl's; 0: none)")
    ap.add_argument("--api-port", type=udp_port("--api-port"), default=None, metavar="PORT",
                    help="remote port of the API/offboard link (default 14540 + instance, "
                         "MAVSDK's; 0: none)")
    ap.add_argument("--gcs-local-port", type=udp_port("--gcs-local-port"), default=None,
                    metavar="PORT", help="local port of the ground-station link, which "
                    "answers whoever talks to it (default 18570 + instance)")
    ap.add_argument("--api-local-port", type=udp_port("--api-local-port"), default=None,
                    metavar="PORT",
                    help="local port of the API/offboard link (default 14580 + instance)")
    ap.add_argument("--params", type=Path, default=None,
                    help="parameter file (persisted; default parameters_sys<ID>.params)")
    ap.add_argument("--log-dir", type=Path, default=None, help="onboard log directory")
    add_failsafe_options(ap)
    ap.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                    help="MAVLink 2 signing key file (64 hexadecimal characters): sign what the "
                    "ground-station links send, refuse unsigned parameter writes, commands and "
                    "mission uploads")
    ap.add_argument("--uid", type=int_range("--uid", 1, 2**64 - 1), default=None, metavar="N",
                    help="this boot's uid in AUTOPILOT_VERSION (default: random; a launcher "
                         "passes one to know the vehicle it started)")
    add_scheduling_options(ap)
    ap.add_argument("--spin-us", type=bounded("--spin-us", 0.0, 10000.0, unit="us"),
                    default=DEFAULT_SPIN_US, metavar="US",
                    help="real time: poll awake for the last US microseconds before each tick "
                         f"instead of sleeping (default {DEFAULT_SPIN_US:g}; 0 = always sleep)")
    return ap


def _endpoints(args: argparse.Namespace) -> tuple[Endpoint, Endpoint]:
    """The ground-station and API links: PX4 SITL's ports for the instance, as overridden."""
    gcs, api = px4_endpoints(args.sysid - 1, args.bind, args.remote_host)

    def port(default: Endpoint, local: int | None, remote: int | None) -> Endpoint:
        r = default.remote[1] if remote is None else remote
        return Endpoint(default.name, (args.bind, default.local[1] if local is None else local),
                        (args.remote_host, r) if r else None)  # remote 0: send nowhere unasked

    return (port(gcs, args.gcs_local_port, args.gcs_port),
            port(api, args.api_local_port, args.api_port))


def _signing_key(path: Path | None) -> bytes | None:
    """The key of ``--signing-key FILE`` (ValueError naming the file); a warning on stderr if
    others can read it."""
    if path is None:
        return None
    from fcu.mavlink.signing import key_file_warning, load_key

    key = load_key(path)
    warning = key_file_warning(path)
    if warning:
        print(f"fcu: warning: {warning}", file=sys.stderr)
    return key


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        key = _signing_key(args.signing_key)
    except ValueError as e:  # names the file, never its content
        print(f"fcu: error: {e}", file=sys.stderr)
        return 2
    params_file = args.params or Path(f"parameters_sys{args.sysid}.params")
    endpoints = _endpoints(args)
    try:
        fw = Firmware(args.mode, args.rate, args.plant, args.bind, endpoints, args.sysid,
                      params_file, args.log_dir, plant_timeout=args.plant_timeout,
                      gcs_timeout=args.gcs_timeout, gcs_loss_action=args.gcs_loss_action,
                      signing_key=key, uid=args.uid, plant_api=args.plant_api)
    except OSError as e:  # names the link and its port
        print(f"fcu: error: {e.strerror or e}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"fcu: error: argument --plant-api: {e}", file=sys.stderr)
        return 2

    fw.spin = args.spin_us / 1e6
    for w in apply_scheduling(args.cpu, args.rt_priority, not fw.lockstep):
        print(f"fcu: warning: {w}", file=sys.stderr)

    def on_signal(signum, frame):
        fw.stop_requested = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    print(f"fcu: sysid {args.sysid}, {args.mode} at {args.rate:g} Hz, {fw.plant.describe()}, "
          f"{endpoints[0].describe()}, {endpoints[1].describe()}, uid {fw.uid:#x}"
          + (", signing required" if key is not None else "")
          + (f", on CPU {args.cpu}" if args.cpu is not None else "")
          + (f", SCHED_FIFO {args.rt_priority}" if args.rt_priority and not fw.lockstep
             else ""), file=sys.stderr,
          flush=True)
    try:
        fw.run()
    finally:
        fw.close()
        print(fw.summary(), file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
