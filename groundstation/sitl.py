"""``gcs sitl``: the whole stack, as PX4 SITL runs it — firmware and plant as separate OS
processes talking MAVLink over UDP on 127.0.0.1, driven by this ground station.

Sequence: validate the scenario (nothing starts on bad input); start ``sim-bridge`` and ``fcu``
(each in its own process group, stderr to DIR/sim-bridge.log and DIR/fcu.log); wait for the
vehicle's heartbeat; upload the scenario through the parameter protocol, checking every echo;
arm; start the maneuver; record the ground-station link into DIR/flight.tlog until the
firmware's maneuver clock passes the duration; disarm; stop both processes; then write the same
outputs as ``gcs simulate`` from the firmware's onboard log (every control step, exactly what
the firmware computed), truncated at t = duration.

A scenario with ``[run] simulator = "rotorpy"`` flies in RotorPy instead of sim-bridge: the plant
process is sim_bridge.rotorpy_runner (RotorPy's PX4Multirotor, DIR/rotorpy.log, its own state in
DIR/rotorpy_state.csv) and the firmware runs ``--plant-api px4`` (PX4's simulator API over TCP,
lockstep, unpinned). ``[run] end = "land"`` lands (MAV_CMD_NAV_LAND) after the duration instead
of disarming in the air, and the outputs keep the landing.

Faults and failsafes (docs/faults.md): ``StackOptions`` carries the bridge's link-fault options
(--loss, --dup, --reorder, --delay MS, --fault-seed, --resend-timeout) and the firmware's
--plant-timeout, --gcs-timeout, --gcs-loss-action to the processes; only values that differ
from the processes' defaults are passed, so a default flight starts exactly the same commands.
After the flight the bridge's and the firmware's exit lines (what was injected, what was
counted) are returned with the result.

Signing: with ``signing_key_file`` the firmware is started with ``--signing-key FILE`` (it then
refuses unsigned parameter writes, commands and mission uploads) and this ground station signs
everything it sends with the same key.

Clean shutdown always: on success, on Ctrl-C, and when either process dies (then it says which
and exits non-zero). No orphan processes, every port freed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as M

from fcu.mavlink.signing import load_key
from fcu.mavlink.text import c_string
from fcu.modules.logger import read_log
from fcu.modules.options import add_failsafe_options
from fcu.platform.argtypes import int_range, positive, udp_port
from groundstation.client.upload import upload_scenario
from groundstation.client.vehicle import ClientError, VehicleClient
from groundstation.errors import UsageError
from groundstation.launcher import (
    MAX_VEHICLES,
    Cancelled,
    Child,
    Ports,
    ProcessDied,
    StackOptions,
    busy_port,
    lockstep_cpu,
    new_uid,
    spawn,
    stop_children,
    wait_for_vehicle,
)
from groundstation.link_options import signing_key_from
from groundstation.run_options import add_run_options, make_out_dir, run_settings
from sim_bridge.faults import add_fault_options
from sim_bridge.scenario import Scenario, load_scenario

MSG_DEBUG_FLOAT_ARRAY = 350
START_RETRY_S = 10.0  # a start refused (plant not yet heard) is retried this long
LAND_TIMEOUT_S = 120.0  # [s wall] a landing ends in a touchdown within this
ROTORPY_STATE = "rotorpy_state.csv"  # RotorPy's own state of every step (a rotorpy flight)


@dataclass
class Flight:
    """What one SITL flight asks for."""

    sc: Scenario
    spec: str  # the scenario as the bridge is given it (a built-in name or a file)
    out: Path
    duration: float | None  # [s] of maneuver; serving: of wall time (None: until Ctrl-C)
    rate: float  # [Hz]
    realtime: bool
    ports: Ports
    sysid: int = 1
    signing_key_file: Path | None = None
    options: StackOptions | None = None
    cpu: int | None = None  # both processes on this CPU (None: wherever the OS puts them)
    uid: int = field(default_factory=new_uid)  # the firmware's boot uid (fcu --uid)
    serve: bool = False  # upload, then leave arming and flying to outside clients


class Stack:
    """The processes of one vehicle (sim-bridge, fcu) and this ground station's link to it."""

    def __init__(self, f: Flight, work: Path, cancel: threading.Event | None) -> None:
        self.f = f
        self.work = work
        self.cancel = cancel
        self.children: list[Child] = []
        self.client: VehicleClient | None = None

    def _start_plant(self, opts: StackOptions, pin: list[str]) -> None:
        """The plant process: this project's sim-bridge, or RotorPy's PX4Multirotor through
        sim_bridge.rotorpy_runner (PX4's simulator API; its state logged to
        DIR/rotorpy_state.csv)."""
        f = self.f
        if f.sc.simulator == "rotorpy":
            runner = ["-m", "sim_bridge.rotorpy_runner", f.spec, "--port", str(f.ports.plant),
                      "--rate", f"{f.rate:g}", "--state-log", str(f.out / ROTORPY_STATE)]
            self.children.append(spawn("rotorpy-runner", runner, f.out / "rotorpy.log"))
            return
        bridge = ["-m", "sim_bridge.bridge", f.spec, "--port", str(f.ports.plant), "--rate",
                  f"{f.rate:g}", "--quiet"] + (["--realtime"] if f.realtime else [])
        if f.sysid != 1:
            bridge += ["--sysid", str(f.sysid)]
        if f.serve and not f.realtime:  # outside clients fly it: at real time, as PX4 SITL
            bridge += ["--speed-factor", "1"]
        self.children.append(spawn("sim-bridge", bridge + opts.bridge_args() + pin,
                                   f.out / "sim-bridge.log"))

    def start(self, tlog: Any) -> VehicleClient:
        f = self.f
        opts = f.options if f.options is not None else StackOptions()
        pin = [] if f.cpu is None else ["--cpu", str(f.cpu)]
        self._start_plant(opts, pin)
        fcu = ["-m", "fcu.app", "--mode", self.mode, "--rate", f"{f.rate:g}", "--plant",
               f"127.0.0.1:{f.ports.plant}", *f.ports.fcu_args(), "--sysid", str(f.sysid),
               "--params",
               str(self.work / "params.params"), "--log-dir", str(self.work / "logs"),
               "--uid", str(f.uid), *pin]
        if f.sc.simulator == "rotorpy":
            fcu += ["--plant-api", "px4"]
        fcu += opts.fcu_args()
        if f.signing_key_file is not None:
            fcu += ["--signing-key", str(Path(f.signing_key_file).resolve())]
        self.children.append(spawn("fcu", fcu, f.out / "fcu.log"))
        key = load_key(f.signing_key_file) if f.signing_key_file is not None else None
        self.client = VehicleClient("127.0.0.1", f.ports.gcs, target_system=f.sysid, tlog=tlog,
                                    signing_key=key)
        wait_for_vehicle(self.client, self.alive)
        self._identify(self.client)
        return self.client

    def _identify(self, client: VehicleClient) -> None:
        """The vehicle answering must be the firmware this flight started (its boot uid in
        AUTOPILOT_VERSION), or nothing more is sent to it."""
        self.alive()
        got = client.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).uid
        self.alive()
        if got != self.f.uid:
            raise ProcessDied(f"the vehicle answering on {client.where} is not the firmware "
                              f"this command started (uid {got:#x}, expected {self.f.uid:#x}): "
                              "nothing was sent to it")

    @property
    def mode(self) -> str:
        return "realtime" if self.f.realtime else "lockstep"

    def alive(self) -> None:
        """Raise Cancelled or ProcessDied if the flight cannot go on."""
        if self.cancel is not None and self.cancel.is_set():
            raise Cancelled("cancelled")
        for c in self.children:
            c.check()

    def stop(self) -> None:
        stop_children(self.children)
        if self.client is not None:
            self.client.close()

    def onboard_rows(self) -> tuple[list[tuple[float, ...]], dict]:
        """The rows of the firmware's last onboard log (up to the flight's duration)."""
        logs = sorted((self.work / "logs").glob("maneuver_*.bin"))
        if not logs:
            if self.f.serve:  # nobody flew the vehicle that was served
                return [], {}
            raise RuntimeError("the firmware wrote no onboard log")
        rows, meta = read_log(logs[-1])
        if self.f.duration is None or self.f.serve or self.f.sc.end == "land":
            # served: all of it; a landing after the duration is part of the flight
            return rows, meta
        return [r for r in rows if r[0] <= self.f.duration + 1e-9], meta


