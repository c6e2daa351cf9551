"""Benchmark of the control core (issue 2): prints figures, asserts nothing.

    python bench/bench_core.py [--duration S] [--repeats N]

A thin wrapper around groundstation.bench (``gcs bench`` measures these and everything else):

- simulate_rtf: in-process real-time factor of the paper scenario at its default rate,
  median over repeats;
- control_step_us: one call of fcu.control.step at every step of the paper's closed loop,
  median and p99.
"""

from __future__ import annotations

import argparse
import statistics

from groundstation.bench import control_step_us, simulate_rtf


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=200.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    rtfs = simulate_rtf(args.duration, args.repeats)
    step = control_step_us(args.duration)
    print(f"scenario paper, default rate, duration {args.duration:g} s, repeats {args.repeats}")
    print(f"simulate_rtf          median {statistics.median(rtfs):8.1f} x real time "
          f"(runs: {', '.join(f'{x:.1f}' for x in rtfs)})")
    print(f"control_step_us       median {step['median']:8.2f} us, p99 {step['p99']:.2f} us")


if __name__ == "__main__":
    main()
