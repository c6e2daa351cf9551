"""Starting and stopping the stack's processes (``fcu``, ``sim-bridge``) for the ground
station's launcher commands (``gcs sitl``, ``gcs bench``): the ports of a vehicle in PX4's
instance scheme, the options passed through, each child in its own process group with its
output in a log file, and a shutdown that leaves no process behind (SIGTERM, then SIGKILL).
"""

from __future__ import annotations

import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from groundstation.client.vehicle import ClientError, VehicleClient


class ProcessDied(RuntimeError):
    """One of the stack's processes exited while the flight needed it."""


class Cancelled(RuntimeError):
    """The flight was cancelled (Ctrl-C in the ground station)."""

MAX_VEHICLES = 10  # api remote ports 14540 + i must stay below the gcs remote port 14550


@dataclass
class Ports:
    """UDP ports of one vehicle, as PX4 SITL numbers them: the bridge's plant port, the
    firmware's local ground-station and API ports (bound; this launcher talks to the local
    ground-station port) and their remote ports (where QGroundControl and MAVSDK listen)."""

    plant: int = 4560
    gcs: int = 18570
    api: int = 14580
    gcs_remote: int = 14550
    api_remote: int = 14540

    def instance(self, i: int) -> Ports:
        """PX4's instance scheme: instance i (system id i + 1) adds i to every port but the
        ground station's remote one (one ground station hears every vehicle)."""
        return Ports(self.plant + i, self.gcs + i, self.api + i, self.gcs_remote,
                     self.api_remote + i)

    def bound(self) -> list[tuple[str, int]]:
        """The ports this vehicle's processes bind, with the option that names each (the
        remote ports are the clients' to bind)."""
        return [("--plant-port", self.plant), ("--gcs-local-port", self.gcs),
                ("--api-local-port", self.api)]

    def fcu_args(self) -> list[str]:
        """The firmware's options for these ports."""
        return ["--gcs-local-port", str(self.gcs), "--api-local-port", str(self.api),
                "--gcs-port", str(self.gcs_remote), "--api-port", str(self.api_remote)]


