"""Plant links: how the firmware gets the plant's state and gives it the actuator outputs.

One interface (``PlantLink``), written for every plant protocol, with the parts every one needs
written once here:

* ``FrameClock`` classifies each state by its time_usec (and reset counter), as ArduPilot's JSON
  backend does: NEW (newer than the last; a gap of more than 1.5 periods counts the frames
  missed), DUPLICATE (the same time again: a resend or a duplicated datagram), LATE (older by at
  most LATE_WINDOW_US: a reordered datagram, the newer state is already in use) or RESET (time
  went back further, or the reset counter changed: a restarted plant).
* the answer cache (``LockstepAnswer``): in lockstep a duplicate or late frame gets exactly
  the bytes the newest frame was answered with, even if the vehicle was armed or started since
  (answering with the new flags would make the plant integrate that frame with the old output,
  docs/faults.md).

``NativePlantLink`` is this project's own plant protocol over UDP (fcu.mavlink.plant_messages):
ODOMETRY in, HIL_ACTUATOR_CONTROLS out. ``Px4PlantLink`` (fcu.modules.plant_link_px4) is PX4's
simulator API over TCP. In lockstep each new frame is stepped at once
(``step(time_usec, measurement) -> ActuatorOutputs``) and answered; in real time the newest state
is kept (``newest``) for the firmware's fixed-rate tick, which sends its outputs with ``send``.
A restart of the plant calls ``on_reset`` in both modes.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink

from fcu.contracts import ActuatorOutputs, Measurement
from fcu.mavlink import plant_messages as wire
from fcu.mavlink.link import LinkStats, UdpLink

LATE_WINDOW_US = 100_000  # a frame at most this much older than the last is late, not a reset


class Frame(enum.Enum):
    NEW = "new"
    DUPLICATE = "duplicate"
    LATE = "late"
    RESET = "reset"


@dataclass
class FrameCounters:
    """What the frame clock saw (counts of frames)."""

    frames: int = 0
    duplicates: int = 0
    late: int = 0  # frames older than the last (reordered datagrams): answered, no step
    resets: int = 0
    missed: int = 0


class FrameClock:
    """The plant's frame clock as the firmware sees it (see the module docstring)."""

    def __init__(self, expected_dt_us: int) -> None:
        self.expected_dt_us = max(1, int(expected_dt_us))
        self.last: int | None = None  # time_usec of the newest frame
        self.reset_counter: int | None = None
        self.c = FrameCounters()

    def classify(self, time_usec: int, reset_counter: int | None = None) -> Frame:
        """Classify one frame; a NEW or RESET frame becomes the newest."""
        c = self.c
        c.frames += 1
        last = self.last
        reset = (reset_counter is not None and self.reset_counter is not None
                 and reset_counter != self.reset_counter)
        if reset_counter is not None:
            self.reset_counter = reset_counter
        if last is not None and not reset:
            if time_usec == last:
                c.duplicates += 1
                return Frame.DUPLICATE
            if time_usec < last:
                if last - time_usec <= LATE_WINDOW_US:
                    c.late += 1
                    return Frame.LATE
                reset = True
            elif time_usec - last > self.expected_dt_us * 3 // 2:
                c.missed += (time_usec - last) // self.expected_dt_us - 1
        self.last = time_usec
        if reset:
            c.resets += 1
            return Frame.RESET
        return Frame.NEW


class LockstepAnswer:
    """The lockstep answer cache of a plant link: the bytes the newest frame was answered with,
    sent again for a duplicate or late frame (a simulator that resends a frame it had no
    answer to gets that answer, not a second step)."""

    def __init__(self, send_bytes: Callable[[bytes], object]) -> None:
        self._send = send_bytes
        self.last = b""

    def admit(self, kind: Frame, on_reset: Callable[[], None]) -> bool:
        """True if a frame of this kind is to be stepped (after ``on_reset()`` for a reset);
        False for a duplicate or late one, which is answered again with the newest answer."""
        if kind is Frame.DUPLICATE or kind is Frame.LATE:
            if self.last:
                self._send(self.last)
            return False
        if kind is Frame.RESET:
            on_reset()
        return True

    def send(self, data: bytes) -> None:
        """Answer the newest frame with ``data`` (and keep it for resends)."""
        self.last = data
        self._send(data)

    def clear(self) -> None:
        self.last = b""


