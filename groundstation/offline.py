"""The ground station's offline commands: no vehicle, no network.

    gcs simulate SCENARIO --out DIR [--duration S] [--rate HZ] [--transient S] [--batch FILE]
    gcs plot LOG [--out DIR] [--mass KG]     Figures 3-6 from a telemetry.csv or a .tlog
    gcs scenarios                            the built-in scenarios
    gcs params [--markdown] [--plant]        the parameter table (or the plant's)
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

from fcu.mavlink.text import c_string
from fcu.platform.argtypes import positive
from groundstation.errors import UsageError
from groundstation.run_options import add_run_options, make_out_dir, run_settings
from sim_bridge.scenario import builtin_names, load_scenario


def cmd_simulate(args: argparse.Namespace) -> int:
    """``gcs simulate``: the closed loop in this process, no network."""
    if args.batch is not None:
        return cmd_simulate_batch(args)
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from groundstation.analysis.outputs import print_summary, write_outputs
    from groundstation.analysis.simulate import run_closed_loop

    sc = load_scenario(args.scenario)  # validates everything before anything is written
    rs = run_settings(args, sc)
    duration, rate, transient, out = rs.duration, rs.rate, rs.transient, make_out_dir(rs.out)

    console = Console(stderr=True)
    t0 = time.perf_counter()
    with Progress(TextColumn("simulating {task.fields[name]}"), BarColumn(),
                  TextColumn("{task.percentage:>5.1f}%"), TimeRemainingColumn(),
                  console=console, transient=True) as bar:
        task = bar.add_task("sim", total=1.0, name=sc.name)
        counts: dict[str, int] = {}
        rows, sat = run_closed_loop(sc, duration, rate,
                                    progress=lambda k, n: bar.update(task, completed=k / n),
                                    saturations=counts)
    wall = time.perf_counter() - t0

    s, bad = write_outputs(out, rows, sc.plant.m, transient,
                           {"scenario": sc.name, "mode": "simulate", "rate_hz": rate,
                            "duration_s": duration, "wall_s": wall, "saturation_flags": sat,
                            "saturations": counts})
    print_summary(s, wall, out)
    saturated = ", ".join(f"{k} {v}" for k, v in counts.items() if v)
    if saturated:
        print(f"saturated steps: {saturated}")
    if bad:
        print(f"gcs: error: the flight diverged: non-finite values in {', '.join(bad)}",
              file=sys.stderr)
        return 1
    return 0


def cmd_simulate_batch(args: argparse.Namespace) -> int:
    """``gcs simulate SCENARIO --batch FILE``: every vehicle of FILE flown together
    (groundstation.campaign.batch_file); DIR/batch.csv."""
    from fcu.platform.atomic import atomic_write_bytes
    from groundstation.campaign import batch_file
    from groundstation.campaign.results import csv_bytes
    from groundstation.campaign.runner import run_tasks

    sc = load_scenario(args.scenario)
    rs = run_settings(args, sc)
    tasks = batch_file.read_tasks(Path(args.batch), args.scenario, args.duration, args.rate)
    if args.transient is not None:
        tasks = [dataclasses.replace(t, transient=args.transient) for t in tasks]
    out = make_out_dir(rs.out)
    t0 = time.perf_counter()
    rows = batch_file.table_rows(run_tasks(tasks))
    wall = time.perf_counter() - t0
    atomic_write_bytes(out / "batch.csv", csv_bytes(rows, batch_file.columns(tasks)))
    lost = [r for r in rows if not r["ok"]]
    steps = len(rows) * (int(round(rs.duration * rs.rate)) + 1)
    print(f"flew {len(rows)} vehicles of {sc.name} for {rs.duration:g} s at {rs.rate:g} Hz in "
          f"{wall:.2f} s wall time ({steps / wall:.0f} vehicle-steps/s): "
          f"{len(rows) - len(lost)} flew the whole duration, {len(lost)} lost")
    for r in lost[:10]:
        print(f"  vehicle {r['vehicle']}: {r['reason']}")
    print(f"outputs in {out}/: batch.csv")
    return 0


def load_log(path: Path) -> dict[str, list[float]]:
    """Telemetry columns from a telemetry.csv, or from a .tlog's DEBUG_FLOAT_ARRAY "maneuver"
    rows (what gcs record and gcs sitl ask the firmware to stream). Raises UsageError."""
    from groundstation.analysis import telemetry

    if not path.exists():
        raise UsageError(f"{path}: no such file")
    if path.suffix == ".csv":
        try:
            return telemetry.read_csv(path)
        except (ValueError, OSError) as e:
            raise UsageError(str(e)) from None
    from pymavlink import mavutil

    try:
        mlog = mavutil.mavlink_connection(str(path), dialect="common")
    except Exception as e:  # noqa: BLE001 - pymavlink raises many kinds on a bad file
        raise UsageError(f"{path}: cannot read as a .tlog: {e}") from None
    rows: dict[float, tuple[float, ...]] = {}
    while True:
        try:
            m = mlog.recv_match(type="DEBUG_FLOAT_ARRAY")
        except Exception:  # noqa: BLE001 - a truncated tail ends the log
            break
        if m is None:
            break
        if c_string(m.name) == "maneuver":
            row = tuple(float(x) for x in m.data[:len(telemetry.COLUMNS)])
            rows[row[0]] = row
    if not rows:
        raise UsageError(f"{path}: no telemetry rows (DEBUG_FLOAT_ARRAY 'maneuver') in it")
    ordered = [rows[t] for t in sorted(rows)]
    return {c: [r[i] for r in ordered] for i, c in enumerate(telemetry.COLUMNS)}


def cmd_plot(args: argparse.Namespace) -> int:
    """``gcs plot LOG``: Figures 3-6 from a telemetry.csv or a .tlog."""
    from groundstation.analysis import figures

    path = Path(args.log)
    cols = load_log(path)
    out = Path(args.out) if args.out else path.parent
    out.mkdir(parents=True, exist_ok=True)
    paths = figures.draw_all(cols, args.mass, out)
    print(f"{len(cols['t'])} rows from {path}: " + ", ".join(str(p) for p in paths))
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    names = builtin_names()
    width = max(len(n) for n in names)
    for name in names:
        sc = load_scenario(name)
        print(f"{name:{width}s} {sc.description}")
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    from fcu import params

    rows = params.PARAMS
    if args.plant:
        from sim_bridge.plant import VEHICLE
        from sim_bridge.wind import WIND

        rows = VEHICLE + WIND
    if args.markdown:
        sys.stdout.write(params.markdown_table(rows))
        return 0
    for p in rows:
        print(f"{p.name:16s} {p.default:<12g} {p.unit:8s} [{p.lo:g}, {p.hi:g}]  {p.meaning}")
    return 0


def add_parsers(sub: Any) -> None:
    """Register the offline commands on an argparse subparsers object."""
    sp = sub.add_parser("simulate", help="fly a scenario in one process (no network)")
    add_run_options(sp)
    sp.add_argument("--batch", metavar="FILE", default=None,
                    help="fly many vehicles at once: a CSV of scenario keys (vehicle.m, "
                    "initial.r.2, controller.c1 ...), one line per vehicle; writes "
                    "DIR/batch.csv (one row of metrics per vehicle)")
    sp.set_defaults(func=cmd_simulate)

    pl = sub.add_parser("plot", help="redraw Figures 3-6 from a telemetry.csv or a .tlog")
    pl.add_argument("log", help="telemetry.csv or flight.tlog")
    pl.add_argument("--out", help="directory for fig3.png .. fig6.png (default: the log's)")
    pl.add_argument("--mass", type=positive("--mass"), default=None,
                    help="the true mass [kg], to draw |k~|^2 in Figure 3")
    pl.set_defaults(func=cmd_plot)

    sc = sub.add_parser("scenarios", help="list the built-in scenarios")
    sc.set_defaults(func=cmd_scenarios)

    pp = sub.add_parser("params", help="print the parameter table")
    pp.add_argument("--markdown", action="store_true", help="as a Markdown table")
    pp.add_argument("--plant", action="store_true",
                    help="the plant's true vehicle and wind (sim-bridge's tables, scenario keys "
                         "vehicle.* and wind.*), not the firmware's parameters")
    pp.set_defaults(func=cmd_params)
