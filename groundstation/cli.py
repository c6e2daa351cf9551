"""``gcs``: the ground-station command line.

    gcs simulate SCENARIO --out DIR [--duration S] [--rate HZ] [--transient S]
    gcs scenarios            list the built-in scenarios
    gcs params [--markdown]  print the parameter table
    gcs bench [--json FILE] [--quick]  every performance figure in one run

Exit codes: 0 success, 2 bad input (the message names what is wrong; nothing is written),
1 a run that failed.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fcu.platform.argtypes import int_range
from fcu.platform.argtypes import nonnegative as _nonnegative
from fcu.platform.argtypes import positive as _positive
from groundstation.client.vehicle import ClientError
from sim_bridge.scenario import ScenarioError, builtin_names, load_scenario

EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """A command-line value is unusable."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``gcs CMD: error: argument --X: ...`` and exit 2 (the
    usage is for --help, not for every mistake)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def cmd_simulate(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from groundstation.analysis.outputs import print_summary, write_outputs
    from groundstation.analysis.simulate import run_closed_loop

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

    s, bad = write_outputs(out, rows, sc.plant.m, transient,
                           {"scenario": sc.name, "mode": "simulate", "rate_hz": rate,
                            "duration_s": duration, "wall_s": wall, "saturation_flags": sat})
    print_summary(s, wall, out)
    if bad:
        print(f"gcs: error: the flight diverged: non-finite values in {', '.join(bad)}",
              file=sys.stderr)
        return 1
    return 0


def cmd_sitl(args: argparse.Namespace) -> int:
    import threading

    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from groundstation.analysis.outputs import print_summary, write_outputs
    from groundstation.sitl import (
        MAX_VEHICLES,
        Cancelled,
        Ports,
        StackOptions,
        fly,
        lockstep_cpu,
    )

    sc = load_scenario(args.scenario)  # validates everything before anything starts
    duration = args.duration if args.duration is not None else sc.duration
    rate = args.rate if args.rate is not None else sc.rate
    if rate * duration < 1.0:
        raise UsageError(f"--duration {duration:g} at --rate {rate:g} is less than one step")
    n = args.vehicles
    if not 1 <= n <= MAX_VEHICLES:
        raise UsageError(f"--vehicles must be within [1, {MAX_VEHICLES}], got {n}")
    transient = args.transient if args.transient is not None else min(50.0, duration / 4.0)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory")
    if args.signing_key is not None:  # a bad key file is bad input: nothing starts
        from groundstation.commands import signing_key_from

        signing_key_from(args.signing_key)
    base = Ports(args.plant_port, args.gcs_port, args.api_port)
    options = StackOptions(args.loss, args.dup, args.reorder, args.delay, args.fault_seed,
                           args.resend_timeout, args.plant_timeout, args.gcs_timeout,
                           args.gcs_loss_action, args.rt_priority)
    vehicles = [(i + 1, base.instance(i), out if n == 1 else out / f"vehicle{i + 1}")
                for i in range(n)]
    console = Console(stderr=True)
    cancel = threading.Event()
    results: dict[int, dict] = {}
    errors: dict[int, str] = {}
    t0 = time.perf_counter()
    with Progress(TextColumn("flying {task.fields[name]} (sitl)"), BarColumn(),
                  TextColumn("{task.percentage:>5.1f}%"), TimeRemainingColumn(),
                  console=console, transient=True) as bar:

        done = {sysid: threading.Event() for sysid, _, _ in vehicles}

        def worker(sysid: int, ports: Ports, vout: Path) -> None:
            task = bar.add_task("sitl", total=1.0, name=f"{sc.name} #{sysid}" if n > 1
                                else sc.name)
            try:
                results[sysid] = fly(sc, args.scenario, vout, duration, rate, args.realtime,
                                     ports, progress=lambda t, T: bar.update(task,
                                                                             completed=t / T),
                                     sysid=sysid, cancel=cancel,
                                     signing_key_file=args.signing_key, options=options,
                                     cpu=None if args.realtime or args.no_pin
                                     else lockstep_cpu(sysid - 1))
            except Cancelled:
                errors[sysid] = "cancelled"
            except Exception as e:  # noqa: BLE001 - reported per vehicle below
                errors[sysid] = str(e) or type(e).__name__
                cancel.set()  # one vehicle failing ends the run for all
            finally:
                done[sysid].set()

        # Not daemon threads, and no Thread.join in the wait: a Ctrl-C that interrupts
        # join() can make a running thread look finished (CPython), and a daemon thread
        # killed at exit would skip the cleanup that stops its processes.
        threads = [threading.Thread(target=worker, args=v) for v in vehicles]
        for th in threads:
            th.start()
        try:
            for ev in done.values():
                while not ev.wait(0.1):
                    pass
        except KeyboardInterrupt:
            cancel.set()
            for ev in done.values():
                ev.wait(30)
            raise
    total = time.perf_counter() - t0
    failed = {k: v for k, v in errors.items() if v != "cancelled"}
    if failed:
        for sysid, msg in sorted(failed.items()):
            who = f"vehicle {sysid}: " if n > 1 else ""
            print(f"gcs: error: {who}{msg}", file=sys.stderr)
        return 1
    code = 0
    for sysid, ports, vout in vehicles:
        res = results[sysid]
        s, bad = write_outputs(vout, res["rows"], sc.plant.m, transient,
                               {"scenario": sc.name, "mode": "realtime" if args.realtime
                                else "lockstep", "rate_hz": rate, "duration_s": duration,
                                "wall_s": res["wall"], "wall_total_s": total, "sysid": sysid,
                                "ports": vars(ports), "params_uploaded": res["changed"]})
        if n > 1:
            print(f"== vehicle {sysid} (gcs port {ports.gcs}, api port {ports.api}, plant "
                  f"port {ports.plant})")
        print_summary(s, res["wall"], vout,
                      extra_files=", flight.tlog, fcu.log, sim-bridge.log")
        print(f"sitl: uploaded {res['changed']} parameters; real-time factor of the flight "
              f"{duration / res['wall']:.1f}x ({total:.1f} s in all)")
        if options.faults:  # what the bridge injected and the firmware counted
            print(f"sitl: {res['bridge_exit']}")
            print(f"sitl: {res['fcu_exit']}")
        if bad:
            print(f"gcs: error: the flight diverged: non-finite values in {', '.join(bad)}",
                  file=sys.stderr)
            code = 1
    return code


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
        if m.name.rstrip("\0") == "maneuver":
            row = tuple(float(x) for x in m.data[:len(telemetry.COLUMNS)])
            rows[row[0]] = row
    if not rows:
        raise UsageError(f"{path}: no telemetry rows (DEBUG_FLOAT_ARRAY 'maneuver') in it")
    ordered = [rows[t] for t in sorted(rows)]
    return {c: [r[i] for r in ordered] for i, c in enumerate(telemetry.COLUMNS)}


def cmd_plot(args: argparse.Namespace) -> int:
    from groundstation.analysis import figures

    path = Path(args.log)
    cols = load_log(path)
    out = Path(args.out) if args.out else path.parent
    out.mkdir(parents=True, exist_ok=True)
    paths = figures.draw_all(cols, args.mass, out)
    print(f"{len(cols['t'])} rows from {path}: " + ", ".join(str(p) for p in paths))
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
    ap = _Parser(prog="gcs", description="maneuver-sitl ground station")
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

    st = sub.add_parser("sitl", help="fly a scenario through fcu and sim-bridge processes")
    st.add_argument("scenario", help="built-in scenario name (e.g. paper) or a .toml file")
    st.add_argument("--out", required=True, help="output directory")
    st.add_argument("--duration", type=_positive("--duration"), help="maneuver seconds")
    st.add_argument("--rate", type=_positive("--rate"), help="control rate in Hz")
    st.add_argument("--realtime", action="store_true", help="real-time clocks, not lockstep")
    st.add_argument("--transient", type=_nonnegative("--transient"),
                    help="seconds excluded from the error summary (default min(50, duration/4))")
    st.add_argument("--no-pin", action="store_true",
                    help="lockstep: do not pin each vehicle's fcu and sim-bridge to one CPU "
                         "(pinned by default: vehicle i on CPU i mod the CPU count)")
    st.add_argument("--vehicles", type=int, default=1, help="fly N firmware-plant pairs at "
                    "once: system ids 1..N, every port + (sysid - 1); outputs in DIR/vehicleN")
    st.add_argument("--plant-port", type=int, default=4560, help="sim-bridge UDP port")
    st.add_argument("--gcs-port", type=int, default=14550, help="firmware ground-station port")
    st.add_argument("--api-port", type=int, default=14540, help="firmware API port")
    st.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                    help="MAVLink 2 signing key file: the firmware requires signed writes and "
                    "commands, this ground station signs with it")
    from fcu.app import add_failsafe_options
    from sim_bridge.bridge import add_fault_options

    add_fault_options(st)  # passed to sim-bridge, parsed by the same value types
    st.add_argument("--resend-timeout", type=_positive("--resend-timeout"), default=0.05,
                    metavar="S", help="sim-bridge: lockstep resend after S wall seconds "
                    "without a reply (default 0.05)")
    fs = st.add_argument_group("firmware failsafes (passed to fcu; see docs/faults.md)")
    add_failsafe_options(fs)
    st.add_argument("--rt-priority", type=int_range("--rt-priority", 0, 99), default=0,
                    metavar="P", help="--realtime: run fcu and sim-bridge at SCHED_FIFO "
                    "priority P where the OS allows it (default 0 = normal)")
    st.set_defaults(func=cmd_sitl)

    pl = sub.add_parser("plot", help="redraw Figures 3-6 from a telemetry.csv or a .tlog")
    pl.add_argument("log", help="telemetry.csv or flight.tlog")
    pl.add_argument("--out", help="directory for fig3.png .. fig6.png (default: the log's)")
    pl.add_argument("--mass", type=_positive("--mass"), default=None,
                    help="the true mass [kg], to draw |k~|^2 in Figure 3")
    pl.set_defaults(func=cmd_plot)

    sc = sub.add_parser("scenarios", help="list the built-in scenarios")
    sc.set_defaults(func=cmd_scenarios)

    pp = sub.add_parser("params", help="print the parameter table")
    pp.add_argument("--markdown", action="store_true", help="as a Markdown table")
    pp.set_defaults(func=cmd_params)

    from groundstation.bench import add_parser as add_bench_parser
    from groundstation.commands import add_parsers

    add_parsers(sub)
    add_bench_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (ScenarioError, UsageError) as e:
        print(f"gcs: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ClientError as e:
        print(f"gcs: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("gcs: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