class PlantLink(Protocol):
    """What the firmware's loop needs of a plant link, whatever its protocol."""

    clock: FrameClock
    lockstep: bool
    motors: bool  # the plant always takes motor commands (else: as CA_OUT_MODE says)
    seen: float  # [s monotonic] when the last state arrived (-inf: never)
    newest: tuple[int, Measurement] | None  # real time: the newest state

    def fileno(self) -> int: ...

    def receive(self, now: float) -> bool:
        """Handle everything that arrived; True if a new state did (real time)."""
        ...

    def send(self, out: ActuatorOutputs) -> None: ...

    def heartbeat(self, msg: mavlink.MAVLink_heartbeat_message) -> None: ...

    @property
    def stats(self) -> LinkStats: ...

    def describe(self) -> str: ...

    def close(self) -> None: ...

    notices: list[str]  # what the link has to say (the firmware reports and clears them)

    def service(self, now: float) -> None:
        """Wall-clock chores of the link (a connection to make), every loop turn."""
        ...

    def summary(self) -> str:
        """The link's own counts for the exit line ("" if none)."""
        ...


class NativePlantLink:
    """ODOMETRY in, HIL_ACTUATOR_CONTROLS out, over UDP to the bridge at ``link.remote``."""

    def __init__(self, link: UdpLink, lockstep: bool, expected_dt_us: int,
                 step: Callable[[int, Measurement], ActuatorOutputs],
                 on_reset: Callable[[], None]) -> None:
        self.link = link
        self.lockstep = lockstep
        self.motors = False  # motor commands only when CA_OUT_MODE says so
        self.clock = FrameClock(expected_dt_us)
        self.step = step
        self.on_reset = on_reset
        self.seen = -math.inf
        self.newest: tuple[int, Measurement] | None = None
        self.answer = LockstepAnswer(link.send_bytes)  # lockstep: the newest frame's answer
        self.notices: list[str] = []

    @property
    def stats(self) -> LinkStats:
        return self.link.stats

    def service(self, now: float) -> None:
        """Nothing to do: UDP has no connection."""

    def summary(self) -> str:
        return ""

    def fileno(self) -> int:
        return self.link.fileno()

    def describe(self) -> str:
        here, there = self.link.address, self.link.remote
        return f"plant {there[0]}:{there[1]} (from {here[0]}:{here[1]})"

    def close(self) -> None:
        self.link.close()

    def heartbeat(self, msg: mavlink.MAVLink_heartbeat_message) -> None:
        self.link.send(msg)

    def send(self, out: ActuatorOutputs) -> None:
        self.link.send_bytes(wire.encode_actuators(self.link, out))

    def receive(self, now: float) -> bool:
        link = self.link
        remote = link.remote
        fresh = False
        for data, addr in link.recv_datagrams():
            if addr != remote:  # only the bridge at --plant drives the firmware's clock
                link.stats.drop("stranger")
                continue
            lean = wire.decode_odometry(link, data)  # the hot path: one plain ODOMETRY
            if lean is not None:
                link.heard(addr, now)
                fresh |= self._on_state(lean[0], lean[1], lean[2], now)
                continue
            msgs = link.decode_datagram(data)  # anything else: the full parser
            if msgs:
                link.heard(addr, now, len(msgs))
            for msg in msgs:
                if msg.get_msgId() == wire.ODOMETRY_ID:
                    fresh |= self._on_state(msg.time_usec, msg.reset_counter,
                                            wire.measurement_from_odometry(msg), now)
        return fresh

    def _on_state(self, time_usec: int, reset_counter: int, meas: Measurement | None,
                  now: float) -> bool:
        if meas is None:
            self.link.stats.drop("bad-odometry")
            return False
        kind = self.clock.classify(time_usec, reset_counter)
        if self.lockstep:
            self.seen = now
            if not self.answer.admit(kind, self.on_reset):
                return False
            self.answer.send(wire.encode_actuators(self.link, self.step(time_usec, meas)))
            return True
        if kind is Frame.DUPLICATE or kind is Frame.LATE:
            return False
        if kind is Frame.RESET:
            self.on_reset()
        self.seen = now
        self.newest = (time_usec, meas)
        return True
