"""``fcu``: the firmware process. Sockets, clocks, scheduling; the math lives in fcu.control and
the step in fcu.modules.core.

    fcu [--mode lockstep|realtime] [--rate HZ] [--plant HOST:PORT] [--bind ADDR]
        [--gcs-port 14550] [--api-port 14540] [--sysid 1] [--params FILE] [--log-dir DIR]
        [--plant-timeout S] [--gcs-timeout S] [--gcs-loss-action continue|hold|land]
        [--signing-key FILE]

Links (all UDP, MAVLink 2, common dialect):
  plant   sends HEARTBEAT (1 Hz wall) to the bridge at --plant; receives ODOMETRY, answers each
          with one HIL_ACTUATOR_CONTROLS (lockstep) or sends one per tick (real-time).
  gcs/api bound to --gcs-port and --api-port, each answering whoever talks to it: HEARTBEAT
          1 Hz, telemetry streams (fcu.modules.gcs.streams), the parameter protocol
          (fcu.modules.gcs.param_server),
          COMMAND_LONG (arm/disarm, mission start, set message interval, request message).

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
MAV_CMD_NAV_LAND: hold the path point and descend at LND_SPEED to LND_ALT, disarm on
touchdown; fcu.modules.core.FirmwareCore.land).

Each maneuver is logged onboard (fcu.modules.logger) into --log-dir. On SIGTERM/SIGINT the firmware
closes the log, prints one summary line on stderr and exits 0.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import signal
import sys
import time
from array import array
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from fcu.mavlink import plant_messages as wire
from fcu.mavlink.link import Addr, UdpLink
from fcu.modules.core import LATE_WINDOW_US, FirmwareCore
from fcu.modules.gcs import streams
from fcu.modules.gcs.mission_server import MissionServer
from fcu.modules.gcs.param_server import ParamServer, statustext_messages
from fcu.modules.logger import LogWriter
from fcu.modules.navigator.mission import build_plan
from fcu.platform.argtypes import bounded, hostport
from fcu.platform.scheduling import add_scheduling_options, apply_scheduling

M = mavlink
PEER_TIMEOUT_S = 10.0  # a ground station that says nothing for this long stops getting telemetry
PLANT_TIMEOUT_S = 0.5  # default --plant-timeout: no state for this long [s wall] = link lost
GCS_LOSS_ACTIONS = ("continue", "hold", "land")
GCS_BATCH = 64  # datagrams read from one ground-station link per poll (a flood is shed)
DEFAULT_SPIN_US = 200.0  # default --spin-us: real time, polling awake before each tick [us]
TICK_MARGIN_S = 50e-6  # real time: ground-station decoding stops this long before a tick [s]


def _param_int(x: float) -> int:
    """A COMMAND_LONG float parameter that carries an integer; -1 for NaN, inf or a fraction
    (no command takes -1 where an id or an option is meant, so it is refused downstream)."""
    if not math.isfinite(x) or x != int(x):
        return -1
    return int(x)


class Firmware:
    """The firmware process: links, clocks, parameters, commands, telemetry, onboard log."""

    def __init__(self, mode: str = "lockstep", rate: float = 500.0,
                 plant: Addr = ("127.0.0.1", 4560), bind: str = "127.0.0.1",
                 gcs_ports: tuple[int, ...] = (14550, 14540), sysid: int = 1,
                 params_file: Path | None = None, log_dir: Path | None = None,
                 plant_timeout: float = PLANT_TIMEOUT_S, gcs_timeout: float = 0.0,
                 gcs_loss_action: str = "hold", signing_key: bytes | None = None) -> None:
        self.mode = mode
        self.lockstep = mode == "lockstep"
        self.rate = rate
        self.sysid = sysid
        self.t_boot = time.monotonic()
        self.plant = UdpLink(bind=(bind, 0), remote=plant, sysid=sysid, compid=1)
        self.signing = signing_key is not None
        self.gcs = [UdpLink(bind=(bind, p), sysid=sysid, compid=1, signing_key=signing_key)
                    for p in gcs_ports]
        self.sched = {id(link): streams.StreamSchedule() for link in self.gcs}
        self._addr_link: dict[Addr, UdpLink] = {}
        self.params = ParamServer(params_file, sysid, 1, send=self._send_to,
                                  on_change=self._params_changed)
        self.params.locked = self._param_locked
        self.log_dir = Path(log_dir) if log_dir else None
        self.log: LogWriter | None = None
        self.log_count = 0
        self.last_row: tuple[float, ...] | None = None
        self.last_row_usec = 0
        self.core = FirmwareCore(self.params.values, rate, log_row=self._log_row,
                                 notify=self.statustext)
        self._plan = None  # the plan validated for the upload being committed
        self.missions = MissionServer(sysid, 1, send=self._send_to,
                                      validate=self._validate_mission,
                                      on_commit=self._mission_committed,
                                      broadcast=self._broadcast)
        self.plant_seen = -math.inf  # wall time of the last state
        self.fw_time = 0.0  # firmware clock [s]
        self.stop_requested = False
        self.handler_errors = 0  # messages whose handling raised (counted, dropped)
        self._text_id = 0
        self.overruns = 0
        self.jitter_us = array("f")
        self.jitter_window_max = 0.0  # largest |period error| [us] since the last report
        self._busy = 0.0
        self._busy_since = time.monotonic()
        self._load = 0
        # link failsafes
        self.plant_timeout = plant_timeout
        self.plant_failsafe = False  # real time: no state for plant_timeout while running
        self.gcs_timeout = gcs_timeout  # 0 = off
        self.gcs_loss_action = gcs_loss_action
        self.gcs_heard = False  # a ground station has talked to us since start-up
        self.gcs_heard_wall = -math.inf  # wall time of the last ground-station message
        self.gcs_silence_fw = 0.0  # lockstep: firmware-clock seconds since that message
        self.gcs_lost = False
        self.gcs_held = False  # the hold of the current loss paused the maneuver
        self._newest_usec = -1
        self._socks = [self.plant.sock] + [g.sock for g in self.gcs]
        self._answer = b""  # lockstep: the actuator datagram of the last frame answered
        self._answered_usec = -1  # ... and that frame's time_usec
        self.spin = DEFAULT_SPIN_US / 1e6  # real time: [s] before a tick spent polling, awake
        for w in self.params.warnings:
            print(f"fcu: {w}", file=sys.stderr)

    # -- helpers --------------------------------------------------------------------------
    def plant_alive(self) -> bool:
        return time.monotonic() - self.plant_seen < self.plant_timeout

    def heartbeat(self) -> M.MAVLink_heartbeat_message:
        """HEARTBEAT for the ground stations: MAV_STATE_CRITICAL while in the plant failsafe."""
        hb = streams.heartbeat(self.core.armed, self.core.running)
        if self.plant_failsafe:
            hb.system_status = M.MAV_STATE_CRITICAL
        return hb

    def dropped_total(self) -> int:
        return self.plant.stats.rx_dropped + sum(g.stats.rx_dropped for g in self.gcs)

    def drop_rate_permyriad(self) -> int:
        rx = self.plant.stats.rx_datagrams + sum(g.stats.rx_datagrams for g in self.gcs)
        return int(10000 * self.dropped_total() / rx) if rx else 0

    def load_permille(self) -> int:
        return self._load

    def time_boot_ms(self) -> int:
        return int(self.fw_time * 1000) & 0xFFFFFFFF

    def _send_to(self, msg: M.MAVLink_message, addr: Addr) -> None:
        link = self._addr_link.get(addr)
        if link is not None:
            link.send(msg, addr)

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_WARNING) -> None:
        """Send a STATUSTEXT to every ground station (and echo it on stderr)."""
        print(f"fcu: {text}", file=sys.stderr)
        self._text_id = self._text_id % 65535 + 1
        for msg in statustext_messages(severity, text, self._text_id):
            for link in self.gcs:
                link.send_to_peers(msg)

    def _broadcast(self, msg: M.MAVLink_message) -> None:
        for link in self.gcs:
            link.send_to_peers(msg)

    def _params_changed(self, values: dict[str, float]) -> None:
        self.core.set_params(values)

    # -- missions -------------------------------------------------------------------------
    def _validate_mission(self, items) -> str | tuple[int, str] | None:
        if self.core.running:  # the flying plan's items and progress must stay what they are
            return (M.MAV_MISSION_DENIED, "mission upload refused while the maneuver runs: "
                    "disarm first (the flying path is kept)")
        if not items:
            self._plan = None
            return None
        plan = build_plan(items, self.core.values)
        if isinstance(plan, str):
            return plan
        self._plan = plan
        return None

    def _mission_committed(self, items) -> None:
        self.core.set_mission(self._plan if items else None)
        if items:
            p = self._plan.path
            self.statustext(f"mission: {len(p.knots)} waypoints, {p.length:.1f} m of path; "
                            "flown from the next start", M.MAV_SEVERITY_INFO)
        else:
            self.statustext("mission cleared: the PTH_ path is flown", M.MAV_SEVERITY_INFO)

    def _mission_progress(self) -> None:
        core = self.core
        plan = core.flying_mission
        # MISSION_* messages name items of the stored mission: only while it is the flying one
        # (a clear during the flight leaves the plan flying but the store empty)
        stored = tuple(self.missions.items) == plan.items
        for seq in core.reached:
            if stored:
                self.missions.reached(seq)
            self.statustext(f"reached waypoint {plan.waypoint_seqs.index(seq)} (item {seq})",
                            M.MAV_SEVERITY_INFO)
        core.reached.clear()
        if core.next_wp < len(plan.waypoint_seqs):
            if stored:
                self.missions.set_current(plan.waypoint_seqs[core.next_wp],
                                          M.MISSION_STATE_ACTIVE)
        else:
            if stored:
                self.missions.set_state(M.MISSION_STATE_COMPLETE)
            self.statustext("mission complete: holding at the last waypoint",
                            M.MAV_SEVERITY_INFO)

    def _param_locked(self, name: str) -> str | None:
        if self.core.running and name.startswith(("PTH_", "SPD_", "MIS_", "MAN_RHO0",
                                                  "MAN_KHAT0")):
            return f"{name} cannot change while the maneuver runs"
        return None

    # -- onboard log ----------------------------------------------------------------------
    def _log_row(self, row: tuple[float, ...]) -> None:
        self.last_row = row
        self.last_row_usec = self.core.last_usec or 0
        if self.log is not None:
            self.log.write(row)

    def _open_log(self) -> None:
        if self.log_dir is None:
            return
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.log_count += 1
        path = self.log_dir / f"maneuver_{os.getpid()}_{self.log_count:03d}.bin"
        meta = {"sysid": self.sysid, "mode": self.mode, "rate_hz": self.rate,
                "params": self.core.values}
        self.log = LogWriter(path, meta)

    def _close_log(self) -> None:
        if self.log is not None:
            path = self.log.close()
            self.statustext(f"log {path.name} {self.log.rows} rows", M.MAV_SEVERITY_INFO)
            self.log = None

    # -- commands -------------------------------------------------------------------------
    def _ack(self, link: UdpLink, addr: Addr, cmd: int, result: int, msg=None) -> None:
        link.send(M.MAVLink_command_ack_message(cmd, result, 0, 0, msg.get_srcSystem() if msg
                                                else 0, msg.get_srcComponent() if msg else 0),
                  addr)

    def handle_command(self, msg: M.MAVLink_command_long_message, link: UdpLink,
                       addr: Addr) -> None:
        if msg.target_system not in (0, self.sysid) or msg.target_component not in (0, 1):
            return
        cmd = msg.command
        ok, denied = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 not in (0.0, 1.0):
                self.statustext(f"arm/disarm refused: param1 must be 1 or 0, got {msg.param1:g}")
                return self._ack(link, addr, cmd, denied, msg)
            if msg.param1 == 1.0:
                reason = self.core.arm()
                if reason:
                    self.statustext(reason)
                    return self._ack(link, addr, cmd, denied, msg)
                self.statustext("armed", M.MAV_SEVERITY_INFO)
            else:
                was = self.core.running
                self.core.disarm()
                self._close_log()
                self.statustext("disarmed" + (": maneuver stopped" if was else ""),
                                M.MAV_SEVERITY_INFO)
            return self._ack(link, addr, cmd, ok, msg)
        if cmd == M.MAV_CMD_MISSION_START:
            if self.lockstep and not self.plant_alive():
                self.statustext("start refused: no state from the plant")
                return self._ack(link, addr, cmd, M.MAV_RESULT_TEMPORARILY_REJECTED, msg)
            reason = self.core.start()
            if reason:
                self.statustext(reason)
                return self._ack(link, addr, cmd, denied, msg)
            self._open_log()
            self.statustext("maneuver started", M.MAV_SEVERITY_INFO)
            return self._ack(link, addr, cmd, ok, msg)
        if cmd == M.MAV_CMD_DO_PAUSE_CONTINUE:
            if msg.param1 not in (0.0, 1.0):
                self.statustext(f"pause/continue refused: param1 must be 0 or 1, got "
                                f"{msg.param1:g}")
                return self._ack(link, addr, cmd, denied, msg)
            pause = msg.param1 == 0.0
            reason = self.core.pause() if pause else self.core.resume()
            if reason:
                self.statustext(reason)
                return self._ack(link, addr, cmd, denied, msg)
            self.statustext("paused: holding on the path" if pause else "continuing",
                            M.MAV_SEVERITY_INFO)
            return self._ack(link, addr, cmd, ok, msg)
        if cmd == M.MAV_CMD_NAV_LAND:
            reason = self.core.land()
            if reason:
                self.statustext(reason)
                return self._ack(link, addr, cmd, denied, msg)
            self.statustext(self._landing_text(), M.MAV_SEVERITY_INFO)
            return self._ack(link, addr, cmd, ok, msg)
        if cmd == M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if _param_int(msg.param1) != 1:
                self.statustext("only reboot (param1 = 1) is supported")
                return self._ack(link, addr, cmd, M.MAV_RESULT_UNSUPPORTED, msg)
            if self.core.armed:
                self.statustext("reboot refused: disarm first")
                return self._ack(link, addr, cmd, denied, msg)
            self._ack(link, addr, cmd, ok, msg)
            self.reboot()
            return None
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            iv = msg.param2 if math.isfinite(msg.param2) else None
            good = iv is not None and self.sched[id(link)].set_interval(
                _param_int(msg.param1), iv)
            return self._ack(link, addr, cmd, ok if good else denied, msg)
        if cmd == M.MAV_CMD_REQUEST_MESSAGE or cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            mid = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION if cmd != M.MAV_CMD_REQUEST_MESSAGE \
                else _param_int(msg.param1)
            out = self._one_shot(mid)
            self._ack(link, addr, cmd, ok if out else denied, msg)
            for m in out:
                link.send(m, addr)
            return None
        return self._ack(link, addr, cmd, M.MAV_RESULT_UNSUPPORTED, msg)

    def reboot(self) -> None:
        """Restart the firmware in place: re-read the persisted parameters, reset the core."""
        self.statustext("rebooting: parameters re-read from storage", M.MAV_SEVERITY_INFO)
        self._close_log()
        self.params = ParamServer(self.params.store_path, self.sysid, 1, send=self._send_to,
                                  on_change=self._params_changed)
        self.params.locked = self._param_locked
        plan = self.core.mission
        self.core = FirmwareCore(self.params.values, self.rate, log_row=self._log_row,
                                 notify=self.statustext)
        self.core.set_mission(plan)  # the mission store survives, as PX4's dataman does
        self.plant_failsafe = False
        for sched in self.sched.values():
            sched.reset_clock()

    def _one_shot(self, mid: int) -> list[M.MAVLink_message]:
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET)
            return [M.MAVLink_autopilot_version_message(caps, 0x01000000, 0, 0, 0, [0] * 8,
                                                        [0] * 8, [0] * 8, 0, 0, self.sysid)]
        if mid == streams.HEARTBEAT:
            return [self.heartbeat()]
        if mid in streams.STREAMABLE:
            return streams.build(mid, self, self.time_boot_ms())
        return []

    # -- receive --------------------------------------------------------------------------
    def handle_gcs(self, link: UdpLink, now: float, deadline: float | None = None) -> None:
        msgs = link.recv(now, GCS_BATCH, deadline)
        if msgs and (not link.signing or any(m.get_signed() for m, _ in msgs)):
            self._gcs_heard(now)  # with signing, only a signed message proves the link
        while link.new_peers:  # greet a new ground station with a HEARTBEAT before answering
            link.send(self.heartbeat(), link.new_peers.pop())
        while link.notices:  # the first refusal of each kind by signing on this link
            self.statustext(link.notices.pop(0))
        for msg, addr in msgs:
            self._addr_link[addr] = link
            mtype = msg.get_type()
            try:
                if mtype == "COMMAND_LONG":
                    self.handle_command(msg, link, addr)
                elif mtype.startswith("PARAM_"):
                    self.params.handle(msg, addr, now)
                elif mtype.startswith("MISSION_"):
                    self.missions.handle(msg, addr, now)
            except Exception as e:  # noqa: BLE001 - the firmware never dies of a message
                link.stats.drop(f"handler-{type(e).__name__}")
                self.handler_errors += 1
                if self.handler_errors <= 3:
                    self.statustext(f"{mtype} dropped: {type(e).__name__}: {e}")

    def handle_plant(self, now: float) -> None:
        plant = self.plant
        remote = plant.remote
        for data, addr in plant.recv_datagrams():
            if addr != remote:  # only the bridge at --plant drives the firmware's clock
                plant.stats.drop("stranger")
                continue
            lean = wire.decode_odometry(plant, data)  # the hot path: one plain ODOMETRY
            if lean is not None:
                plant.heard(addr, now)
                self._on_odometry(lean[0], lean[1], now)
                continue
            msgs = plant.decode_datagram(data)  # anything else: the full parser
            if msgs:
                plant.heard(addr, now, len(msgs))
            for msg in msgs:
                if msg.get_msgId() == wire.ODOMETRY_ID:
                    self._on_odometry(msg.time_usec, wire.measurement_from_odometry(msg), now)

    def _on_odometry(self, time_usec: int, meas, now: float) -> None:
        if meas is None:
            self.plant.stats.drop("bad-odometry")
            return
        if self.lockstep:
            self.plant_seen = now
            self.step(time_usec, meas)
            return
        # real time: keep the newest state; an older one is a late (reordered) datagram,
        # unless time went back a long way (a restarted plant)
        age = self._newest_usec - time_usec
        if 0 <= age <= LATE_WINDOW_US:
            if age == 0:
                self.core.c.duplicates += 1
            else:
                self.core.c.late += 1
            return
        self.plant_seen = now
        self._newest_usec = time_usec
        self._newest = (time_usec, meas)
        if self.plant_failsafe:
            self._plant_back()

    def step(self, time_usec: int, meas) -> None:
        """One control step at firmware time time_usec [us]; reply to the plant; stream."""
        core = self.core
        was_running = core.running
        u, tau = core.on_state(time_usec, meas)
        plant = self.plant
        if self.lockstep and time_usec == self._answered_usec:
            # a duplicate (a resend, or a duplicated datagram): the very answer it had, even if
            # the vehicle was armed or started since; answering it with the new flags would
            # make the plant integrate this frame with the old output (docs/faults.md)
            answer = self._answer
        else:
            answer = wire.encode_actuators(
                plant, time_usec if self.lockstep else self._fw_usec(), u, tau, core.armed,
                core.running, self.lockstep)
            self._answer, self._answered_usec = answer, time_usec
        plant.send_bytes(answer)
        if core.reached:
            self._mission_progress()
        if was_running and not core.running:
            self._close_log()
        if self.lockstep:
            d = time_usec / 1e6 - self.fw_time
            if 0.0 < d <= 1.0:  # simulated time passed (a bigger jump is a new plant's clock)
                self.gcs_silence_fw += d
            self.fw_time = time_usec / 1e6
        self._check_gcs()
        self.stream(self.fw_time)

    def _fw_usec(self) -> int:
        return int(self.fw_time * 1e6)

    def stream(self, now_fw: float) -> None:
        wall = time.monotonic()
        for link in self.gcs:
            if not link.peers:
                continue
            for mid in self.sched[id(link)].due(now_fw, wall):
                for m in streams.build(mid, self, self.time_boot_ms()):
                    link.send_to_peers(m)

    # -- wall-clock housekeeping -----------------------------------------------------------
    def housekeeping(self, now: float) -> None:
        hb = self.heartbeat()
        self.plant.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                                    hb.base_mode, hb.custom_mode,
                                                    hb.system_status, 3))
        for link in self.gcs:
            for addr, seen in list(link.peers.items()):
                if now - seen > PEER_TIMEOUT_S:
                    del link.peers[addr]
            link.send_to_peers(hb)
            if self.missions.count:
                link.send_to_peers(self.missions.mission_current())
        span = now - self._busy_since
        if span > 0:
            self._load = int(1000 * self._busy / span)
        self._busy, self._busy_since = 0.0, now

    # -- link failsafes --------------------------------------------------------------------
    def _plant_lost(self) -> None:
        self.plant_failsafe = True
        self.core.failsafe_hold()
        self.statustext("plant link lost: failsafe (controller frozen, hover thrust, no "
                        "torque)", M.MAV_SEVERITY_CRITICAL)
        hb = self.heartbeat()
        for link in self.gcs:
            link.send_to_peers(hb)

    def _plant_back(self) -> None:
        self.plant_failsafe = False
        self.core.failsafe_clear()
        self.statustext("plant link back: continuing", M.MAV_SEVERITY_NOTICE)

    def _failsafe_tick(self) -> None:
        """Real time, plant link lost: send the failsafe output instead of a control step."""
        u, tau = self.core.failsafe_hold()
        self.plant.send_bytes(wire.encode_actuators(self.plant, self._fw_usec(), u, tau,
                                                    self.core.armed, self.core.running, False))
        self._check_gcs()
        self.stream(self.fw_time)

    def _gcs_heard(self, now: float) -> None:
        self.gcs_heard = True
        self.gcs_heard_wall = now
        self.gcs_silence_fw = 0.0
        if self.gcs_lost:
            self.gcs_lost = False
            held, self.gcs_held = self.gcs_held, False
            self.statustext("ground station link back" + (
                ": still landing" if self.core.descent is not None else
                ": still holding, MAV_CMD_DO_PAUSE_CONTINUE continues" if held and
                self.core.paused else ""), M.MAV_SEVERITY_NOTICE)

    def gcs_silence(self, now: float) -> float:
        """Seconds without a ground-station message: firmware clock (simulated) in lockstep,
        wall in real time."""
        return self.gcs_silence_fw if self.lockstep else now - self.gcs_heard_wall

    def _check_gcs(self) -> None:
        if (self.gcs_timeout <= 0.0 or self.gcs_lost or not self.gcs_heard
                or self.gcs_silence(time.monotonic()) <= self.gcs_timeout):
            return
        self.gcs_lost = True
        core = self.core
        if not core.running:
            self.statustext("ground station link lost (no maneuver running)")
            return
        action = self.gcs_loss_action
        at = f"t = {core.t:.3f} s"
        if action == "continue":
            self.statustext(f"ground station link lost: continuing the maneuver ({at})")
            return
        if action == "land":
            if core.descent is None and core.land() is None:
                self.statustext(f"ground station link lost: {self._landing_text()} ({at})",
                                M.MAV_SEVERITY_CRITICAL)
            return
        if not core.paused:
            core.pause()
            self.gcs_held = True
        self.statustext(f"ground station link lost: holding on the path ({at})",
                        M.MAV_SEVERITY_CRITICAL)

    def _landing_text(self) -> str:
        v = self.core.values
        return (f"landing: descending at {v['LND_SPEED']:g} m/s to LND_ALT = "
                f"{v['LND_ALT']:g} m")

    # -- loops ----------------------------------------------------------------------------
    def run(self) -> None:
        if self.lockstep:
            self._run_lockstep()
        else:
            self._run_realtime()

    def _poll(self, timeout: float, now: float, deadline: float | None = None) -> None:
        """Wait up to ``timeout`` [s] for datagrams and handle them: the plant's first, then
        the ground stations' (decoded until ``deadline`` [s monotonic], the next real-time
        tick; shed after it)."""
        try:
            ready, _, _ = select.select(self._socks, [], [], max(0.0, timeout))
        except InterruptedError:
            return
        if not ready:
            return
        t0 = time.monotonic()
        if self.plant.sock in ready:
            self.handle_plant(t0)
        for g in self.gcs:
            if g.sock in ready:
                self.handle_gcs(g, t0, deadline)
        self._busy += time.monotonic() - t0

    def _services(self, now: float, next_hk: float) -> float:
        """Wall-clock work of both loops: 1 Hz housekeeping, parameter and mission protocol
        timers. Returns the next housekeeping time."""
        if now >= next_hk:
            self.housekeeping(now)
            next_hk = now + 1.0
        self.params.tick(now)
        self.missions.tick(now)
        return next_hk

    def _run_lockstep(self) -> None:
        next_hk = time.monotonic()
        while not self.stop_requested:
            now = time.monotonic()
            next_hk = self._services(now, next_hk)
            timeout = 0.002 if self.params_busy() else min(0.05, next_hk - now)
            self._poll(timeout, now)

    def params_busy(self) -> bool:
        return self.params.streaming()

    def _run_realtime(self) -> None:
        period = 1.0 / self.rate
        self._newest = None
        start = time.monotonic()
        next_tick = start + period
        next_hk = start
        prev_tick = None
        while not self.stop_requested:
            now = time.monotonic()
            next_hk = self._services(now, next_hk)
            if now < next_tick:
                # sleep in select() until shortly before the tick, then poll without sleeping:
                # waking a sleeping process costs tens of microseconds of jitter here
                wait = next_tick - now - self.spin
                self._poll(min(wait, 0.002 if self.params_busy() else 0.05) if wait > 0.0
                           else 0.0, now, next_tick - TICK_MARGIN_S)
                continue
            # the tick: period error and overruns, then one step with the newest state
            late = now - next_tick
            if prev_tick is not None:
                err_us = (now - prev_tick - period) * 1e6
                self.jitter_us.append(err_us)
                a = abs(err_us)
                if a > self.jitter_window_max:
                    self.jitter_window_max = a
            prev_tick = now
            if late > period:
                self.overruns += int(late // period)
                next_tick = now + period
            else:
                next_tick += period
            self.fw_time = now - start
            if self.plant_failsafe and not self.core.running:  # disarmed meanwhile
                self.plant_failsafe = False
                self.core.failsafe_clear()
            elif (not self.plant_failsafe and self.core.running
                  and now - self.plant_seen > self.plant_timeout):
                self._plant_lost()
            if self.plant_failsafe:
                self._failsafe_tick()
            elif self._newest is not None:
                self.step(self._fw_usec(), self._newest[1])
            else:
                self._check_gcs()
                self.stream(self.fw_time)
            self._poll(0.0, now)

    def summary(self) -> str:
        c = self.core.c
        sat = ", ".join(f"{k} {v}" for k, v in c.saturations.items() if v) or "none"
        parts = [f"fcu: {self.mode} exit: frames {c.frames}, steps {c.steps}, duplicates "
                 f"{c.duplicates}, resets {c.resets}, missed {c.missed}, late {c.late}, "
                 f"dropped {self.dropped_total()}, non-finite {c.nonfinite}, failsafes "
                 f"{c.failsafes}, saturations: {sat}"]
        if not self.lockstep:
            js = sorted(abs(x) for x in self.jitter_us)
            if js:
                p = lambda q: js[min(len(js) - 1, int(q * (len(js) - 1)))]  # noqa: E731
                parts.append(f"overruns {self.overruns}, period error p50 {p(0.5):.0f} us, "
                             f"p99 {p(0.99):.0f} us, max {js[-1]:.0f} us")
        if self.signing:
            st = [g.stats for g in self.gcs]
            parts.append(f"signing refused: unsigned {sum(x.rejected_unsigned for x in st)}, "
                         f"bad signature {sum(x.rejected_bad_signature for x in st)}, replay "
                         f"{sum(x.rejected_replay for x in st)}")
        return "; ".join(parts)

    def close(self) -> None:
        if self.core.running:
            self.core.stop()
        self._close_log()
        for link in [self.plant, *self.gcs]:
            link.close()


def add_failsafe_options(ap: argparse.ArgumentParser) -> None:
    """The link-failsafe options (``--plant-timeout --gcs-timeout --gcs-loss-action``), shared by
    ``fcu`` and ``gcs sitl`` so both parse the same values the same way."""
    ap.add_argument("--plant-timeout", type=bounded("--plant-timeout", 0.0, 3600.0, lo_open=True,
                                                    unit="s"),
                    default=PLANT_TIMEOUT_S, metavar="S",
                    help="no state for S wall seconds = plant link lost (health; failsafe in "
                         f"real time; default {PLANT_TIMEOUT_S:g})")
    ap.add_argument("--gcs-timeout", type=bounded("--gcs-timeout", 0.0, 3600.0,
                                                  unit="s"),
                    default=0.0, metavar="S",
                    help="no ground-station message for S seconds (simulated in lockstep) = "
                         "link lost (default 0 = off)")
    ap.add_argument("--gcs-loss-action", choices=GCS_LOSS_ACTIONS, default="hold",
                    help="what a lost ground-station link does to a running maneuver "
                         "(default hold)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="fcu", description="maneuver-sitl firmware")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--rate", type=float, default=500.0, help="control rate [Hz]")
    ap.add_argument("--plant", type=hostport, default=("127.0.0.1", 4560),
                    help="the sim-bridge's HOST:PORT")
    ap.add_argument("--bind", default="127.0.0.1", help="address every port binds to")
    ap.add_argument("--gcs-port", type=int, default=14550)
    ap.add_argument("--api-port", type=int, default=14540)
    ap.add_argument("--sysid", type=int, default=1)
    ap.add_argument("--params", type=Path, default=None,
                    help="parameter file (persisted; default parameters_sys<ID>.params)")
    ap.add_argument("--log-dir", type=Path, default=None, help="onboard log directory")
    add_failsafe_options(ap)
    ap.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                    help="MAVLink 2 signing key file (64 hexadecimal characters): sign what the "
                    "ground-station links send, refuse unsigned parameter writes, commands and "
                    "mission uploads")
    add_scheduling_options(ap)
    ap.add_argument("--spin-us", type=bounded("--spin-us", 0.0, 10000.0, unit="us"),
                    default=DEFAULT_SPIN_US, metavar="US",
                    help="real time: poll awake for the last US microseconds before each tick "
                         f"instead of sleeping (default {DEFAULT_SPIN_US:g}; 0 = always sleep)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    errors = []
    if not (math.isfinite(args.rate) and 1.0 <= args.rate <= 10000.0):
        errors.append(f"--rate must be within [1, 10000] Hz, got {args.rate:g}")
    if not 1 <= args.sysid <= 255:
        errors.append(f"--sysid must be within [1, 255], got {args.sysid}")
    for name in ("gcs_port", "api_port"):
        p = getattr(args, name)
        if not 0 <= p < 65536:
            errors.append(f"--{name.replace('_', '-')} must be a UDP port, got {p}")
    if errors:
        print(f"fcu: error: {errors[0]}", file=sys.stderr)
        return 2
    key = None
    if args.signing_key is not None:
        from fcu.mavlink.signing import key_file_warning, load_key

        try:
            key = load_key(args.signing_key)
        except ValueError as e:  # names the file, never its content
            print(f"fcu: error: {e}", file=sys.stderr)
            return 2
        warning = key_file_warning(args.signing_key)
        if warning:
            print(f"fcu: warning: {warning}", file=sys.stderr)
    params_file = args.params or Path(f"parameters_sys{args.sysid}.params")
    try:
        fw = Firmware(args.mode, args.rate, args.plant, args.bind, (args.gcs_port, args.api_port),
                      args.sysid, params_file, args.log_dir, plant_timeout=args.plant_timeout,
                      gcs_timeout=args.gcs_timeout, gcs_loss_action=args.gcs_loss_action,
                      signing_key=key)
    except OSError as e:
        print(f"fcu: error: cannot open a port: {e}", file=sys.stderr)
        return 2

    fw.spin = args.spin_us / 1e6
    for w in apply_scheduling(args.cpu, args.rt_priority, not fw.lockstep):
        print(f"fcu: warning: {w}", file=sys.stderr)

    def on_signal(signum, frame):
        fw.stop_requested = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    here = fw.plant.address
    print(f"fcu: sysid {args.sysid}, {args.mode} at {args.rate:g} Hz, plant "
          f"{args.plant[0]}:{args.plant[1]} (from {here[0]}:{here[1]}), gcs "
          f"{args.bind}:{args.gcs_port}, api {args.bind}:{args.api_port}"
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
