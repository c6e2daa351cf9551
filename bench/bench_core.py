"""Benchmark of the control core (issue 2): prints figures, asserts nothing.

    python bench/bench_core.py [--duration S] [--repeats N]

- simulate_rtf: in-process real-time factor of the paper scenario at its default rate
  (controller + plant + telemetry rows, no files), median over repeats;
- control_step_us: one call of fcu.control.step on the paper's state trajectory, median and p99.
"""

from __future__ import annotations

import argparse
import statistics
import time

from fcu.control import Measurement, step
from fcu.params import controller_config
from groundstation.scenario import load_scenario
from groundstation.simulate import run_closed_loop


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=200.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    sc = load_scenario("paper")

    rtfs = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        rows, _ = run_closed_loop(sc, args.duration, sc.rate)
        rtfs.append(args.duration / (time.perf_counter() - t0))

    cfg = controller_config(sc.params)
    from fcu.control import initial_state

    st = initial_state(sc.params["MAN_KHAT0"])
    meas = [Measurement(r[1:4], (0.0, 0.0, 0.0), r[7:10], (0.0, 0.0, 0.0)) for r in rows[::50]]
    dt = 1.0 / sc.rate
    samples = []
    clock = time.perf_counter_ns
    for k, m in enumerate(meas * 3):
        t = k * dt
        a = clock()
        st, _ = step(cfg, st, m, t, dt)
        samples.append((clock() - a) / 1000.0)
    samples.sort()
    p99 = samples[int(0.99 * (len(samples) - 1))]
    print(f"scenario paper, rate {sc.rate:g} Hz, duration {args.duration:g} s, "
          f"repeats {args.repeats}")
    print(f"simulate_rtf          median {statistics.median(rtfs):8.1f} x real time "
          f"(runs: {', '.join(f'{x:.1f}' for x in rtfs)})")
    print(f"control_step_us       median {statistics.median(samples):8.2f} us, p99 {p99:.2f} us "
          f"({len(samples)} steps)")


if __name__ == "__main__":
    main()
