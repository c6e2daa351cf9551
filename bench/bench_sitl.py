"""Benchmark of the SITL stack (issue 3): prints figures, asserts nothing.

    python bench/bench_sitl.py [--seconds S] [--duration S] [--repeats N]

A thin wrapper around groundstation.bench (``gcs bench`` measures these and everything else):

- udp_pingpong_steps_per_s: a bare UDP ping-pong between two Python processes on 127.0.0.1
  (one small datagram each way per step), both on one CPU as ``gcs sitl`` pins a lockstep
  pair: the machine's bound for a lockstep step;
- lockstep_steps_per_s: the full stack (fcu and sim-bridge processes, MAVLink, control, plant)
  flying the paper scenario in lockstep, counted from the maneuver's simulated time, and its
  ratio to the ping-pong;
- sitl_rtf: the real-time factor of ``gcs sitl paper`` at the default rate (flight phase).
Medians over --repeats runs, measured in one invocation, on free ports.
"""

from __future__ import annotations

import argparse
import statistics

from groundstation.bench import sitl_flight, udp_pingpong
from groundstation.sitl import lockstep_cpu


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0, help="ping-pong run length")
    ap.add_argument("--duration", type=float, default=200.0, help="simulated seconds per flight")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    pp = [udp_pingpong(args.seconds, lockstep_cpu(0)) for _ in range(args.repeats)]
    flights = [sitl_flight(args.duration) for _ in range(args.repeats)]
    steps = [f[0] for f in flights]
    rtf = [f[1] for f in flights]
    ping = statistics.median(pp)
    lock = statistics.median(steps)
    print(f"udp_pingpong_steps_per_s   median {ping:10.0f}  (runs: "
          f"{', '.join(f'{x:.0f}' for x in pp)})")
    print(f"lockstep_steps_per_s       median {lock:10.0f}  (runs: "
          f"{', '.join(f'{x:.0f}' for x in steps)})")
    print(f"lockstep_vs_pingpong       {lock / ping:10.3f}")
    print(f"sitl_rtf (paper, default rate, {args.duration:g} s)  median "
          f"{statistics.median(rtf):6.1f}x (runs: {', '.join(f'{x:.1f}' for x in rtf)})")


if __name__ == "__main__":
    main()
