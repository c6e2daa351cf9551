"""``gcs``: the ground-station command line.

    gcs simulate SCENARIO --out DIR [--duration S] [--rate HZ] [--transient S]
    gcs scenarios            list the built-in scenarios
    gcs params [--markdown]  print the parameter table

Exit codes: 0 success, 2 bad input (the message names what is wrong; nothing is written),
1 a run that failed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from groundstation.scenario import ScenarioError, builtin_names, load_scenario

EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """A command-line value is unusable."""


def _positive(name: str):
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(x) or x <= 0.0:
            raise argparse.ArgumentTypeError(f"{name} must be a positive number, got {text!r}")
        return x

    return parse


def _nonnegative(name: str):
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(x) or x < 0.0:
            raise argparse.ArgumentTypeError(f"{name} must be >= 0, got {text!r}")
        return x

    return parse


def print_summary(s: dict, wall: float, out: Path, stream=sys.stdout) -> None:
    """The short stdout summary shared by ``simulate`` and ``sitl``."""
    m_true = s.get("m_true")
    mt = f" (true {m_true:g} kg)" if m_true is not None else ""
    lines = [
        f"flew {s['t_end']:g} s in {wall:.2f} s wall time, real-time factor "
        f"{s['t_end'] / wall if wall > 0 else float('inf'):.1f}x",
        f"final m_hat           {s['m_hat_final']:.4f} kg{mt}",
        f"after t >= {s['transient']:g} s:",
        f"  position error |r - r_d|     rms {s['pos_err_rms']:.4g} m, max {s['pos_err_max']:.4g} m"
        f", final |r~|^2 {s['pos_err_sq_final']:.4g} m^2",
        f"  attitude error |eta - eta_d| rms {s['att_err_rms']:.4g} rad, max "
        f"{s['att_err_max']:.4g} rad",
        f"  speed error |rho_dot - v_s|  max {s['speed_err_max']:.4g} 1/s",
        f"outputs in {out}/: telemetry.csv, fig3.png .. fig6.png, summary.json",
    ]
    print("\n".join(lines), file=stream)


def cmd_simulate(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from groundstation import figures, telemetry
    from groundstation.simulate import run_closed_loop

    sc = load_scenario(args.scenario)  # validates everything before anything is written
    duration = args.duration if args.duration is not None else sc.duration
    rate = args.rate if args.rate is not None else sc.rate
    if rate * duration < 1.0:
        raise UsageError(f"--duration {duration:g} at --rate {rate:g} is less than one step")
    transient = args.transient if args.transient is not None else min(50.0, duration / 4.0)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory")

    console = Console(stderr=True)
    t0 = time.perf_counter()
    with Progress(TextColumn("simulating {task.fields[name]}"), BarColumn(),
                  TextColumn("{task.percentage:>5.1f}%"), TimeRemainingColumn(),
                  console=console, transient=True) as bar:
        task = bar.add_task("sim", total=1.0, name=sc.name)
        rows, sat = run_closed_loop(sc, duration, rate,
                                    progress=lambda k, n: bar.update(task, completed=k / n))
    wall = time.perf_counter() - t0

    cols = {c: [r[i] for r in rows] for i, c in enumerate(telemetry.COLUMNS)}
    bad = [c for c, v in cols.items() if not all(math.isfinite(x) for x in v)]
    s = telemetry.summary(cols, sc.plant.m, transient)
    s.update({"scenario": sc.name, "rate_hz": rate, "duration_s": duration, "wall_s": wall,
              "saturation_flags": sat, "rows": len(rows)})
    out.mkdir(parents=True, exist_ok=True)
    telemetry.write_csv(out / "telemetry.csv", rows)
    figures.draw_all(cols, sc.plant.m, out)
    telemetry.atomic_write_bytes(out / "summary.json",
                                 (json.dumps(s, indent=2, sort_keys=True) + "\n").encode())
    print_summary(s, wall, out)
    if bad:
        print(f"gcs: error: the flight diverged: non-finite values in {', '.join(bad)}",
              file=sys.stderr)
        return 1
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    for name in builtin_names():
        sc = load_scenario(name)
        print(f"{name:12s} {sc.description}")
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    from fcu import params

    if args.markdown:
        sys.stdout.write(params.markdown_table())
        return 0
    for p in params.PARAMS:
        print(f"{p.name:16s} {p.default:<12g} {p.unit:8s} [{p.lo:g}, {p.hi:g}]  {p.meaning}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gcs", description="maneuver-sitl ground station")
    sub = ap.add_subparsers(dest="command", required=True)

    sp = sub.add_parser("simulate", help="fly a scenario in one process (no network)")
    sp.add_argument("scenario", help="built-in scenario name (e.g. paper) or a .toml file")
    sp.add_argument("--out", required=True, help="output directory")
    sp.add_argument("--duration", type=_positive("--duration"), help="seconds (default: "
                    "the scenario's run.duration)")
    sp.add_argument("--rate", type=_positive("--rate"), help="control rate in Hz (default: the "
                    "scenario's run.rate, 500 Hz for paper)")
    sp.add_argument("--transient", type=_nonnegative("--transient"),
                    help="seconds excluded from the error summary (default min(50, duration/4))")
    sp.set_defaults(func=cmd_simulate)

    sc = sub.add_parser("scenarios", help="list the built-in scenarios")
    sc.set_defaults(func=cmd_scenarios)

    pp = sub.add_parser("params", help="print the parameter table")
    pp.add_argument("--markdown", action="store_true", help="as a Markdown table")
    pp.set_defaults(func=cmd_params)
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (ScenarioError, UsageError) as e:
        print(f"gcs: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("gcs: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