def _start_maneuver(stack: Stack, client: VehicleClient) -> None:
    """Arm, then start (retried while the firmware has not heard the plant yet: RotorPy takes
    seconds to import before it listens)."""
    stack.alive()
    if client.arm() != 0:
        raise ClientError("arming refused: " + _last(client))
    t_start = time.monotonic()
    retry = START_RETRY_S * (3 if stack.f.sc.simulator == "rotorpy" else 1)
    while True:
        stack.alive()
        if client.start() == 0:
            return
        if time.monotonic() - t_start > retry:
            raise ClientError("start refused: " + _last(client))
        time.sleep(0.05)


def _land(stack: Stack, client: VehicleClient) -> float:
    """MAV_CMD_NAV_LAND, then wait for the touchdown (the firmware disarms); returns the wall
    time it took [s]."""
    t0 = time.monotonic()
    if client.command(M.MAV_CMD_NAV_LAND) != 0:
        raise ClientError("land refused: " + _last(client))
    while True:
        stack.alive()
        for m in client.recv(0.05):
            if (m.get_type() == "HEARTBEAT" and m.get_srcSystem() == stack.f.sysid
                    and not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED):
                return time.monotonic() - t0
        if time.monotonic() - t0 > LAND_TIMEOUT_S:
            raise RuntimeError(f"no touchdown within {LAND_TIMEOUT_S:g} s of the landing")


