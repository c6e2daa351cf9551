"""Benchmark of the SITL stack (issue 3): prints figures, asserts nothing.

    python bench/bench_sitl.py [--seconds S] [--duration S] [--repeats N]

- udp_pingpong_steps_per_s: a bare UDP ping-pong between two Python processes on 127.0.0.1
  (one small datagram each way per step), the machine's bound for a lockstep step;
- lockstep_steps_per_s: the full stack (fcu and sim-bridge processes, MAVLink, control, plant)
  flying the paper scenario in lockstep, counted from the maneuver's simulated time, and its
  ratio to the ping-pong;
- sitl_rtf: the real-time factor of ``gcs sitl paper`` at the default rate (flight phase).
Medians over --repeats runs, measured in one invocation.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import socket
import statistics
import tempfile
import time
from pathlib import Path

PAYLOAD = b"x" * 64


def _echo(port_q: mp.Queue, stop_after: float) -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port_q.put(s.getsockname()[1])
    s.settimeout(stop_after)
    try:
        while True:
            data, addr = s.recvfrom(2048)
            if data == b"stop":
                return
            s.sendto(data, addr)
    except TimeoutError:
        return


def udp_pingpong(seconds: float) -> float:
    """Round trips per second between this process and an echo process."""
    q: mp.Queue = mp.Queue()
    p = mp.Process(target=_echo, args=(q, seconds + 10.0))
    p.start()
    port = q.get(timeout=10)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.connect(("127.0.0.1", port))
    for _ in range(1000):  # warm up
        s.send(PAYLOAD)
        s.recv(2048)
    n = 0
    t0 = time.perf_counter()
    end = t0 + seconds
    while True:
        for _ in range(200):
            s.send(PAYLOAD)
            s.recv(2048)
        n += 200
        if time.perf_counter() >= end:
            break
    rate = n / (time.perf_counter() - t0)
    s.send(b"stop")
    p.join(5)
    return rate


def sitl_flight(duration: float, port_base: int) -> tuple[float, float]:
    """Fly the paper in lockstep for ``duration`` s; return (steps/s, real-time factor)."""
    from groundstation.scenario import load_scenario
    from groundstation.sitl import Ports, fly

    sc = load_scenario("paper")
    with tempfile.TemporaryDirectory() as d:
        res = fly(sc, "paper", Path(d), duration, sc.rate, False,
                  Ports(port_base, port_base + 1, port_base + 2))
    rtf = duration / res["wall"]
    return rtf * sc.rate, rtf


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0, help="ping-pong run length")
    ap.add_argument("--duration", type=float, default=200.0, help="simulated seconds per flight")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    pp = [udp_pingpong(args.seconds) for _ in range(args.repeats)]
    flights = [sitl_flight(args.duration, 26560 + 10 * i) for i in range(args.repeats)]
    steps = [f[0] for f in flights]
    rtf = [f[1] for f in flights]
    ping = statistics.median(pp)
    lock = statistics.median(steps)
    print(f"udp_pingpong_steps_per_s   median {ping:10.0f}  (runs: "
          f"{', '.join(f'{x:.0f}' for x in pp)})")
    print(f"lockstep_steps_per_s       median {lock:10.0f}  (runs: "
          f"{', '.join(f'{x:.0f}' for x in steps)})")
    print(f"lockstep_vs_pingpong       {lock / ping:10.3f}")
    print(f"sitl_rtf (paper, 500 Hz, {args.duration:g} s)  median {statistics.median(rtf):6.1f}x "
          f"(runs: {', '.join(f'{x:.1f}' for x in rtf)})")


if __name__ == "__main__":
    main()
