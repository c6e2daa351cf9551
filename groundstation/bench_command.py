"""``gcs bench``: the command over the benchmarks of groundstation.bench (every figure in one
run, printed and optionally written as JSON) and groundstation.scaling (``--scaling``: the
sweeps over the control rate and the number of vehicles). Speed targets are met here, in
figures, never in timed tests.

    gcs bench [--json FILE] [--quick]
    gcs bench --scaling [--out DIR] [--quick]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from groundstation import bench
from groundstation.client.vehicle import ClientError
from groundstation.launcher import ProcessDied
from groundstation.scaling import run_scaling


def cmd_bench(args: argparse.Namespace) -> int:
    """``gcs bench``: every performance figure in one run, or the scaling sweeps."""
    if args.scaling:
        try:
            return run_scaling(Path(args.out), args.quick)
        except (ClientError, ProcessDied, RuntimeError, OSError) as e:
            print(f"gcs: error: bench --scaling: {e}", file=sys.stderr)
            return 1
    plan = bench.QUICK if args.quick else bench.FULL
    t0 = time.perf_counter()
    try:
        doc, detail = bench.run(plan)
    except (ClientError, ProcessDied, RuntimeError, OSError) as e:
        print(f"gcs: error: bench: {e}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t0
    bench.print_table(doc, detail, wall)
    if args.json:
        from fcu.platform.atomic import atomic_write_bytes

        atomic_write_bytes(Path(args.json), (json.dumps(doc, indent=2) + "\n").encode())
        bench._log(f"wrote {args.json}")
    return 0


def add_parser(sub) -> None:
    """Register ``gcs bench`` on the ``gcs`` subparsers."""
    bp = sub.add_parser("bench", help="measure every performance figure in one run")
    bp.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    bp.add_argument("--quick", action="store_true",
                    help="short runs (20 s simulate and flights, 10 s per real-time rate)")
    bp.add_argument("--scaling", action="store_true",
                    help="instead: sweep the control rate (100-2000 Hz) and the number of "
                         "vehicles (1-8); writes scaling.md, .png and .json into --out")
    bp.add_argument("--out", default="out/scaling", metavar="DIR",
                    help="--scaling: output directory (default out/scaling; the committed "
                         "figures are docs/scaling.*)")
    bp.set_defaults(func=cmd_bench)


def main(argv: list[str] | None = None) -> int:
    """``python -m groundstation.bench_command`` (the same as ``gcs bench``)."""
    ap = argparse.ArgumentParser(prog="gcs bench")
    sub = ap.add_subparsers(dest="command")
    add_parser(sub)
    args = ap.parse_args(["bench", *(argv if argv is not None else sys.argv[1:])])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
