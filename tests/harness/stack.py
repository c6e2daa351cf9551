"""The real stack's processes for tests (fcu, sim-bridge, gcs) on free ports, and what tests need
around them.

- where things are: ROOT (the repository), PY (this interpreter), env() (a child's environment,
  the repository on PYTHONPATH), free_port / free_ports;
- processes: stop (SIGTERM, then SIGKILL), kill, wait_for (poll a condition), live_processes /
  processes_using / stack_pids (what still runs), assert_ports_free;
- command lines run to their end: run_gcs (GCS), run_fcu; bridge_popen (sim-bridge started with
  a command line, not waited for); port_args (gcs sitl's port options);
- the firmware alone (start_fw -> Fw; running: started and always stopped; kill9), its
  parameter store (STORE, temporaries, store_warnings), the plant bridge (start_bridge), both
  in lockstep with plant state already arriving (stack: both processes; flying_stack: the
  firmware);
- what a flight leaves: maneuver_row (wait for the maneuver clock), onboard_rows (the onboard
  log), last_line (a process's exit line), counters (the ``key=N`` counts of a line).
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import pytest
from pymavlink.dialects.v20 import common as M

from fcu.modules.logger import read_log
from groundstation.client.vehicle import VehicleClient

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
GCS = [PY, "-m", "groundstation.cli"]
DFA = M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY  # the telemetry row 'maneuver'
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED  # 128, in HEARTBEAT base_mode

STORE = "p.params"  # the firmware's parameter store in its directory (start_fw's --params)

T = TypeVar("T")


# -- environment and ports --------------------------------------------------------------------
def env() -> dict[str, str]:
    """This process's environment with the repository first on PYTHONPATH (for children)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def free_ports(n: int) -> list[int]:
    """n distinct UDP ports nobody is bound to right now."""
    socks = []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        socks.append(s)
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def free_port() -> int:
    """A UDP port nobody is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def assert_ports_free(ports: list[int]) -> None:
    """Each of ``ports`` can be bound again (no process left holding it)."""
    for p in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", p))
        finally:
            s.close()


# -- processes --------------------------------------------------------------------------------
def stop(proc: subprocess.Popen, timeout: float = 3.0) -> int | None:
    """Terminate (SIGTERM), wait up to ``timeout`` s, kill if needed; the exit code."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=timeout)
    return proc.returncode


