"""``gcs sitl``: the whole stack, as PX4 SITL runs it — firmware and plant as separate OS
processes talking MAVLink over UDP on 127.0.0.1, driven by this ground station.

Sequence: validate the scenario (nothing starts on bad input); start ``sim-bridge`` and ``fcu``
(each in its own process group, stderr to DIR/sim-bridge.log and DIR/fcu.log); wait for the
vehicle's heartbeat; upload the scenario through the parameter protocol, checking every echo;
arm; start the maneuver; record the ground-station link into DIR/flight.tlog until the
firmware's maneuver clock passes the duration; disarm; stop both processes; then write the same
outputs as ``gcs simulate`` from the firmware's onboard log (every control step, exactly what
the firmware computed), truncated at t = duration.

Faults and failsafes (docs/faults.md): ``StackOptions`` carries the bridge's link-fault options
(--loss, --dup, --reorder, --delay MS, --fault-seed, --resend-timeout) and the firmware's
--plant-timeout, --gcs-timeout, --gcs-loss-action to the processes; only values that differ
from the processes' defaults are passed, so a default flight starts exactly the same commands.
After the flight the bridge's and the firmware's exit lines (what was injected, what was
counted) are returned with the result.

Signing: with ``signing_key_file`` the firmware is started with ``--signing-key FILE`` (it then
refuses unsigned parameter writes, commands and mission uploads) and this ground station signs
everything it sends with the same key.

Clean shutdown always: on success, on Ctrl-C, and when either process dies (then it says which
and exits non-zero). No orphan processes, every port freed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from fcu.mavlink.signing import load_key
from fcu.modules.logger import read_log
from groundstation.client.mission import upload_mission
from groundstation.client.vehicle import ClientError, VehicleClient
from sim_bridge.scenario import Scenario

MSG_DEBUG_FLOAT_ARRAY = 350


class ProcessDied(RuntimeError):
    """One of the stack's processes exited while the flight needed it."""


class Cancelled(RuntimeError):
    """The flight was cancelled (Ctrl-C in the ground station)."""

MAX_VEHICLES = 10  # api ports 14540 + i must stay below the gcs base port 14550


@dataclass
class Ports:
    """UDP ports of one vehicle: the bridge's plant port, the firmware's gcs and api ports."""

    plant: int = 4560
    gcs: int = 14550
    api: int = 14540

    def instance(self, i: int) -> Ports:
        """PX4's instance scheme: instance i (system id i + 1) adds i to every port."""
        return Ports(self.plant + i, self.gcs + i, self.api + i)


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


def _spawn(name: str, argv: list[str], log: Path) -> Child:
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


