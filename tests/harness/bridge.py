"""The plant bridge from the firmware's side: ``python -m sim_bridge.bridge`` as a process
(BridgeProc), and a fake firmware playing the plant link with a UdpLink (FakeFirmware): it sends
HEARTBEAT, receives ODOMETRY and answers with HIL_ACTUATOR_CONTROLS (fcu.mavlink.plant_messages).
Frames on the wire are NED/FRD; fcu.mavlink.plant_messages.measurement_from_odometry brings them
back to ENU/FLU (state_of)."""

from __future__ import annotations

import re
import select
import signal
import subprocess
import sys
import threading
import time
from collections import deque

from pymavlink.dialects.v20 import common as mavlink

from fcu.contracts import ActuatorOutputs, Wrench
from fcu.mavlink import plant_messages as wire
from fcu.mavlink.link import UdpLink
from tests.harness.stack import ROOT, env, free_port, kill

M, G = 2.0, 9.8  # the paper scenario's vehicle
Z0 = 0.5  # its initial altitude [m] ENU
HOVER = M * G  # 19.6 N


class BridgeProc:
    """``python -m sim_bridge.bridge`` as a subprocess; stderr collected by a thread."""

    def __init__(self, *args: str, quiet: bool = True) -> None:
        self.port = free_port()
        cmd = [sys.executable, "-m", "sim_bridge.bridge", *args, "--port", str(self.port)]
        if quiet:
            cmd.append("--quiet")
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True, env=env(), cwd=ROOT)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_line(self, pattern: str, timeout: float = 5.0) -> str:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            for line in self.lines:
                if re.search(pattern, line):
                    return line
            time.sleep(0.01)
        raise AssertionError(f"no stderr line matching {pattern!r}: {self.lines}")

    def terminate(self, sig: int = signal.SIGTERM, timeout: float = 2.0) -> tuple[int, float]:
        """Send ``sig``; returns (exit code, seconds until exit)."""
        t = time.monotonic()
        self.proc.send_signal(sig)
        rc = self.proc.wait(timeout)
        self._reader.join(1.0)
        return rc, time.monotonic() - t

    def summary(self) -> dict[str, float]:
        line = [s for s in self.lines if "stopped" in s][-1]
        return {k: float(v) for k, v in re.findall(r"(\w+)=([-\d.]+)", line)}

    def __enter__(self) -> BridgeProc:
        return self

    def __exit__(self, *exc: object) -> None:
        kill(self.proc)
        if self.proc.stderr is not None:
            self.proc.stderr.close()


class FakeFirmware:
    """The firmware side of the plant link."""

    def __init__(self, port: int) -> None:
        self.link = UdpLink(bind=("127.0.0.1", 0), remote=("127.0.0.1", port), sysid=1,
                            compid=1)
        self.queue: deque[mavlink.MAVLink_message] = deque()
        self.heartbeats: list[mavlink.MAVLink_message] = []

    def close(self) -> None:
        self.link.close()

    def heartbeat(self) -> None:
        self.link.send(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0,
            mavlink.MAV_STATE_STANDBY, 3))

    def answer(self, t: int, u: float = 0.0, tau: tuple[float, float, float] = (0.0, 0.0, 0.0),
               armed: bool = True, auto: bool = True, lockstep: bool = True) -> None:
        self.link.send(wire.actuator_message(ActuatorOutputs(t, Wrench(u, tau), armed, auto,
                                                             lockstep)))

    def odometry(self, timeout: float = 1.0) -> mavlink.MAVLink_odometry_message | None:
        """The next ODOMETRY (resends included), or None after ``timeout`` [s]."""
        t_end = time.monotonic() + timeout
        while True:
            while self.queue:
                m = self.queue.popleft()
                if m.get_type() == "ODOMETRY":
                    return m
                if m.get_type() == "HEARTBEAT":
                    self.heartbeats.append(m)
            left = t_end - time.monotonic()
            if left <= 0:
                return None
            select.select([self.link.sock], [], [], left)
            self.queue.extend(m for m, _ in self.link.recv())

    def connect(self, timeout: float = 5.0) -> mavlink.MAVLink_odometry_message:
        """HEARTBEAT (repeated until the bridge is up) until the first ODOMETRY arrives."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            self.heartbeat()
            m = self.odometry(0.05)
            if m is not None:
                return m
        raise AssertionError("the bridge never sent ODOMETRY")

    def next_frame(self, t: int, timeout: float = 1.0) -> mavlink.MAVLink_odometry_message:
        """The next ODOMETRY of a frame other than ``t`` (skipping resends of ``t``)."""
        t_end = time.monotonic() + timeout
        while True:
            m = self.odometry(max(0.0, t_end - time.monotonic()))
            assert m is not None, f"no frame after {t}"
            if m.time_usec != t:
                return m

    def step(self, m: mavlink.MAVLink_odometry_message, **kw: object
             ) -> mavlink.MAVLink_odometry_message:
        """Answer frame ``m`` and return the next one."""
        self.answer(m.time_usec, **kw)
        return self.next_frame(m.time_usec)


def state_of(m: mavlink.MAVLink_odometry_message) -> tuple[float, ...]:
    meas = wire.measurement_from_odometry(m)
    assert meas is not None
    return (*meas.r, *meas.v, *meas.eta, *meas.omega)


INITIAL = (0.0, 0.0, Z0) + (0.0,) * 9