def kill(proc: subprocess.Popen) -> None:
    """SIGKILL ``proc`` if it still runs, and reap it."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def wait_for(fn: Callable[[], T], timeout: float = 5.0, step: float = 0.02) -> T:
    """Call ``fn`` every ``step`` s until it returns something true or ``timeout`` s have
    passed; its last result."""
    deadline = time.monotonic() + timeout
    while True:
        r = fn()
        if r or time.monotonic() > deadline:
            return r
        time.sleep(step)


def live_processes() -> Iterator[tuple[int, str]]:
    """(pid, command line with spaces for NULs) of every live process (Linux /proc); zombies,
    which hold no port and run nothing, are left out."""
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ").decode(
                errors="replace")
            state = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            yield int(d), cmd


def processes_using(path: Path) -> list[str]:
    """``pid: command line`` of the live processes that name ``path``."""
    return [f"{pid}: {cmd}" for pid, cmd in live_processes() if str(path) in cmd]


def stack_pids(ports: list[int]) -> list[int]:
    """PIDs of fcu/sim-bridge processes started with these ports (none must outlive gcs sitl)."""
    return [pid for pid, args in live_processes()
            if ("fcu.app" in args or "sim_bridge.bridge" in args) and any(
                f" {p} " in args + " " or f":{p} " in args + " " for p in ports)]


# -- the gcs command line ---------------------------------------------------------------------
def run_gcs(*args: str, timeout: float = 300.0,
            cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run the gcs command line as a real process (python -m groundstation.cli)."""
    return subprocess.run([*GCS, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd, env=env())


def run_fcu(*args: str, timeout: float = 20.0) -> subprocess.CompletedProcess:
    """Run ``python -m fcu.app ARGS`` to its end (bad command lines exit at once)."""
    return subprocess.run([PY, "-m", "fcu.app", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=env())


def bridge_popen(*args: str) -> subprocess.Popen:
    """Start ``python -m sim_bridge.bridge ARGS --port 0`` (stdout and stderr piped, text), not
    waiting for it: bad command lines, started side by side."""
    return subprocess.Popen([PY, "-m", "sim_bridge.bridge", *args, "--port", "0"],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env(), cwd=ROOT)


def port_args(ports: list[int]) -> list[str]:
    """gcs sitl's options for the plant and the local gcs and api ports ``ports[0:3]``, with
    free remote ports (no test sends to the real 14550 and 14540 unless it means to)."""
    gcs_remote, api_remote = free_ports(2)
    return ["--plant-port", str(ports[0]), "--gcs-local-port", str(ports[1]),
            "--api-local-port", str(ports[2]), "--gcs-port", str(gcs_remote), "--api-port",
            str(api_remote)]


def fcu_ports(gcs: int, api: int) -> list[str]:
    """fcu's options for the local gcs and api ports, with free remote ports."""
    gcs_remote, api_remote = free_ports(2)
    return ["--gcs-local-port", str(gcs), "--api-local-port", str(api), "--gcs-port",
            str(gcs_remote), "--api-port", str(api_remote)]


# -- the firmware and the plant bridge --------------------------------------------------------
@dataclass
class Fw:
    """A running firmware process."""

    proc: subprocess.Popen
    port: int
    api_port: int
    plant_port: int
    dir: Path
    stderr: Path

    def gcs(self, *args: str, timeout: float = 20.0) -> subprocess.CompletedProcess:
        """Run one gcs command against this firmware."""
        return subprocess.run([*GCS, *args, "--connect", f"127.0.0.1:{self.port}"],
                              capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                              env=env())

    def client(self, **kw) -> VehicleClient:
        return VehicleClient("127.0.0.1", self.port, **kw)

    def heartbeat(self) -> object:
        """The vehicle's current HEARTBEAT (asked for with MAV_CMD_REQUEST_MESSAGE)."""
        with self.client() as c:
            c.command(512, 0.0, timeout=0.5)  # MAV_CMD_REQUEST_MESSAGE(HEARTBEAT)
            c.recv(0.05)
            return c.last_heartbeat or c.wait_heartbeat(3.0)

    def plant_side_port(self) -> int:
        """The local port of the firmware's plant link (from its stderr, once plant state has
        arrived)."""
        return int(re.search(r"\(from 127\.0\.0\.1:(\d+)\)", self.stderr.read_text())[1])


def start_fw(tmp: Path, plant_port: int | None = None, extra: tuple[str, ...] = (),
             stdout: Path | None = None) -> Fw:
    """Start ``python -m fcu.app`` on free ports and wait until it has bound them (its store
    is ``tmp/p.params``, its logs in ``tmp/logs``, its stderr in ``tmp/fcu.stderr``; its stdout
    goes to the file ``stdout`` if given, else nowhere)."""
    tmp.mkdir(parents=True, exist_ok=True)
    port, api = free_port(), free_port()
    plant = plant_port if plant_port is not None else free_port()
    err = tmp / "fcu.stderr"
    with open(err, "wb") as f, open(stdout or os.devnull, "wb") as out:
        proc = subprocess.Popen([PY, "-m", "fcu.app", *fcu_ports(port, api), "--plant",
                                 f"127.0.0.1:{plant}", "--params", str(tmp / STORE),
                                 "--log-dir", str(tmp / "logs"), *extra],
                                stdout=out, stderr=f, cwd=ROOT, env=env())
    fw = Fw(proc, port, api, plant, tmp, err)
    deadline = time.monotonic() + 10.0
    while b"gcs 127.0.0.1:" not in err.read_bytes():
        if proc.poll() is not None or time.monotonic() > deadline:
            stop(proc)
            pytest.fail(f"the firmware did not come up: {err.read_text()}")
        time.sleep(0.02)
    return fw


@contextmanager
def running(tmp: Path, plant_port: int | None = None) -> Iterator[Fw]:
    """A firmware started on ``tmp`` (its store is ``tmp/p.params``), always stopped after."""
    fw = start_fw(tmp, plant_port)
    try:
        yield fw
    finally:
        stop(fw.proc)


def kill9(fw: Fw) -> None:
    """SIGKILL the firmware (no handler, no cleanup, no final save) and reap it."""
    os.kill(fw.proc.pid, signal.SIGKILL)
    fw.proc.wait(timeout=5)
    assert fw.proc.returncode == -signal.SIGKILL


def temporaries(d: Path) -> list[Path]:
    """Temporary files of an atomic write of the store (``.p.params.<random>.tmp``)."""
    return sorted(d.glob(f".{STORE}.*.tmp"))


def store_warnings(fw: Fw) -> list[str]:
    """What the firmware said about its parameter store on start (nothing, when it is sound)."""
    return [ln for ln in fw.stderr.read_text().splitlines()
            if ln.startswith("fcu: ") and ("param" in ln or STORE in ln)
            and not ln.startswith("fcu: sysid")]


def start_bridge(tmp: Path, port: int, *args: str) -> subprocess.Popen:
    """Start ``python -m sim_bridge.bridge paper`` on ``port``; fail if it does not stay up."""
    tmp.mkdir(parents=True, exist_ok=True)
    berr = tmp / "bridge.stderr"
    with open(berr, "wb") as f:
        bridge = subprocess.Popen([PY, "-m", "sim_bridge.bridge", *(args or ("paper",)), "--port",
                                   str(port), "--quiet"], stdout=subprocess.DEVNULL,
                                  stderr=f, cwd=ROOT, env=env())
    time.sleep(0.3)
    if bridge.poll() is not None:
        pytest.fail(f"sim_bridge.bridge exited with {bridge.returncode}: {berr.read_text()}")
    return bridge


@contextmanager
def stack(tmp: Path, bridge_args: tuple[str, ...] = ("paper",),
          fw_args: tuple[str, ...] = ()) -> Iterator[tuple[Fw, subprocess.Popen]]:
    """A bridge and a firmware with plant state arriving; both processes handed out (a test
    may SIGSTOP the bridge: it is continued before it is stopped)."""
    plant_port = free_port()
    bridge = start_bridge(tmp, plant_port, *bridge_args)
    fw = None
    try:
        fw = start_fw(tmp / "fw", plant_port, fw_args)
        with fw.client() as c:
            end = time.monotonic() + 5.0
            while not any(m.get_type() == "LOCAL_POSITION_NED" for m in c.recv(0.1)):
                if time.monotonic() > end:
                    pytest.fail("no plant state reached the firmware within 5 s: "
                                f"{fw.stderr.read_text()[-300:]!r}")
        yield fw, bridge
    finally:
        if fw is not None:
            stop(fw.proc)
        if bridge.poll() is None:
            os.kill(bridge.pid, signal.SIGCONT)  # in case a test left it stopped
        stop(bridge)


@contextmanager
def flying_stack(tmp: Path, bridge_args: tuple[str, ...] = (),
                 fw_args: tuple[str, ...] = ()) -> Iterator[Fw]:
    """A firmware in lockstep with the plant bridge, with plant state already arriving."""
    with stack(tmp, bridge_args, fw_args) as (fw, _):
        yield fw


# -- what a flight leaves ---------------------------------------------------------------------
def maneuver_row(c: VehicleClient, t_min: float, timeout: float = 30.0) -> list[float]:
    """Pump the client until a streamed telemetry row (DEBUG_FLOAT_ARRAY 'maneuver') has its
    maneuver time t (field 0) at ``t_min`` or later; that row."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for m in c.recv(0.05):
            if (m.get_type() == "DEBUG_FLOAT_ARRAY" and m.name.rstrip("\0") == "maneuver"
                    and m.data[0] >= t_min):
                return list(m.data[:21])
    raise AssertionError(f"the maneuver clock never reached {t_min} s")


def onboard_rows(fw: Fw) -> list[tuple[float, ...]]:
    """The rows of the firmware's newest onboard log."""
    logs = sorted((fw.dir / "logs").glob("maneuver_*.bin"))
    assert logs, "no onboard log"
    return read_log(logs[-1])[0]


def last_line(path: Path) -> str:
    """The last line of a text file (a process's exit line in its stderr)."""
    return path.read_text().strip().splitlines()[-1]


def counters(line: str) -> dict[str, int]:
    """The integer ``key=N`` counts of an exit line."""
    return {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)\b(?!\.)", line)}