def fly(sc: Scenario, spec: str, out: Path, duration: float, rate: float, realtime: bool,
        ports: Ports, progress=None, sysid: int = 1, cancel: threading.Event | None = None,
        signing_key_file: Path | None = None, options: StackOptions | None = None,
        cpu: int | None = None) -> dict:
    """Fly the scenario through the SITL stack; returns the onboard rows, timing info and the
    processes' exit lines (``bridge_exit``, ``fcu_exit``).
    ``options``: link faults and failsafes passed to the processes (StackOptions).
    ``signing_key_file``: a MAVLink 2 signing key file for the firmware and this ground station
    (ValueError naming it, before anything starts, if it is not a valid key file). ``cpu``:
    run the firmware and the plant on this CPU (``--cpu``; None: wherever the OS puts them).

    Raises ProcessDied, ClientError or RuntimeError on failure, always after cleaning up.
    """
    key = load_key(signing_key_file) if signing_key_file is not None else None
    opts = options if options is not None else StackOptions()
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="fcu-", dir=out))
    children: list[Child] = []
    client: VehicleClient | None = None
    tlog = open(out / "flight.tlog", "wb")
    try:
        bridge_args = ["-m", "sim_bridge.bridge", spec, "--port", str(ports.plant), "--rate",
                       f"{rate:g}", "--quiet"] + (["--realtime"] if realtime else [])
        if sysid != 1:
            bridge_args += ["--sysid", str(sysid)]
        pin = [] if cpu is None else ["--cpu", str(cpu)]
        bridge_args += opts.bridge_args() + pin
        children.append(_spawn("sim-bridge", bridge_args, out / "sim-bridge.log"))
        fcu_args = ["-m", "fcu.app", "--mode", "realtime" if realtime else "lockstep", "--rate",
                    f"{rate:g}", "--plant", f"127.0.0.1:{ports.plant}", "--gcs-port",
                    str(ports.gcs), "--api-port", str(ports.api), "--sysid", str(sysid),
                    "--params", str(work / "params.params"), "--log-dir", str(work / "logs"),
                    *pin]
        fcu_args += opts.fcu_args()
        if signing_key_file is not None:
            fcu_args += ["--signing-key", str(Path(signing_key_file).resolve())]
        children.append(_spawn("fcu", fcu_args, out / "fcu.log"))

        def alive() -> None:
            if cancel is not None and cancel.is_set():
                raise Cancelled("cancelled")
            for c in children:
                c.check()

        client = VehicleClient("127.0.0.1", ports.gcs, target_system=sysid, tlog=tlog,
                               signing_key=key)
        wait_for_vehicle(client, alive)

        current = client.param_list()
        refused = []
        changed = 0
        for name, value in sc.params.items():
            if name in current and _same(current[name], value):
                continue
            ok, echoed, reason = client.param_set(name, value)
            changed += 1
            if not ok:
                refused.append(f"{name}: {reason or f'echo {echoed!r}'}")
        if refused:
            raise ClientError("upload refused: " + "; ".join(refused))
        if sc.waypoints:
            upload_mission(client, sc.mission_items())
        client.set_message_interval(MSG_DEBUG_FLOAT_ARRAY, 20000)
        alive()
        if client.arm() != 0:
            raise ClientError("arming refused: " + _last(client))
        t_start = time.monotonic()
        while True:
            alive()
            result = client.start()
            if result == 0:
                break
            if time.monotonic() - t_start > 10.0:
                raise ClientError("start refused: " + _last(client))
            time.sleep(0.05)
        t_flight = time.monotonic()
        t_seen = 0.0
        last_progress = -1.0
        while t_seen < duration:
            alive()
            for m in client.recv(0.05):
                if m.get_type() == "DEBUG_FLOAT_ARRAY" and m.name.rstrip("\0") == "maneuver":
                    t_seen = max(t_seen, float(m.data[0]))
            if progress is not None and t_seen - last_progress >= duration / 200:
                progress(min(t_seen, duration), duration)
                last_progress = t_seen
            if time.monotonic() - t_flight > 60.0 + 20.0 * duration:
                raise RuntimeError(f"the flight made no progress (maneuver t = {t_seen:g} s)")
        wall = time.monotonic() - t_flight
        if client.disarm() != 0:
            raise ClientError("disarm refused: " + _last(client))
        alive()
        stop_children(children)
        logs = sorted((work / "logs").glob("maneuver_*.bin"))
        if not logs:
            raise RuntimeError("the firmware wrote no onboard log")
        rows, meta = read_log(logs[-1])
        rows = [r for r in rows if r[0] <= duration + 1e-9]
        return {"rows": rows, "wall": wall, "changed": changed, "meta": meta,
                "statustexts": list(client.statustexts),
                "bridge_exit": _exit_line(out / "sim-bridge.log", "sim-bridge: stopped"),
                "fcu_exit": _exit_line(out / "fcu.log", f"fcu: {fcu_args[3]} exit:")}
    finally:
        stop_children(children)
        if client is not None:
            client.close()
        tlog.close()
        for p in sorted(work.rglob("*"), reverse=True):
            p.unlink() if p.is_file() else p.rmdir()
        work.rmdir()


def _exit_line(log: Path, prefix: str) -> str:
    """The last line of a process's log that starts with ``prefix`` (its exit summary)."""
    try:
        lines = log.read_text(errors="replace").splitlines()
    except OSError:
        return ""
    return next((ln for ln in reversed(lines) if ln.startswith(prefix)), "")


def _same(a: float, b: float) -> bool:
    import struct

    return struct.unpack("<f", struct.pack("<f", a)) == struct.unpack("<f", struct.pack("<f", b))


def _last(client: VehicleClient) -> str:
    return client.statustexts[-1] if client.statustexts else "no reason given"