def _follow(stack: Stack, client: VehicleClient, duration: float, progress: Any) -> float:
    """Watch the maneuver clock (the telemetry rows) until it passes ``duration``; returns the
    wall time it took [s]."""
    t_flight = time.monotonic()
    t_seen = 0.0
    last_progress = -1.0
    while t_seen < duration:
        stack.alive()
        for m in client.recv(0.05):
            if m.get_type() == "DEBUG_FLOAT_ARRAY" and c_string(m.name) == "maneuver":
                t_seen = max(t_seen, float(m.data[0]))
        if progress is not None and t_seen - last_progress >= duration / 200:
            progress(min(t_seen, duration), duration)
            last_progress = t_seen
        if time.monotonic() - t_flight > 60.0 + 20.0 * duration:
            raise RuntimeError(f"the flight made no progress (maneuver t = {t_seen:g} s)")
    return time.monotonic() - t_flight


def _serve(stack: Stack, client: VehicleClient, duration: float | None) -> float:
    """Keep the vehicle up for outside clients (recording what this link hears) until
    ``duration`` [s wall] passes or the flight is cancelled (Ctrl-C); returns the wall time."""
    t0 = time.monotonic()
    where = ", ".join(f"{p}" for p in (stack.f.ports.gcs_remote, stack.f.ports.api_remote))
    print(f"gcs: serving {stack.f.sc.name} (sysid {stack.f.sysid}): clients listen on UDP "
          f"{where} (QGroundControl, MAVSDK), or talk to 127.0.0.1:{stack.f.ports.gcs}; "
          + (f"for {duration:g} s" if duration else "until Ctrl-C"), file=sys.stderr,
          flush=True)
    while duration is None or time.monotonic() - t0 < duration:
        if stack.cancel is not None and stack.cancel.is_set():
            break
        for c in stack.children:
            c.check()
        client.recv(0.1)
    return time.monotonic() - t0


