"""Helpers that start the real stack's processes for tests: fcu, sim-bridge, on free ports."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

from groundstation.client.vehicle import VehicleClient

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
GCS = [PY, "-m", "groundstation.cli"]


def env() -> dict[str, str]:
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


def stop(proc: subprocess.Popen) -> None:
    """Terminate, wait, kill if needed."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=3)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=3)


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


def start_fw(tmp: Path, plant_port: int | None = None, extra: tuple[str, ...] = ()) -> Fw:
    """Start ``python -m fcu.app`` on free ports and wait until it has bound them."""
    tmp.mkdir(parents=True, exist_ok=True)
    port, api = free_port(), free_port()
    plant = plant_port if plant_port is not None else free_port()
    err = tmp / "fcu.stderr"
    with open(err, "wb") as f:
        proc = subprocess.Popen([PY, "-m", "fcu.app", "--gcs-port", str(port), "--api-port",
                                 str(api), "--plant", f"127.0.0.1:{plant}", "--params",
                                 str(tmp / "p.params"), "--log-dir", str(tmp / "logs"), *extra],
                                stdout=subprocess.DEVNULL, stderr=f, cwd=ROOT, env=env())
    fw = Fw(proc, port, api, plant, tmp, err)
    deadline = time.monotonic() + 10.0
    while b"gcs 127.0.0.1:" not in err.read_bytes():
        if proc.poll() is not None or time.monotonic() > deadline:
            stop(proc)
            pytest.fail(f"the firmware did not come up: {err.read_text()}")
        time.sleep(0.02)
    return fw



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
def flying_stack(tmp: Path, bridge_args: tuple[str, ...] = (),
                 fw_args: tuple[str, ...] = ()) -> Iterator[Fw]:
    """A firmware in lockstep with the plant bridge, with plant state already arriving."""
    plant_port = free_port()
    bridge = start_bridge(tmp, plant_port, *bridge_args)
    f_w: Fw | None = None
    try:
        f_w = start_fw(tmp / "fw", plant_port, fw_args)
        with f_w.client() as c:
            end = time.monotonic() + 5.0
            while time.monotonic() < end:
                if any(m.get_type() == "LOCAL_POSITION_NED" for m in c.recv(0.1)):
                    break
            else:
                pytest.fail("no plant state reached the firmware within 5 s: "
                            f"{f_w.stderr.read_text()[-300:]!r}")
        yield f_w
    finally:
        if f_w is not None:
            stop(f_w.proc)
        stop(bridge)
