"""PX4 SITL's port convention on a real firmware process (issue 12): each link sends HEARTBEAT
and telemetry from its local port to its remote port from boot, without being asked; a remote
port of 0 sends nowhere; the numbering of instance i (a pure function) as PX4 has it."""

from __future__ import annotations

import socket
import subprocess
import time

from pymavlink.dialects.v20 import common as M

from fcu.modules.gcs.links import px4_endpoints
from tests.harness.stack import PY, ROOT, env, free_ports, stop, wait_for


def test_px4_numbering() -> None:
    for i in (0, 1, 7):
        gcs, api = px4_endpoints(i)
        assert gcs.local == ("127.0.0.1", 18570 + i) and gcs.remote == ("127.0.0.1", 14550)
        assert api.local == ("127.0.0.1", 14580 + i) and api.remote == ("127.0.0.1", 14540 + i)


def _heartbeats(sock: socket.socket, timeout: float) -> list[tuple[int, int]]:
    """(source port, system id) of the first HEARTBEAT heard on ``sock`` within ``timeout``
    s, or nothing."""
    mav = M.MAVLink(None)
    mav.robust_parsing = True
    heard = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        sock.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            data, addr = sock.recvfrom(65536)
        except TimeoutError:
            break
        for m in mav.parse_buffer(data) or []:
            if m.get_type() == "HEARTBEAT":
                return [(addr[1], m.get_srcSystem())]
    return heard


def _fcu(tmp, *args: str) -> tuple[subprocess.Popen, object]:
    err = open(tmp / "fcu.stderr", "wb")
    proc = subprocess.Popen([PY, "-m", "fcu.app", "--params", str(tmp / "p.params"),
                             "--log-dir", str(tmp / "logs"), *args],
                            stdout=subprocess.DEVNULL, stderr=err, cwd=ROOT, env=env())
    return proc, err


def test_links_send_to_their_remote_ports_unasked(tmp_path) -> None:
    listeners = []
    for _ in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        listeners.append(s)
    gcs_remote, api_remote = (s.getsockname()[1] for s in listeners)
    gcs_local, api_local, plant = free_ports(3)
    proc, err = _fcu(tmp_path, "--sysid", "2", "--plant", f"127.0.0.1:{plant}",
                     "--gcs-local-port", str(gcs_local), "--api-local-port", str(api_local),
                     "--gcs-port", str(gcs_remote), "--api-port", str(api_remote))
    try:
        assert _heartbeats(listeners[0], 3.0)[:1] == [(gcs_local, 2)]  # sent from the local port
        assert _heartbeats(listeners[1], 3.0)[:1] == [(api_local, 2)]
    finally:
        stop(proc)
        err.close()
        for s in listeners:
            s.close()


def test_remote_port_0_sends_nowhere(tmp_path) -> None:
    gcs_local, api_local, plant = free_ports(3)
    proc, err = _fcu(tmp_path, "--plant", f"127.0.0.1:{plant}", "--gcs-local-port",
                     str(gcs_local), "--api-local-port", str(api_local), "--gcs-port", "0",
                     "--api-port", "0")
    log = tmp_path / "fcu.stderr"
    try:
        assert wait_for(lambda: b"gcs 127.0.0.1:" in log.read_bytes(), timeout=10.0), \
            log.read_text()
        # still answers whoever talks to its local port
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            mav = M.MAVLink(None, 255, 190)
            s.sendto(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav),
                     ("127.0.0.1", gcs_local))
            assert _heartbeats(s, 3.0)[:1] == [(gcs_local, 1)]
    finally:
        stop(proc)
        err.close()
    text = log.read_text()
    assert "->" not in text.split("gcs 127.0.0.1:", 1)[1].splitlines()[0], text