def fly(f: Flight, progress: Any = None, cancel: threading.Event | None = None) -> dict:
    """Fly the scenario through the SITL stack; returns the onboard rows, timing info and the
    processes' exit lines (``bridge_exit``, ``fcu_exit``).

    ``f.signing_key_file``: a MAVLink 2 signing key file for the firmware and this ground
    station (ValueError naming it, before anything starts, if it is not a valid key file).
    Raises ProcessDied, ClientError or RuntimeError on failure, always after cleaning up.
    """
    if f.signing_key_file is not None:
        load_key(f.signing_key_file)
    f.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="fcu-", dir=f.out) as work, \
            open(f.out / "flight.tlog", "wb") as tlog:
        stack = Stack(f, Path(work), cancel)
        try:
            client = stack.start(tlog)
            res, _ = upload_scenario(client, f.sc, alive=stack.alive)
            if not res.ok:
                raise ClientError("upload refused: " + res.refusals())
            if f.serve:  # Ctrl-C ends serving as its duration does: the outputs are kept
                wall = _serve(stack, client, f.duration)
                for c in stack.children:
                    c.check()
            else:
                client.set_message_interval(MSG_DEBUG_FLOAT_ARRAY, 20000)
                _start_maneuver(stack, client)
                wall = _follow(stack, client, f.duration, progress)
                if f.sc.end == "land":
                    wall += _land(stack, client)
                elif client.disarm() != 0:
                    raise ClientError("disarm refused: " + _last(client))
                stack.alive()
            stop_children(stack.children)
            rows, meta = stack.onboard_rows()
            return {"rows": rows, "wall": wall, "changed": res.changed, "meta": meta,
                    "statustexts": list(client.statustexts),
                    "bridge_exit": _exit_line(f.out / "sim-bridge.log", "sim-bridge: stopped"),
                    "plant_exit": _exit_line(f.out / "rotorpy.log", "rotorpy-runner: stopped"),
                    "fcu_exit": _exit_line(f.out / "fcu.log", f"fcu: {stack.mode} exit:")}
        finally:
            stack.stop()


def _exit_line(log: Path, prefix: str) -> str:
    """The last line of a process's log that starts with ``prefix`` (its exit summary)."""
    try:
        lines = log.read_text(errors="replace").splitlines()
    except OSError:
        return ""
    return next((ln for ln in reversed(lines) if ln.startswith(prefix)), "")


def _last(client: VehicleClient) -> str:
    return client.statustexts[-1] if client.statustexts else "no reason given"


