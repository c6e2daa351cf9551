"""The plant as its own OS process: owns simulated time, talks MAVLink 2 over UDP to the firmware.

Like PX4's SITL simulator (``simulator_mavlink``) and ArduPilot's JSON backend, the bridge holds
the rigid-body model (2.1, sim_bridge.plant) and the vehicle's true parameters (the firmware
never sees the mass), and exchanges one message pair per step with the firmware
(fcu.mavlink.plant_messages):

    plant -> firmware   ODOMETRY(time_usec, state)          every frame
    firmware -> plant   HIL_ACTUATOR_CONTROLS(time_usec, u, tau, mode, flags)

Simulated time is a frame counter: frame k carries ``time_usec = k * dt_us`` with
``dt_us = round(1e6 / rate)`` [us] and the physical step ``dt = dt_us / 1e6`` [s], so time is
exact integer microseconds and never drifts. Frame 0 is the scenario's initial state.

Modes
-----
lockstep (default)
    Send ODOMETRY for frame k, wait for the HIL_ACTUATOR_CONTROLS whose time_usec equals frame
    k's; replies with any other time_usec are stale (counted, ignored). No reply within the
    resend timeout [s wall] -> resend the same datagram (counted), forever. On the matching reply
    integrate by dt if the firmware reports armed (the ground plane holds a vehicle that cannot
    lift off), otherwise hold the state; with a test stand (``stand``, a scenario's
    ``[initial] stand = true``) the vehicle is also held until the firmware reports auto, so
    the maneuver starts from the initial state. Then k += 1 and send the next frame at once
    while the plant integrates; while it is held, frames are paced at real time (nothing moves,
    so there is no point in spinning both processes and every ground station's telemetry as
    fast as they can go). The run is fully determined by the reply sequence, however fast or
    slow the firmware.
realtime
    The plant free-runs on the wall clock (time.monotonic) at ``rate``: tick k is due at
    ``t0 + k dt``; each tick integrates dt with the newest command received (the same gating)
    and sends ODOMETRY. Deadlines are absolute (no drift); when behind the bridge
    catches up without sleeping and counts overruns (a lag of more than 0.25 s re-anchors the
    clock instead of flooding the firmware, counted as a resync).

Nothing is sent before the firmware's first HEARTBEAT (any sysid); its sender address becomes the
firmware. A HEARTBEAT from another address is a new firmware: the bridge switches to it and
resends the current frame there (the plant is not reset). Once the firmware is known the bridge
sends its own HEARTBEAT (MAV_TYPE_GENERIC, MAV_AUTOPILOT_INVALID) at 1 Hz wall. An actuator
message whose LOCKSTEP flag disagrees with the bridge's mode is counted as a mismatch and used.
Everything else arriving is ignored; garbage is dropped by UdpLink.

Fault injection (``--loss P --dup P --reorder P --delay MS --fault-seed N``, sim_bridge.faults):
counted in the exit line (lost_tx, lost_rx, ...). In lockstep the faults only cost time: a lost
frame or reply is resent, a duplicate is answered by the firmware without a step, a late one is
stale. See docs/faults.md.

Frames: the state is the plant's ENU/FLU fcu.contracts.VehicleState; the wire is NED/FRD
(fcu.mavlink.plant_messages converts).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import select
import signal
import sys
import time
from collections import deque
from dataclasses import dataclass
from typing import TextIO

from pymavlink.dialects.v20 import common as mavlink

from fcu.contracts import ZERO_WRENCH, ActuatorOutputs
from fcu.mavlink.link import Addr, UdpLink
from fcu.mavlink.plant_messages import (
    ACTUATORS_ID,
    LOCKSTEP,
    Reply,
    actuator_from_message,
    decode_actuators,
    encode_odometry,
)
from fcu.platform.argtypes import (
    OneLineParser,
    bounded,
    int_range,
    number,
    positive,
    rate_hz,
    sysid,
    udp_port,
)
from fcu.platform.scheduling import add_scheduling_options, apply_scheduling
from sim_bridge.faults import FaultInjector, FaultSpec, FaultStats, add_fault_options
from sim_bridge.model import PlantModel, VehicleSpec
from sim_bridge.plant import VEHICLE_BY_KEY, PlantParams, VehicleState
from sim_bridge.wind import WindSpec

LOCKSTEP_MODE = "lockstep"
REALTIME_MODE = "realtime"
MODES = (LOCKSTEP_MODE, REALTIME_MODE)

HEARTBEAT_PERIOD = 1.0  # [s wall] own HEARTBEAT to the firmware
SILENCE_NOTICE = 5.0  # [s wall] between "no reply" notices
MAX_WAIT_SLICE = 0.1  # [s wall] longest single select(), so a stop request is seen promptly
RESYNC_LAG = 0.25  # [s wall] real-time lag beyond which the clock is re-anchored

_ID_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT

#: what a bad or missing command means: no thrust, no torque, disarmed
IDLE = ActuatorOutputs(0, ZERO_WRENCH, False, False, False)


@dataclass
class BridgeStats:
    """Counters of one bridge run (all counts; times in seconds)."""

    frames: int = 0  # completed steps (lockstep: answered frames; realtime: ticks)
    sent: int = 0  # ODOMETRY datagrams sent, resends included
    resends: int = 0  # lockstep: same frame sent again after the resend timeout
    stale: int = 0  # actuator replies whose time_usec was not the awaited frame's
    bad: int = 0  # actuator messages actuator_from_message could not use (-> idle)
    mismatches: int = 0  # actuator messages whose LOCKSTEP flag disagreed with the mode
    overruns: int = 0  # realtime: ticks started more than one period late
    resyncs: int = 0  # realtime: clock re-anchored after a long stall
    ignored: int = 0  # valid messages of other types, or actuators from a non-firmware address
    switches: int = 0  # firmware address changes after the first
    wrong_outputs: int = 0  # armed frames whose outputs were not what the vehicle takes


class Bridge:
    """The plant endpoint of the plant link.

    ``params``: the true vehicle (m [kg], g [m/s^2], J [kg m^2]); ``initial``: the ENU/FLU state
    of frame 0; ``rate`` [Hz]: frame rate (dt_us = round(1e6 / rate)); ``mode``: "lockstep" or
    "realtime"; ``link``: a bound UdpLink (the bridge sends with explicit addresses only).
    ``substeps``: RK4 sub-steps per frame; ``resend_timeout`` [s wall]: lockstep resend period;
    ``quiet``: no notices on ``log``. ``faults``: link faults to inject (FaultSpec).
    ``stand``: hold the vehicle at its state until the firmware reports auto (a test stand).
    ``speed_factor``: lockstep at most this many times real time while the plant integrates
    (PX4's PX4_SIM_SPEED_FACTOR; inf: as fast as the firmware answers, the default).
    ``vehicle``: the true vehicle's model (sim_bridge.model.VehicleSpec: rigid or rotors, body
    drag; default the rigid body of ``params``); ``wind``: the wind (sim_bridge.wind).

    Drive it with :meth:`run` (until :meth:`stop`), or step by step in lockstep with
    :meth:`wait_for_firmware` and :meth:`step_lockstep`.
    """

    def __init__(self, params: PlantParams, initial: VehicleState, rate: float, mode: str,
                 link: UdpLink, *, substeps: int = 1, resend_timeout: float = 0.05,
                 quiet: bool = False, log: TextIO | None = None,
                 faults: FaultSpec | None = None, stand: bool = False,
                 speed_factor: float = math.inf, vehicle: VehicleSpec | None = None,
                 wind: WindSpec | None = None) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if not (math.isfinite(rate) and rate > 0.0):
            raise ValueError(f"rate must be positive and finite, got {rate!r}")
        dt_us = round(1e6 / rate)
        if dt_us < 1:
            raise ValueError(f"rate {rate!r} Hz gives a step below 1 us")
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps!r}")
        if not (math.isfinite(resend_timeout) and resend_timeout > 0.0):
            raise ValueError(f"resend_timeout must be positive, got {resend_timeout!r}")
        if len(initial) != 12 or not all(math.isfinite(x) for x in initial):
            raise ValueError("initial state must be 12 finite floats")
        self.params = params
        self.initial = VehicleState._make(float(x) for x in initial)
        self.stand = bool(stand)
        if not speed_factor > 0.0:
            raise ValueError(f"speed_factor must be positive, got {speed_factor!r}")
        self.speed_factor = float(speed_factor)
        self.mode = mode
        self.realtime = mode == REALTIME_MODE
        self.link = link
        self.substeps = int(substeps)
        self.resend_timeout = float(resend_timeout)
        self.quiet = quiet
        self.log = log
        self.dt_us: int = dt_us  # frame period [us]
        self.dt: float = dt_us / 1e6  # physical step [s]
        self.rate: float = 1e6 / dt_us  # effective frame rate [Hz]

        self.vehicle = vehicle if vehicle is not None else VehicleSpec(params=params)
        self.model = PlantModel(self.vehicle, self.initial, wind, self.dt)
        self.state: VehicleState = self.initial  # ENU/FLU state of frame k
        self.k: int = 0  # current frame; its time_usec = k * dt_us
        self.reset_counter: int = 0
        self.firmware: Addr | None = None
        self.stats = BridgeStats()
        self.command: ActuatorOutputs = IDLE  # realtime: the newest command
        self.faults = faults if faults is not None else FaultSpec()
        self.fault_stats = FaultStats()
        self._inject = FaultInjector(self.faults, self.fault_stats) if self.faults.active \
            else None
        self._delay = self.faults.delay
        self._txq: deque[tuple[float, bytes, Addr]] = deque()  # (due [s monotonic], data, to)

        self._stop = False
        self._rlist = [link.fileno()]
        self._frame: bytes | None = None  # the packed ODOMETRY of frame k, once sent
        self._frame_k = -1
        self._reply: ActuatorOutputs | None = None  # lockstep: the matching reply, once received
        self._sent_at = 0.0  # [s monotonic] last send of the current frame
        self._idle_next = 0.0  # [s monotonic] wall deadline of the next frame while idle
        self._heard_at = 0.0  # [s monotonic] last matching reply / usable command
        self._noticed_at = 0.0  # [s monotonic] last silence notice
        self._hb_due = 0.0  # [s monotonic] next own HEARTBEAT
        self._hb_msg = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE, 3)
        self.started = time.monotonic()

    # -- properties & control -------------------------------------------------------------
    @property
    def time_usec(self) -> int:
        """Simulated time of the current frame [us]."""
        return self.k * self.dt_us

    @property
    def sim_time(self) -> float:
        """Simulated time of the current frame [s]."""
        return self.k * self.dt

    def stop(self) -> None:
        """Ask :meth:`run` / the waits to return (safe from a signal handler)."""
        self._stop = True

    @property
    def stopped(self) -> bool:
        return self._stop

    def summary(self) -> str:
        """One line: frames, simulated seconds, counters, wall time."""
        s = self.stats
        wall = time.monotonic() - self.started
        extra = ""
        if self.realtime:
            extra = f" overruns={s.overruns} resyncs={s.resyncs}"
        f = self.fault_stats
        faults = ""
        if self.faults.active:
            faults = (f" lost_tx={f.lost_tx} lost_rx={f.lost_rx} dup_tx={f.dup_tx} "
                      f"dup_rx={f.dup_rx} reordered_tx={f.reordered_tx} "
                      f"reordered_rx={f.reordered_rx} delayed={f.delayed}")
        if self.vehicle.motors or s.wrong_outputs:
            extra += f" wrong_outputs={s.wrong_outputs}"
        return (f"sim-bridge: stopped ({self.mode}, {self.rate:g} Hz): frames={s.frames} "
                f"sim={self.sim_time:.6f} s resends={s.resends} stale={s.stale} bad={s.bad} "
                f"mismatches={s.mismatches}{extra} ignored={s.ignored} "
                f"dropped={self.link.stats.rx_dropped}{faults} wall={wall:.3f} s")

    def _notice(self, text: str) -> None:
        if not self.quiet and self.log is not None:
            print(f"sim-bridge: {text}", file=self.log, flush=True)

    # -- sending ---------------------------------------------------------------------------
    def _send_frame(self, now: float) -> None:
        """Pack and send ODOMETRY for the current frame (remembered for resends)."""
        self._frame = encode_odometry(self.link, self.k * self.dt_us, self.state,
                                      self.reset_counter)
        self._frame_k = self.k
        self._reply = None
        self._xmit(self._frame, now)
        self.stats.sent += 1
        self._sent_at = now

    def _resend_frame(self, now: float) -> None:
        if self._frame is not None:
            self._xmit(self._frame, now)
            self.stats.sent += 1
        self._sent_at = now

    def _xmit(self, data: bytes, now: float) -> None:
        """Send one state datagram to the firmware through the fault injector and delay queue."""
        if self._inject is None:
            self.link.send_bytes(data, self.firmware)
            return
        for d in self._inject.route("tx", data):
            if self._delay > 0.0:
                self._txq.append((now + self._delay, d, self.firmware))
                self.fault_stats.delayed += 1
            else:
                self.link.send_bytes(d, self.firmware)

    def _flush_txq(self, now: float) -> None:
        """Send the delayed datagrams that are due."""
        q = self._txq
        while q and q[0][0] <= now:
            _, data, to = q.popleft()
            self.link.send_bytes(data, to)

    def _txq_due(self) -> float:
        """[s monotonic] when the next delayed datagram is due (inf if none)."""
        return self._txq[0][0] if self._txq else math.inf

    def _heartbeat(self, now: float) -> None:
        if self.firmware is not None:
            self.link.send(self._hb_msg, self.firmware)
        self._hb_due = now + HEARTBEAT_PERIOD

    # -- receiving -------------------------------------------------------------------------
    def _pump(self, now: float) -> None:
        """Read and handle every waiting datagram (never blocks)."""
        link = self.link
        for data, addr in link.recv_datagrams():
            lean = decode_actuators(link, data)  # the hot path: one plain actuator reply
            if lean is not None:
                link.heard(addr, now)
                self._on_reply(lean, addr, now)
                continue
            msgs = link.decode_datagram(data)  # anything else: the full parser
            if msgs:
                link.heard(addr, now, len(msgs))
            for msg in msgs:
                mid = msg.get_msgId()  # (not .id: unknown-id messages report 0 there)
                if mid == ACTUATORS_ID:
                    self._on_reply((msg.time_usec, msg.flags, actuator_from_message(msg)),
                                   addr, now)
                elif mid == _ID_HEARTBEAT:
                    if addr != self.firmware:
                        self._new_firmware(addr, now)
                else:
                    self.stats.ignored += 1

    def _on_reply(self, reply: Reply, addr: Addr, now: float) -> None:
        """An actuator reply (time_usec, flags, command or None if unusable) from ``addr``."""
        if addr != self.firmware:
            self.stats.ignored += 1
        elif self._inject is None:
            self._on_actuators(reply, now)
        else:
            for r in self._inject.route("rx", reply):
                self._on_actuators(r, now)

    def _on_actuators(self, reply: Reply, now: float) -> None:
        time_usec, flags, cmd = reply
        if bool(flags & LOCKSTEP) == self.realtime:
            self.stats.mismatches += 1
        if self.realtime:
            if cmd is None:
                self.stats.bad += 1
                cmd = IDLE
            self.command = cmd
            self._heard_at = now
        elif self._reply is None and self._frame_k == self.k \
                and time_usec == self.k * self.dt_us:
            if cmd is None:
                self.stats.bad += 1
                cmd = IDLE
            self._reply = cmd
            self._heard_at = now
        else:
            self.stats.stale += 1

    def _new_firmware(self, addr: Addr, now: float) -> None:
        first = self.firmware is None
        self.firmware = addr
        self._heard_at = now
        self._noticed_at = now
        if first:
            self._notice(f"firmware at {addr[0]}:{addr[1]}")
        else:
            self.stats.switches += 1
            self._notice(f"new firmware at {addr[0]}:{addr[1]} (frame {self.k})")
            if self._frame is not None and not self.realtime:
                self._resend_frame(now)
        self._heartbeat(now)

    def _wait(self, timeout: float) -> bool:
        """select() on the socket for up to ``timeout`` [s]; True if readable."""
        if timeout <= 0.0:
            timeout = 0.0
        elif timeout > MAX_WAIT_SLICE:
            timeout = MAX_WAIT_SLICE
        try:
            r, _, _ = select.select(self._rlist, (), (), timeout)
        except (InterruptedError, ValueError, OSError):
            return False
        return bool(r)

    def wait_for_firmware(self, max_wait: float | None = None) -> bool:
        """Wait for the first HEARTBEAT (sending nothing); in lockstep then send frame 0.

        Returns True once the firmware is known, False on stop or after ``max_wait`` [s wall].
        """
        t_end = None if max_wait is None else time.monotonic() + max_wait
        while self.firmware is None:
            if self._stop:
                return False
            now = time.monotonic()
            if t_end is not None and now >= t_end:
                return False
            wait = MAX_WAIT_SLICE if t_end is None else t_end - now
            if self._wait(wait):
                self._pump(time.monotonic())
        if self._frame is None and not self.realtime:
            self._send_frame(time.monotonic())
        return True

    def _check_silence(self, now: float) -> None:
        if now - self._heard_at >= SILENCE_NOTICE and now - self._noticed_at >= SILENCE_NOTICE:
            self._noticed_at = now
            fw = self.firmware
            where = f"{fw[0]}:{fw[1]}" if fw else "?"
            what = ("resending frame " + str(self.k)) if not self.realtime else "holding command"
            self._notice(f"no reply from firmware {where} for {now - self._heard_at:.0f} s "
                         f"({what}, t={self.sim_time:.3f} s)")

    # -- integration ---------------------------------------------------------------------
    def integrates(self, out: ActuatorOutputs) -> bool:
        """Whether the plant moves under these outputs: armed, and past the stand if any."""
        return out.armed and (out.auto or not self.stand)

    def _integrate(self, out: ActuatorOutputs) -> None:
        if bool(out.motors) != self.vehicle.motors:
            self._wrong_outputs()
        model = self.model
        model.state = self.state
        self.state = model.step(out, self.dt, self.substeps)

    def _wrong_outputs(self) -> None:
        """Armed outputs of the wrong kind: a wrench for rotors (they get no command) or motor
        commands for the rigid body (no wrench): counted, said once."""
        self.stats.wrong_outputs += 1
        if self.stats.wrong_outputs == 1:
            want, got = (("motor commands", "thrust and torque") if self.vehicle.motors
                         else ("thrust and torque", "motor commands"))
            self._notice(f"the firmware sends {got}, this {self.vehicle.model} vehicle takes "
                         f"{want}: its parameters are not the scenario's (CA_OUT_MODE); the "
                         "vehicle gets no thrust")

    # -- lockstep --------------------------------------------------------------------------
    def step_lockstep(self, max_wait: float | None = None) -> bool:
        """One lockstep frame: wait for the reply to frame k (resending as needed), integrate
        (see ``integrates``) or hold, advance to k + 1 and send that frame.

        Returns True when the frame advanced; False on stop or after ``max_wait`` [s wall]
        (then the frame is still pending and a later call continues the wait).
        """
        if self.firmware is None or self._frame is None:
            if not self.wait_for_firmware(max_wait):
                return False
        if not self._await_reply(max_wait):
            return False
        now = time.monotonic()
        out = self._reply
        if self.integrates(out):
            self._integrate(out)
            period = self.dt / self.speed_factor  # 0 at an infinite speed factor
        else:
            # Held, nothing moves: pace the frames at real time instead of spinning both
            # processes (and every ground station's stream) as fast as they can go.
            period = self.dt
        if period > 0.0:
            self._idle_next = max(self._idle_next, now - period) + period
            if self._idle_next > now:
                time.sleep(self._idle_next - now)
                now = time.monotonic()
        else:
            self._idle_next = now
        self.k += 1
        self.stats.frames += 1
        self._send_frame(now)
        return True

    def _await_reply(self, max_wait: float | None) -> bool:
        """Wait for the reply to the current frame, resending it every resend timeout; False
        on stop or after ``max_wait`` [s wall] without one."""
        now = time.monotonic()
        t_end = None if max_wait is None else now + max_wait
        # a delayed frame is not overdue before its round trip could have happened
        timeout = self.resend_timeout + self._delay
        while self._reply is None:
            if self._stop:
                return False
            resend_at = self._housekeep(now, timeout)
            if t_end is not None and now >= t_end:
                self._pump(now)  # a reply may be waiting unread
                return self._reply is not None
            deadline = min(resend_at, self._hb_due, self._txq_due())
            if t_end is not None and t_end < deadline:
                deadline = t_end
            if self._wait(deadline - now):
                self._pump(time.monotonic())
            now = time.monotonic()
        return True

    def _housekeep(self, now: float, timeout: float) -> float:
        """While waiting in lockstep: own HEARTBEAT, delayed datagrams, the resend of the
        current frame when it is overdue; returns when the next resend is due."""
        if now >= self._hb_due:
            self._heartbeat(now)
        if self._txq:
            self._flush_txq(now)
        resend_at = self._sent_at + timeout
        if now >= resend_at:
            self._resend_frame(now)
            self.stats.resends += 1
            resend_at = now + timeout
            if not self.quiet:
                self._check_silence(now)
        return resend_at

    # -- real time -------------------------------------------------------------------------
    def _run_realtime(self, max_frames: int | None) -> None:
        if not self.wait_for_firmware():
            return
        dt = self.dt
        now = time.monotonic()
        t0 = now - self.k * dt  # tick k is due at t0 + k dt
        self._heard_at = now
        self._send_frame(now)
        while not self._stop:
            if max_frames is not None and self.stats.frames >= max_frames:
                return
            deadline = t0 + (self.k + 1) * dt
            now = self._read_until(deadline)
            if self._stop:
                return
            self._pump(now)  # the newest command, even when running behind
            lag = now - deadline
            if lag > dt:
                self.stats.overruns += 1
                if lag > RESYNC_LAG:
                    self.stats.resyncs += 1
                    t0 += lag
            if not self.quiet:
                self._check_silence(now)
            if self.integrates(self.command):
                self._integrate(self.command)
            self.k += 1
            self.stats.frames += 1
            self._send_frame(now)

    def _read_until(self, deadline: float) -> float:
        """Real time: read commands (and do the wall-clock chores) until the tick is due or a
        stop is asked; returns the time then."""
        while True:
            now = time.monotonic()
            if now >= self._hb_due:
                self._heartbeat(now)
            if self._txq:
                self._flush_txq(now)
            if now >= deadline or self._stop:
                return now
            if self._wait(min(deadline, self._hb_due, self._txq_due()) - now):
                self._pump(time.monotonic())

    def run(self, max_frames: int | None = None) -> BridgeStats:
        """Run until :meth:`stop` (or ``max_frames`` completed steps); returns the counters."""
        if self.realtime:
            self._run_realtime(max_frames)
        else:
            while not self._stop:
                if max_frames is not None and self.stats.frames >= max_frames:
                    break
                self.step_lockstep()
        return self.stats


# -- command line ----------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="sim-bridge", description="The quadrotor plant (2.1) as a MAVLink 2 UDP "
                "simulator for the firmware (lockstep by default).")
    p.add_argument("scenario", nargs="?", default="paper",
                   help="built-in scenario name or TOML path (vehicle and initial state; "
                        "default: paper)")
    p.add_argument("--bind", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=udp_port("--port"), default=4560,
                   help="UDP port to bind (default 4560)")
    p.add_argument("--rate", type=rate_hz(), default=None, metavar="HZ",
                   help="frame rate [Hz] (default: the scenario's run.rate)")
    p.add_argument("--realtime", action="store_true",
                   help="free-run on the wall clock instead of lockstep")
    p.add_argument("--substeps", type=int_range("--substeps", 1, 10000), default=1, metavar="N",
                   help="RK4 sub-steps per frame (default 1)")
    mass, jxx = VEHICLE_BY_KEY["vehicle.m"], VEHICLE_BY_KEY["vehicle.J.0"]
    p.add_argument("--mass", type=bounded("--mass", mass.lo, mass.hi, unit="kg"), default=None,
                   metavar="KG", help="vehicle mass [kg] (overrides the scenario)")
    p.add_argument("--inertia", type=bounded("--inertia", jxx.lo, jxx.hi, unit="kg m^2"),
                   nargs=3, default=None, metavar=("JXX", "JYY", "JZZ"),
                   help="diagonal inertia [kg m^2]")
    p.add_argument("--pos", type=number("--pos"), nargs=3, default=None,
                   metavar=("X", "Y", "Z"), help="initial position [m] ENU (overrides the "
                   "scenario)")
    p.add_argument("--stand", action=argparse.BooleanOptionalAction, default=None,
                   help="hold the vehicle at its initial state until the maneuver starts "
                        "(default: the scenario's [initial] stand)")
    p.add_argument("--speed-factor", type=positive("--speed-factor"), default=math.inf,
                   metavar="F", help="lockstep: at most F times real time while the vehicle "
                   "flies (default: as fast as the firmware answers)")
    p.add_argument("--resend-timeout", type=positive("--resend-timeout"), default=0.05,
                   metavar="S",
                   help="lockstep: resend the frame after this many wall seconds (default 0.05)")
    p.add_argument("--sysid", type=sysid(), default=1,
                   help="MAVLink system id")
    p.add_argument("--compid", type=int_range("--compid", 1, 255), default=51,
                   help="MAVLink component id (default 51)")
    p.add_argument("--quiet", action="store_true", help="no notices on stderr (summary only)")
    add_scheduling_options(p)
    add_fault_options(p)
    return p


def _bridge(a: argparse.Namespace, sc, link: UdpLink) -> Bridge:
    """The bridge the options and the scenario describe (the options override the scenario)."""
    plant = PlantParams(m=a.mass if a.mass is not None else sc.plant.m, g=sc.plant.g,
                        J=tuple(a.inertia) if a.inertia is not None else sc.plant.J)
    vehicle = dataclasses.replace(sc.vehicle, params=plant)
    initial = sc.initial
    if a.pos is not None:
        initial = initial._replace(x=a.pos[0], y=a.pos[1], z=a.pos[2])
    faults = FaultSpec(a.loss, a.dup, a.reorder, a.delay / 1000.0, a.fault_seed)
    return Bridge(plant, initial, a.rate if a.rate is not None else sc.rate,
                  REALTIME_MODE if a.realtime else LOCKSTEP_MODE, link, substeps=a.substeps,
                  resend_timeout=a.resend_timeout, quiet=a.quiet, log=sys.stderr,
                  faults=faults, stand=sc.stand if a.stand is None else a.stand,
                  speed_factor=a.speed_factor, vehicle=vehicle, wind=sc.wind)


def main(argv: list[str] | None = None) -> int:
    """Command line entry point (console script ``sim-bridge``); returns the exit code."""
    from sim_bridge.scenario import ScenarioError, load_scenario

    try:
        a = build_parser().parse_args(argv)
    except SystemExit as e:  # bad option (one line already printed) or --help
        return e.code if isinstance(e.code, int) else 2
    err = sys.stderr
    try:
        sc = load_scenario(a.scenario)
    except ScenarioError as e:
        print(f"sim-bridge: {e}", file=err)
        return 2
    try:
        link = UdpLink(bind=(a.bind, a.port), sysid=a.sysid, compid=a.compid)
    except (OSError, OverflowError, ValueError) as e:
        reason = getattr(e, "strerror", None) or str(e)
        print(f"sim-bridge: argument --bind/--port: cannot bind {a.bind}:{a.port}: {reason}",
              file=err)
        return 2
    for w in apply_scheduling(a.cpu, a.rt_priority, a.realtime):
        print(f"sim-bridge: warning: {w}", file=err)
    bridge = _bridge(a, sc, link)

    def on_signal(signum: int, frame: object) -> None:
        bridge.stop()

    previous = {}
    for sig in (signal.SIGTERM, signal.SIGINT):
        try:
            previous[sig] = signal.signal(sig, on_signal)
        except ValueError:  # not the main thread: the caller stops the bridge itself
            pass
    _announce(bridge, sc.name, link)
    try:
        bridge.run()
    finally:
        link.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print(bridge.summary(), file=err, flush=True)
    return 0


def _announce(bridge: Bridge, name: str, link: UdpLink) -> None:
    host, port = link.address
    p, f, v = bridge.params, bridge.faults, bridge.vehicle
    w = bridge.model.wind_spec
    model = v.model + (f", c_d={v.drag}" if v.dragged else "") + (
        f", wind {w.mean} m/s W20 {w.w20:g} m/s seed {w.seed}" if w is not None else "")
    bridge._notice(f"{name}: {model}, m={p.m:g} kg g={p.g:g} m/s^2 J={p.J}, {bridge.mode} at "
                   f"{bridge.rate:g} Hz (dt {bridge.dt_us} us)"
                   f"{', on a stand until the maneuver starts' if bridge.stand else ''}; "
                   f"listening on {host}:{port}, waiting for the firmware's HEARTBEAT")
    if f.active:
        bridge._notice(f"injecting link faults: loss {f.loss:g}, dup {f.dup:g}, reorder "
                       f"{f.reorder:g}, delay {f.delay * 1000.0:g} ms, seed {f.seed}")


if __name__ == "__main__":
    sys.exit(main())