def port_in_use(port: int, host: str = "127.0.0.1", tcp: bool = False) -> str | None:
    """Why UDP (or TCP) ``host:port`` cannot be bound now (another process holds it), or
    None."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM if tcp else socket.SOCK_DGRAM)
    if tcp:  # as the listener will (pymavlink's tcpin): a closed connection's TIME_WAIT is
        # no holder, a listening socket still is
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind((host, port))
    except OSError as e:
        return e.strerror or str(e)
    finally:
        s.close()
    return None


def busy_port(ports: list[Ports], plant_tcp: bool = False) -> str | None:
    """The first port of these vehicles that is taken, as one line naming its option, or
    None: a launcher checks every port before it starts anything (``plant_tcp``: the plant
    listens on TCP, PX4's simulator API)."""
    for i, p in enumerate(ports):
        for option, port in p.bound():
            reason = port_in_use(port, tcp=plant_tcp and option == "--plant-port")
            if reason:
                who = f" (vehicle {i + 1})" if len(ports) > 1 else ""
                return (f"{option} {port}{who} is in use ({reason}): another vehicle or "
                        "program holds it; stop it or choose other ports")
    return None


def free_ports(n: int) -> list[int]:
    """``n`` distinct UDP ports on 127.0.0.1 the kernel handed out as free (bound to port 0
    together, then released for the processes that will bind them). Another program may take
    one before they are bound again: a launcher checks them (``busy_port``) and a process that
    cannot bind one says so in its exit line ("Address already in use")."""
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def new_uid() -> int:
    """A boot uid for a firmware a launcher starts (``fcu --uid``): never 0."""
    return secrets.randbits(64) or 1


@dataclass(frozen=True)
class StackOptions:
    """Options passed through to the processes: link faults injected by the bridge
    (probabilities per datagram, ``delay_ms`` [ms], ``fault_seed``), the bridge's lockstep
    ``resend_timeout`` [s wall], and the firmware's failsafes (``plant_timeout`` [s wall],
    ``gcs_timeout`` [s; simulated in lockstep, 0 = off], ``gcs_loss_action``). The defaults
    are the processes' own; values are validated by the command line (fcu.platform.argtypes).
    ``rt_priority``: SCHED_FIFO priority of both processes in real time (0 = normal)."""

    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay_ms: float = 0.0
    fault_seed: int = 0
    resend_timeout: float = 0.05
    plant_timeout: float = 0.5
    gcs_timeout: float = 0.0
    gcs_loss_action: str = "hold"
    rt_priority: int = 0  # both processes: SCHED_FIFO priority in real time (0 = normal)

    @property
    def faults(self) -> bool:
        """True if the bridge injects any link fault."""
        return bool(self.loss or self.dup or self.reorder or self.delay_ms)

    def bridge_args(self) -> list[str]:
        """sim-bridge options for the values that are not its defaults."""
        d = StackOptions()
        out: list[str] = []
        for opt, name in (("--loss", "loss"), ("--dup", "dup"), ("--reorder", "reorder"),
                          ("--delay", "delay_ms"), ("--resend-timeout", "resend_timeout")):
            if getattr(self, name) != getattr(d, name):
                out += [opt, repr(float(getattr(self, name)))]
        if self.fault_seed != d.fault_seed:
            out += ["--fault-seed", str(self.fault_seed)]
        return out + self._rt_args()

    def _rt_args(self) -> list[str]:
        return ["--rt-priority", str(self.rt_priority)] if self.rt_priority else []

    def fcu_args(self) -> list[str]:
        """fcu options for the values that are not its defaults."""
        d = StackOptions()
        out: list[str] = []
        for opt, name in (("--plant-timeout", "plant_timeout"),
                          ("--gcs-timeout", "gcs_timeout")):
            if getattr(self, name) != getattr(d, name):
                out += [opt, repr(float(getattr(self, name)))]
        if self.gcs_loss_action != d.gcs_loss_action:
            out += ["--gcs-loss-action", self.gcs_loss_action]
        return out + self._rt_args()


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    log: Path

    def check(self) -> None:
        code = self.proc.poll()
        if code is not None:
            tail = _tail(self.log)
            raise ProcessDied(f"{self.name} exited with code {code}" + (f": {tail}" if tail
                                                                         else ""))


def _tail(path: Path, n: int = 1) -> str:
    try:
        lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return " | ".join(lines[-n:])


def spawn(name: str, argv: list[str], log: Path) -> Child:
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    f = open(log, "wb")
    try:
        proc = subprocess.Popen([sys.executable, *argv], stdin=subprocess.DEVNULL,
                                stdout=f, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)
    finally:
        f.close()
    return Child(name, proc, log)


def lockstep_cpu(instance: int) -> int:
    """The CPU for a lockstep vehicle's firmware and plant: vehicle ``instance`` (0-based) on
    the allowed CPUs in turn. The pair never computes at the same time, and a wake-up on the
    same CPU is a plain context switch, several times cheaper here than waking another
    (docs/performance.md)."""
    cpus = sorted(os.sched_getaffinity(0))
    return cpus[instance % len(cpus)]


def wait_for_vehicle(client: VehicleClient, alive, timeout: float = 15.0) -> None:
    """Wait for the firmware's heartbeat, calling ``alive()`` (which raises when a process of
    the stack died) between tries. Raises ClientError after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        alive()
        try:
            client.wait_heartbeat(0.5)
            return
        except ClientError:
            if time.monotonic() > deadline:
                raise ClientError(f"no heartbeat from the firmware at {client.where} within "
                                  f"{timeout:g} s") from None


def stop_children(children: list[Child], grace: float = 5.0) -> None:
    """SIGTERM every child's process group, wait, then SIGKILL what is left."""
    for c in children:
        if c.proc.poll() is None:
            try:
                os.killpg(c.proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + grace
    for c in children:
        try:
            c.proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            try:
                os.killpg(c.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            c.proc.wait()