# -- the command -------------------------------------------------------------------------------
def _fly_all(flights: list[Flight], names: list[str]) -> tuple[dict, dict, float]:
    """Fly every vehicle at once, one thread each; one failing ends the run for all. Returns
    (results, errors by sysid, wall seconds in all). Ctrl-C cancels the flights (and is
    raised again), or ends serving (and returns)."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    cancel = threading.Event()
    results: dict[int, dict] = {}
    errors: dict[int, str] = {}
    t0 = time.perf_counter()
    with Progress(TextColumn("flying {task.fields[name]} (sitl)"), BarColumn(),
                  TextColumn("{task.percentage:>5.1f}%"), TimeRemainingColumn(),
                  console=Console(stderr=True), transient=True) as bar:
        done = {f.sysid: threading.Event() for f in flights}

        def worker(f: Flight, name: str) -> None:
            task = bar.add_task("sitl", total=1.0, name=name)
            try:
                results[f.sysid] = fly(f, lambda t, T: bar.update(task, completed=t / T),
                                       cancel)
            except Cancelled:
                errors[f.sysid] = "cancelled"
            except Exception as e:  # noqa: BLE001 - reported per vehicle by the caller
                errors[f.sysid] = str(e) or type(e).__name__
                cancel.set()  # one vehicle failing ends the run for all
            finally:
                done[f.sysid].set()

        # Not daemon threads, and no Thread.join in the wait: a Ctrl-C that interrupts
        # join() can make a running thread look finished (CPython), and a daemon thread
        # killed at exit would skip the cleanup that stops its processes.
        for f, name in zip(flights, names):
            threading.Thread(target=worker, args=(f, name)).start()
        try:
            for ev in done.values():
                while not ev.wait(0.1):
                    pass
        except KeyboardInterrupt:
            cancel.set()
            for ev in done.values():
                ev.wait(30)
            if not all(f.serve for f in flights):
                raise
    return results, errors, time.perf_counter() - t0


def _report(f: Flight, res: dict, transient: float, total: float, several: bool) -> int:
    """Write one vehicle's outputs and print its summary; 1 if the flight diverged."""
    from groundstation.analysis.outputs import print_summary, write_outputs

    if f.serve and not res["rows"]:
        print(f"served {f.sc.name} for {res['wall']:.1f} s; no maneuver was flown: "
              f"{f.out}/: flight.tlog, fcu.log, sim-bridge.log")
        return 0

    s, bad = write_outputs(f.out, res["rows"], f.sc.plant.m, transient,
                           {"scenario": f.sc.name, "mode": "realtime" if f.realtime
                            else "lockstep", "rate_hz": f.rate, "duration_s": f.duration,
                            "wall_s": res["wall"], "wall_total_s": total, "sysid": f.sysid,
                            "ports": vars(f.ports), "params_uploaded": res["changed"],
                            "simulator": f.sc.simulator},
                           until=f.duration if f.sc.end == "land" else None)
    if several:
        p = f.ports
        print(f"== vehicle {f.sysid} (gcs {p.gcs} -> {p.gcs_remote}, api {p.api} -> "
              f"{p.api_remote}, plant {p.plant})")
    plant_files = (f", rotorpy.log, {ROTORPY_STATE}" if f.sc.simulator == "rotorpy"
                   else ", sim-bridge.log")
    print_summary(s, res["wall"], f.out, extra_files=", flight.tlog, fcu.log" + plant_files)
    flown = res["rows"][-1][0] if res["rows"] else (0.0 if f.serve else f.duration)
    print(f"sitl: uploaded {res['changed']} parameters; real-time factor of the flight "
          f"{flown / res['wall']:.1f}x ({total:.1f} s in all)")
    if f.sc.simulator == "rotorpy":
        print(f"sitl: {res['plant_exit']}; RotorPy's own state in {f.out / ROTORPY_STATE}")
    landed = [t for t in res["statustexts"] if t.startswith("landed at")]
    if landed:  # a landing after the duration (end = "land") or by a client of a served flight
        print(f"sitl: {landed[-1]}")
    if f.options is not None and f.options.faults:  # what was injected and counted
        print(f"sitl: {res['bridge_exit']}")
        print(f"sitl: {res['fcu_exit']}")
    if bad:
        print(f"gcs: error: the flight diverged: non-finite values in {', '.join(bad)}",
              file=sys.stderr)
        return 1
    return 0


def cmd_sitl(args: argparse.Namespace) -> int:
    """``gcs sitl``: fly a scenario through fcu and sim-bridge processes."""
    sc = load_scenario(args.scenario)  # validates everything before anything starts
    n = args.vehicles
    if not 1 <= n <= MAX_VEHICLES:
        raise UsageError(f"--vehicles must be within [1, {MAX_VEHICLES}], got {n}")
    rs = run_settings(args, sc)
    duration = args.duration if args.serve else rs.duration  # serving: until Ctrl-C
    if sc.simulator == "rotorpy":
        _rotorpy_usage(args, n)
    if args.signing_key is not None:  # a bad key file is bad input: nothing starts
        signing_key_from(args.signing_key)
    base = Ports(args.plant_port, args.gcs_local_port, args.api_local_port, args.gcs_port,
                 args.api_port)
    options = StackOptions(args.loss, args.dup, args.reorder, args.delay, args.fault_seed,
                           args.resend_timeout, args.plant_timeout, args.gcs_timeout,
                           args.gcs_loss_action, args.rt_priority)
    pin = not (args.realtime or args.no_pin or sc.simulator == "rotorpy")
    flights = [Flight(sc, args.scenario, rs.out if n == 1 else rs.out / f"vehicle{i + 1}",
                      duration, rs.rate, args.realtime, base.instance(i), i + 1,
                      args.signing_key, options, lockstep_cpu(i) if pin else None,
                      serve=args.serve)
               for i in range(n)]
    names = [f"{sc.name} #{f.sysid}" if n > 1 else sc.name for f in flights]
    busy = busy_port([f.ports for f in flights], plant_tcp=sc.simulator == "rotorpy")
    if busy:  # nothing starts, nothing is sent: never a vehicle this command did not start
        raise UsageError(busy)
    make_out_dir(rs.out)
    results, errors, total = _fly_all(flights, names)
    failed = {k: v for k, v in errors.items() if v != "cancelled"}
    for sysid, msg in sorted(failed.items()):
        print(f"gcs: error: {f'vehicle {sysid}: ' if n > 1 else ''}{msg}", file=sys.stderr)
    if failed or errors:
        return 1
    return max(_report(f, results[f.sysid], rs.transient, total, n > 1) for f in flights)


