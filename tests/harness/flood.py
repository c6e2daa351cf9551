"""A UDP flooder, run as its own process by tests/e2e/test_flood.py:

    python -m tests.harness.flood RATE SECONDS PORT [PORT ...]

Sends RATE datagrams per second in all (round-robin over the ports of 127.0.0.1) for SECONDS
of wall time: garbage (random bytes, truncated frames, bad CRCs, wrong lengths, unknown message
ids, MAVLink 1 frames) and valid but unsolicited MAVLink 2 messages (HEARTBEAT, ATTITUDE,
ODOMETRY from a stranger, COMMAND_ACK, PARAM_VALUE, MISSION_ACK: nothing the firmware answers).
Prints ``sent N in S s`` on stdout at the end."""

from __future__ import annotations

import random
import socket
import sys
import time

from pymavlink.dialects.v20 import common as M

from tests.harness.garbage import garbage


def datagrams(seed: int = 1) -> list[bytes]:
    """A fixed mix of hostile and unsolicited datagrams (half garbage, half valid)."""
    rng = random.Random(seed)
    mav = M.MAVLink(None, srcSystem=200, srcComponent=7)
    valid = [
        M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
        M.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0),
        M.MAVLink_odometry_message(123, 1, 1, 5.0, 5.0, -5.0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0,
                                   [0.0] * 21, [0.0] * 21, 0, 0, 0),
        M.MAVLink_command_ack_message(400, 0, 0, 0, 1, 1),
        M.MAVLink_param_value_message(b"MAN_C1", 1.0, 9, 100, 1),
        M.MAVLink_mission_ack_message(1, 1, 0, 0),
    ]
    out: list[bytes] = []
    for _ in range(20):
        for msg in valid:
            good = msg.pack(mav)
            for bad in garbage(rng, good):  # every hostile datagram follows a valid one
                out += [good, bad]
    return out


def main(argv: list[str]) -> int:
    rate, seconds = float(argv[0]), float(argv[1])
    ports = [int(p) for p in argv[2:]]
    data = datagrams()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    burst = max(1, int(rate / 1000))  # datagrams per millisecond
    sent, i = 0, 0
    t0 = time.monotonic()
    end = t0 + seconds
    while (now := time.monotonic()) < end:
        due = int((now - t0) * rate)
        n = min(due - sent, burst * 4, 1000)
        for _ in range(n):
            try:
                sock.sendto(data[i % len(data)], ("127.0.0.1", ports[i % len(ports)]))
            except OSError:
                pass
            i += 1
        sent += max(n, 0)
        if n <= 0:
            time.sleep(0.0005)
    print(f"sent {sent} in {time.monotonic() - t0:.3f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
