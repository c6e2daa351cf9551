"""Running the clients PX4 users reach for against a served vehicle (tests/e2e/test_px4_clients.py,
tests/e2e/test_mavsdk_flights.py):

- ``serve(out)``: ``gcs sitl ground --realtime --serve`` on PX4 SITL's ports (the vehicle sends
  to 14550 and 14540), ended with Ctrl-C as a user ends it; its outputs stay in ``out/run``;
- ``run_mavsdk(script, done)``: a MAVSDK-Python script, unchanged, in its own session until
  what it printed satisfies ``done`` or it ends; it and its mavsdk_server are stopped and 14540
  is free again afterwards.
"""

from __future__ import annotations

import os
import re
import select
import signal
import socket
import subprocess
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from tests.harness.stack import GCS, PY, ROOT, env, free_ports, stop, wait_for

EXAMPLES = ROOT / "tests" / "third_party" / "mavsdk-python-examples"
HARNESS = ROOT / "tests" / "harness"
QGC_PORT, MAVSDK_PORT = 14550, 14540  # where PX4 SITL's instance 0 sends
HOME_LAT, HOME_LON = 47.397742, 8.545594  # HOME_LAT_E7 / HOME_LON_E7 defaults [deg]


def port_free(port: int) -> bool:
    """UDP ``port`` can be bound on all interfaces (no client holds it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


@dataclass
class Served:
    """``gcs sitl ground --realtime --serve`` running; ``gcs`` is its firmware's local port;
    ``log`` what gcs printed, once it ended."""

    proc: subprocess.Popen
    gcs: int
    out: Path
    log: list[str] = field(default_factory=list)

    def gcs_cmd(self, *args: str, timeout: float = 20.0) -> subprocess.CompletedProcess:
        return subprocess.run([*GCS, *args, "--connect", f"127.0.0.1:{self.gcs}"],
                              capture_output=True, text=True, timeout=timeout, env=env())


@contextmanager
def serve(out: Path, *extra: str) -> Iterator[Served]:
    """Serve the ground scenario (``extra``: more ``gcs sitl`` options) until the block ends,
    then Ctrl-C it and check that it ended cleanly (exit 0, its closing lines)."""
    busy = [p for p in (QGC_PORT, MAVSDK_PORT) if not port_free(p)]
    if busy:
        raise AssertionError(f"UDP port(s) {busy} are held by another program on this machine; "
                             "these tests listen there as QGroundControl and MAVSDK do")
    out.mkdir(parents=True, exist_ok=True)
    plant, gcs, api = free_ports(3)
    err = open(out / "gcs.err", "w")
    proc = subprocess.Popen(
        [*GCS, "sitl", "ground", "--realtime", "--serve", "--out", str(out / "run"),
         "--plant-port", str(plant), "--gcs-local-port", str(gcs), "--api-local-port", str(api),
         *extra],
        stdout=subprocess.PIPE, stderr=err, text=True, env=env())
    served = Served(proc, gcs, out)
    try:
        up = wait_for(lambda: "gcs: serving" in (out / "gcs.err").read_text()
                      or proc.poll() is not None, timeout=60.0, step=0.1)
        assert up and proc.poll() is None, (out / "gcs.err").read_text()
        yield served
    finally:
        proc.send_signal(signal.SIGINT)  # Ctrl-C: the served flight ends as the user ends it
        try:
            rc = proc.wait(timeout=30.0)
        finally:
            stop(proc)
            err.close()
    text = (out / "gcs.err").read_text() + (proc.stdout.read() if proc.stdout else "")
    served.log.append(text)
    assert rc == 0, text
    assert "served ground" in text or "flew " in text, text  # nothing flown, or a flight


def run_mavsdk(script: Path, done: Callable[[str], bool], timeout: float = 60.0,
               *args: str) -> str:
    """Run a MAVSDK-Python script unchanged (its own session, unbuffered output) until ``done``
    holds for what it printed, or it ends, or ``timeout`` s; then stop it and its
    mavsdk_server (SIGINT, SIGKILL) and wait until 14540 is free again. What it printed."""
    e = env()
    e["PYTHONUNBUFFERED"] = "1"
    proc = subprocess.Popen([PY, str(script), *args], cwd=script.parent,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=e,
                            start_new_session=True)
    text = b""
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline and not done(text.decode(errors="replace")):
            ready, _, _ = select.select([proc.stdout], [], [], 0.2)
            if ready:
                chunk = os.read(proc.stdout.fileno(), 65536)
                if not chunk:  # it ended
                    break
                text += chunk
    finally:
        for sig in (signal.SIGINT, signal.SIGKILL):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(timeout=5.0)
                break
            except subprocess.TimeoutExpired:
                continue
        proc.wait(timeout=5.0)
        assert wait_for(lambda: port_free(MAVSDK_PORT), timeout=10.0), \
            "mavsdk_server still holds 14540"
    return text.decode(errors="replace")


def printed_all(*patterns: str) -> Callable[[str], bool]:
    """``done`` for run_mavsdk: every regular expression has matched what it printed."""
    return lambda text: all(re.search(p, text) for p in patterns)