def _rotorpy_usage(args: argparse.Namespace, n: int) -> None:
    """What a RotorPy flight cannot do (UsageError): real time (RotorPy's PX4 vehicle is
    lockstep), several vehicles, link faults (the sim-bridge injects them)."""
    if args.realtime:
        raise UsageError("--realtime: a rotorpy scenario flies in lockstep (PX4's simulator "
                         "API, RotorPy's PX4Multirotor)")
    if n != 1:
        raise UsageError("--vehicles: a rotorpy scenario flies one vehicle")
    for opt in ("loss", "dup", "reorder", "delay"):
        if getattr(args, opt):
            raise UsageError(f"--{opt}: link faults are injected by sim-bridge, not in a "
                             "rotorpy flight")


def add_parser(sub: Any) -> None:
    """Register ``gcs sitl`` on an argparse subparsers object."""
    st = sub.add_parser("sitl", help="fly a scenario through fcu and sim-bridge processes")
    add_run_options(st)
    st.add_argument("--realtime", action="store_true", help="real-time clocks, not lockstep")
    st.add_argument("--serve", action="store_true",
                    help="start the vehicle and upload the scenario, then leave arming and "
                         "flying to outside clients (QGroundControl, MAVSDK, MAVProxy) until "
                         "Ctrl-C or --duration wall seconds; lockstep at real time")
    st.add_argument("--no-pin", action="store_true",
                    help="lockstep: do not pin each vehicle's fcu and sim-bridge to one CPU "
                         "(pinned by default: vehicle i on CPU i mod the CPU count)")
    st.add_argument("--vehicles", type=int_range("--vehicles", 1, MAX_VEHICLES), default=1,
                    help="fly N firmware-plant pairs at once: system ids 1..N, every port + "
                    "(sysid - 1); outputs in DIR/vehicleN")
    st.add_argument("--plant-port", type=udp_port("--plant-port", 1), default=4560,
                    help="sim-bridge UDP port (default 4560 + instance)")
    st.add_argument("--gcs-port", type=udp_port("--gcs-port", 1), default=14550,
                    help="remote port of the firmware's ground-station link, where a ground "
                         "station such as QGroundControl listens (default 14550)")
    st.add_argument("--api-port", type=udp_port("--api-port", 1), default=14540,
                    help="remote port of the API link, where MAVSDK listens (default 14540 + "
                         "instance)")
    st.add_argument("--gcs-local-port", type=udp_port("--gcs-local-port", 1), default=18570,
                    help="the firmware's local ground-station port, which this command talks "
                         "to (default 18570 + instance)")
    st.add_argument("--api-local-port", type=udp_port("--api-local-port", 1), default=14580,
                    help="the firmware's local API port (default 14580 + instance)")
    st.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                    help="MAVLink 2 signing key file: the firmware requires signed writes and "
                    "commands, this ground station signs with it")
    add_fault_options(st)  # passed to sim-bridge, parsed by the same value types
    st.add_argument("--resend-timeout", type=positive("--resend-timeout"), default=0.05,
                    metavar="S", help="sim-bridge: lockstep resend after S wall seconds "
                    "without a reply (default 0.05)")
    fs = st.add_argument_group("firmware failsafes (passed to fcu; see docs/faults.md)")
    add_failsafe_options(fs)
    st.add_argument("--rt-priority", type=int_range("--rt-priority", 0, 99), default=0,
                    metavar="P", help="--realtime: run fcu and sim-bridge at SCHED_FIFO "
                    "priority P where the OS allows it (default 0 = normal)")
    st.set_defaults(func=cmd_sitl)
