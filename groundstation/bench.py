"""``gcs bench``: every performance figure of the project, measured in one run.

    gcs bench [--json FILE] [--quick]
    gcs bench --scaling [--out DIR] [--quick]     (groundstation.scaling)

Figures (medians where a measurement is repeated; JSON keys in brackets):

- [control_step_us] median and p99 of one ``fcu.control.step`` call, timed at every step of
  the paper scenario's closed loop (the states the plant really produces, the controller state
  that goes with them);
- [simulate_rtf] real-time factor of the paper scenario in one process at its default rate
  (``groundstation.analysis.simulate.run_closed_loop``);
- [udp_pingpong_steps_per_s] round trips per second of a bare UDP ping-pong between two Python
  processes on 127.0.0.1, the machine's bound for a lockstep step: both on one CPU, as
  ``gcs sitl`` pins a lockstep pair (an unpinned run is shown beside it);
- [lockstep_steps_per_s] control steps per second of the full stack (fcu and sim-bridge
  processes, MAVLink, control, plant) in lockstep, counted from the maneuver's simulated time;
  [lockstep_vs_pingpong] its ratio to the ping-pong;
- [sitl_rtf] real-time factor of ``gcs sitl paper`` at the default rate (the flight phase of
  ``groundstation.sitl.fly``, the same flights as lockstep_steps_per_s);
- [campaign] a campaign's throughput (``groundstation.campaign``, mode simulate): its runs
  one by one in this process against a local Dask cluster of one worker per CPU, in flights
  per second and simulated seconds per wall second, the cluster's start-up apart;
- [batch_speedup] vehicle-steps per second of batches of N vehicles
  (groundstation.analysis.batch) against gcs simulate's scalar loop, on one core, and the
  batch's memory per vehicle;
- [realtime_jitter_us] the firmware in ``--mode realtime`` at 250, 500 and 1000 Hz against a
  ``--realtime`` bridge, armed and flying the paper, while a ground station on both of its
  ground-station links (gcs and api port) streams every telemetry message at 50 Hz and keeps
  reading: the period error p50 / p99 / max [us] and the overruns from the firmware's exit line
  (SIGTERM, stderr). The firmware counts every tick since it started, so its few seconds of
  connection and parameter upload are in the figures too.

Every process binds ports the kernel reported free; all files live in temporary directories.
--quick shortens every run (simulate and flights 20 s, real time 10 s per rate, ping-pong 1 s,
campaign 32 runs of 5 s, batch_speedup 4 s flights).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from groundstation.launcher import free_ports

PAYLOAD = b"x" * 64
REALTIME_RATES = (250, 500, 1000)
RT_PRIORITY = 50  # SCHED_FIFO priority asked for the real-time processes (refused: normal)
STREAM_INTERVAL_US = 20000  # 50 Hz
EXIT_LINE = re.compile(r"overruns (\d+), period error p50 (\d+) us, p99 (\d+) us, max (\d+) us")
STEPS = re.compile(r"steps (\d+)")


@dataclass(frozen=True)
class Plan:
    """Run lengths of one bench run."""

    simulate_s: float = 200.0  # simulated seconds per in-process run (and the step timing)
    repeats: int = 3  # simulate runs, ping-pongs and lockstep flights
    pingpong_s: float = 3.0  # wall seconds per ping-pong
    flight_s: float = 200.0  # simulated seconds per lockstep flight
    realtime_s: float = 30.0  # wall seconds of flight per real-time rate
    campaign_runs: int = 64  # runs of the campaign throughput
    campaign_s: float = 10.0  # simulated seconds per campaign run
    batch_s: float = 20.0  # simulated seconds of every batch_speedup flight
    batch_sizes: tuple[int, ...] = (1, 10, 100, 1000, 4000)


FULL = Plan()
QUICK = Plan(simulate_s=20.0, pingpong_s=1.0, flight_s=20.0, realtime_s=10.0, campaign_runs=32,
             campaign_s=5.0, batch_s=4.0)


def _log(text: str) -> None:
    print(f"bench: {text}", file=sys.stderr, flush=True)


def _percentile(sorted_xs: list[float], q: float) -> float:
    return sorted_xs[min(len(sorted_xs) - 1, int(q * (len(sorted_xs) - 1)))]


# -- in process ------------------------------------------------------------------------------
def control_step_us(duration: float) -> dict[str, float]:
    """Time ``fcu.control.step`` at every step of the paper's closed loop for ``duration`` s.

    The loop is the one ``gcs simulate`` flies (the firmware's controller configuration, the
    plant integrated with the held command); only the step call is inside the clock.
    """
    from fcu.control import initial_state, step
    from fcu.modules.core import FirmwareCore
    from sim_bridge.plant import rk4_step
    from sim_bridge.scenario import load_scenario

    sc = load_scenario("paper")
    core = FirmwareCore(sc.params, sc.rate)
    cfg = core.cfg
    ref = core.navigator.reference
    st = initial_state(core.values["MAN_KHAT0"], core.values["MAN_RHO0"])
    dt_us = int(round(1e6 / sc.rate))
    dt = dt_us / 1e6
    n = int(round(duration * 1e6 / dt_us))
    s = sc.initial
    clock = time.perf_counter_ns
    samples = []
    for k in range(n):
        m = s.measurement()
        a = clock()
        st, ev = step(cfg, ref, st, m, k * dt, dt)
        samples.append(clock() - a)
        s = rk4_step(s, ev.u, ev.tau, sc.plant, dt)
    samples.sort()
    return {"median": statistics.median(samples) / 1000.0,
            "p99": _percentile(samples, 0.99) / 1000.0}


def simulate_rtf(duration: float, repeats: int) -> list[float]:
    """Real-time factors of ``repeats`` in-process runs of the paper at its default rate."""
    from groundstation.analysis.simulate import run_closed_loop
    from sim_bridge.scenario import load_scenario

    sc = load_scenario("paper")
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run_closed_loop(sc, duration, sc.rate)
        out.append(duration / (time.perf_counter() - t0))
    return out


# -- UDP ping-pong ---------------------------------------------------------------------------
def _echo(port_q, stop_after: float, cpu: int | None = None) -> None:
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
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
    finally:
        s.close()


def udp_pingpong(seconds: float, cpu: int | None = None) -> float:
    """Round trips per second between this process and an echo process (one 64-byte datagram
    each way per round trip), over ``seconds`` of wall time after a warm-up. ``cpu``: both
    processes on that CPU, as ``gcs sitl`` pins a lockstep pair (None: where the OS puts
    them; on this machine that is bimodal, about 12,000 or 100,000 round trips/s, depending
    on whether the two land on one CPU)."""
    ctx = mp.get_context("spawn")  # no fork of a process that may run threads
    q = ctx.Queue()
    p = ctx.Process(target=_echo, args=(q, seconds + 30.0, cpu), daemon=True)
    p.start()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    affinity = os.sched_getaffinity(0)
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    try:
        port = q.get(timeout=30)
        s.connect(("127.0.0.1", port))
        s.settimeout(5.0)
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
        return rate
    finally:
        os.sched_setaffinity(0, affinity)
        s.close()
        p.join(5)
        if p.is_alive():
            p.terminate()
            p.join(5)


# -- lockstep SITL ---------------------------------------------------------------------------
def sitl_flight(duration: float, rate: float | None = None) -> tuple[float, float]:
    """Fly ``gcs sitl paper`` in lockstep at ``rate`` [Hz] (default: the scenario's) for
    ``duration`` simulated s on free ports; return (control steps per second, real-time
    factor) of the flight phase."""
    from groundstation.launcher import Ports, lockstep_cpu
    from groundstation.sitl import Flight, fly
    from sim_bridge.scenario import load_scenario

    sc = load_scenario("paper")
    rate = sc.rate if rate is None else rate
    plant, gcs, api = free_ports(3)
    with tempfile.TemporaryDirectory(prefix="gcs-bench-") as d:
        res = fly(Flight(sc, "paper", Path(d), duration, rate, False, Ports(plant, gcs, api),
                         cpu=lockstep_cpu(0)))  # as gcs sitl flies it
    dt_us = int(round(1e6 / rate))
    steps = duration * 1e6 / dt_us  # frames of simulated time flown
    return steps / res["wall"], duration / res["wall"]


# -- real time -------------------------------------------------------------------------------
class _Reader(threading.Thread):
    """Keeps reading one ground-station link, counting messages by type."""

    def __init__(self, client, stop: threading.Event) -> None:
        super().__init__(daemon=True)
        self.client = client
        self.stop_event = stop
        self.counts: Counter[str] = Counter()
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            while not self.stop_event.is_set():
                for m in self.client.recv(0.02):
                    self.counts[m.get_type()] += 1
        except BaseException as e:  # noqa: BLE001 - reported by the caller
            self.error = e


def _realtime_stack(rate: float, out: Path, ports: list[int]) -> tuple[list, object]:
    """Start a real-time bridge and firmware on ``ports`` (plant, local gcs and api, remote gcs
    and api); returns (the children, the firmware's)."""
    from groundstation.launcher import spawn

    plant, gcs, api, gcs_remote, api_remote = ports
    bridge = spawn("sim-bridge", [
        "-m", "sim_bridge.bridge", "paper", "--port", str(plant), "--rate", f"{rate:g}",
        "--realtime", "--quiet", "--rt-priority", str(RT_PRIORITY)], out / "sim-bridge.log")
    fcu = spawn("fcu", [
        "-m", "fcu.app", "--mode", "realtime", "--rate", f"{rate:g}", "--plant",
        f"127.0.0.1:{plant}", "--gcs-local-port", str(gcs), "--api-local-port", str(api),
        "--gcs-port", str(gcs_remote), "--api-port", str(api_remote),
        "--params", str(out / "fcu.params"), "--log-dir", str(out / "logs"),
        "--rt-priority", str(RT_PRIORITY)], out / "fcu.log")
    return [bridge, fcu], fcu


def _fly_streaming(clients: list, alive) -> None:
    """Upload the paper, stream every message at 50 Hz to every client, arm and start."""
    from fcu.modules.gcs import streams
    from groundstation.client.upload import upload_scenario
    from groundstation.client.vehicle import ClientError
    from sim_bridge.scenario import load_scenario

    main = clients[0]
    res, _ = upload_scenario(main, load_scenario("paper"))
    if not res.ok:
        raise ClientError("upload refused: " + res.refusals())
    for c in clients:
        for mid in streams.DEFAULT_INTERVALS:
            if c.set_message_interval(mid, STREAM_INTERVAL_US) != 0:
                raise ClientError(f"SET_MESSAGE_INTERVAL {mid} refused on {c.where}")
    deadline = time.monotonic() + 10.0  # the plant's state reaches the firmware
    while not any(m.get_type() == "LOCAL_POSITION_NED" for m in main.recv(0.05)):
        alive()
        if time.monotonic() > deadline:
            raise RuntimeError("no plant state reached the firmware within 10 s")
    if main.arm() != 0:
        raise ClientError(f"arming refused: {main.last_reason}")
    if main.start() != 0:
        raise ClientError(f"start refused: {main.last_reason}")


def _listen(readers: list[_Reader], pid: int, seconds: float, alive) -> tuple[list, float, float]:
    """Let the readers count for ``seconds``; returns (their counts, the span [s], the
    firmware's CPU use meanwhile, a fraction of one CPU)."""
    for r in readers:
        r.start()
    t0 = time.monotonic()
    cpu0 = _cpu_seconds(pid)
    while time.monotonic() - t0 < seconds:
        alive()
        for r in readers:
            if r.error is not None:
                raise r.error
        time.sleep(0.1)
    counts = [Counter(r.counts) for r in readers]
    span = time.monotonic() - t0
    return counts, span, (_cpu_seconds(pid) - cpu0) / span


def _jitter_of(text: str, rate: float) -> dict:
    """The period-error figures of the firmware's exit line in its log ``text``."""
    from groundstation.launcher import ProcessDied

    line = next((ln for ln in reversed(text.splitlines()) if "exit:" in ln), "")
    m = EXIT_LINE.search(line)
    if not m:
        raise ProcessDied(f"no period-error summary in the firmware's exit line: {line!r}")
    steps = STEPS.search(line)
    n_steps = int(steps.group(1)) if steps else 0
    if n_steps == 0:
        raise RuntimeError(f"the firmware ran no control step at {rate:g} Hz: {line!r}")
    return {"p50": int(m.group(2)), "p99": int(m.group(3)), "max": int(m.group(4)),
            "overruns": int(m.group(1)), "steps": n_steps}


def realtime_jitter(rate: float, seconds: float) -> dict[str, float]:
    """Fly the paper in real time at ``rate`` Hz for ``seconds`` of wall time with two
    ground-station clients streaming at 50 Hz; the firmware's period error and overruns.

    Returns p50, p99, max [us], overruns, and (not in the JSON) steps, the ATTITUDE rate
    received on each link [Hz] and the firmware's CPU use while flying (fraction of one CPU).
    """
    from groundstation.client.vehicle import VehicleClient
    from groundstation.launcher import stop_children, wait_for_vehicle

    ports = free_ports(5)
    with tempfile.TemporaryDirectory(prefix="gcs-bench-") as d:
        out = Path(d)
        children: list = []
        clients: list[VehicleClient] = []
        stop = threading.Event()
        readers: list[_Reader] = []
        try:
            children, fcu = _realtime_stack(rate, out, ports)

            def alive() -> None:
                for c in children:
                    c.check()

            clients = [VehicleClient("127.0.0.1", port) for port in ports[1:3]]
            for c in clients:
                wait_for_vehicle(c, alive)
            _fly_streaming(clients, alive)
            readers = [_Reader(c, stop) for c in clients]
            counts, span, cpu = _listen(readers, fcu.proc.pid, seconds, alive)
            alive()
            os.killpg(fcu.proc.pid, signal.SIGTERM)  # still flying: its exit line is the result
            try:
                fcu.proc.wait(15)
            except subprocess.TimeoutExpired:
                raise RuntimeError("the firmware did not exit within 15 s of SIGTERM") from None
        finally:
            stop.set()
            for r in readers:
                if r.is_alive():
                    r.join(5)
            stop_children(children)
            for c in clients:
                c.close()
        text = (out / "fcu.log").read_text(errors="replace")
    return {**_jitter_of(text, rate), "rx_hz": [c["ATTITUDE"] / span for c in counts],
            "cpu": cpu}


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far [s] (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


# -- campaigns -------------------------------------------------------------------------------
def campaign_spec(runs: int, duration: float, batch: bool = False):
    """The benchmark's campaign: the paper for ``duration`` s, the true mass drawn in
    [1.5, 2.5] kg, ``runs`` runs (mode simulate; batched or every run alone)."""
    from groundstation.campaign.spec import parse_spec

    doc = {"scenario": "paper", "runs": runs, "seed": 1, "batch": batch,
           "override": {"run.duration": duration},
           "vary": {"vehicle.m": {"uniform": [1.5, 2.5]}}}
    return parse_spec(doc, "bench", Path("."))


def _warm_worker() -> None:
    import groundstation.analysis.simulate  # noqa: F401
    import groundstation.campaign.runner  # noqa: F401


def _batch_scenarios(n: int, duration: float) -> list:
    from groundstation.campaign.command import tasks
    from groundstation.campaign.runner import scenario_of

    return [scenario_of(t) for t in tasks(campaign_spec(n, duration), list(range(n)))]


def batch_speedup(duration: float, sizes: tuple[int, ...], scalar_runs: int = 3) -> dict:
    """Vehicle-steps per second of ``campaign_spec``'s scenarios flown as one batch
    (groundstation.analysis.batch.fly_batch) for ``duration`` s at each batch size, against the
    scalar path (``run_closed_loop``, gcs simulate's loop: ``scalar_runs`` of them one after the
    other), all in this process, on one core; and the batch's memory per vehicle (tracemalloc's
    peak of the flight, numpy's arrays included, over the vehicles). Returns {"scalar": steps/s,
    "sizes": {N: {"steps_per_s", "speedup", "bytes_per_vehicle"}}}."""
    import tracemalloc

    from groundstation.analysis.batch import fly_batch
    from groundstation.analysis.simulate import run_closed_loop

    rate = 500.0
    steps = int(round(duration * rate))
    scs = _batch_scenarios(scalar_runs, duration)
    t0 = time.perf_counter()
    for sc in scs:
        run_closed_loop(sc, duration, rate)
    scalar = scalar_runs * (steps + 1) / (time.perf_counter() - t0)
    out: dict = {"scalar": scalar, "duration_s": duration, "sizes": {}}
    for n in sizes:
        scs = _batch_scenarios(n, duration)
        t0 = time.perf_counter()
        fly_batch(scs, duration, rate, [duration / 4] * n)
        rate_n = n * (steps + 1) / (time.perf_counter() - t0)
        tracemalloc.start()
        fly_batch(scs, min(duration, 0.2), rate, [0.0] * n)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        out["sizes"][str(n)] = {"steps_per_s": rate_n, "speedup": rate_n / scalar,
                                "bytes_per_vehicle": peak / n}
    return out


def _figures(runs: int, duration: float, wall: float) -> dict:
    return {"wall_s": wall, "flights_per_s": runs / wall, "sim_s_per_s": runs * duration / wall}


def campaign_one_by_one(runs: int, duration: float) -> dict:
    """``campaign_spec``'s runs one after the other in this process: wall seconds, flights per
    second, simulated seconds per wall second."""
    from groundstation.campaign.command import fly_job, tasks

    todo = tasks(campaign_spec(runs, duration), list(range(runs)))
    t0 = time.perf_counter()
    rows = [row for t in todo for row in fly_job([t])]
    wall = time.perf_counter() - t0
    if not all(r["ok"] for r in rows):
        raise RuntimeError("a benchmark campaign run was lost")
    return _figures(runs, duration, wall)


def campaign_pool(runs: int, duration: float, workers: int) -> dict:
    """``campaign_spec``'s runs on a local Dask cluster of ``workers`` processes, one run per
    job: ``campaign_one_by_one``'s figures, and the start-up (starting the workers and importing
    the project on each) apart."""
    from groundstation.campaign import engine
    from groundstation.campaign.command import fly_job, tasks
    from groundstation.campaign.runner import crash_row

    todo = tasks(campaign_spec(runs, duration), list(range(runs)))
    t0 = time.perf_counter()
    client, cluster = engine.connect(workers, None)
    rows: list = []
    try:
        client.run(_warm_worker)
        startup = time.perf_counter() - t0
        t0 = time.perf_counter()
        engine.execute(client, fly_job, [[t] for t in todo], rows.extend, crash_row)
        wall = time.perf_counter() - t0
    finally:
        engine.close(client, cluster)
    if len(rows) != runs or not all(r["ok"] for r in rows):
        raise RuntimeError("a benchmark campaign run was lost")
    return {**_figures(runs, duration, wall), "workers": workers, "startup_s": startup}


def campaign_batched(runs: int, duration: float) -> dict:
    """``campaign_spec``'s runs as the campaign flies them by default: one batch (when there are
    at least batch.MIN_BATCH of them), in this process (one core); ``campaign_one_by_one``'s
    figures."""
    from groundstation.campaign.command import fly_job, tasks

    todo = tasks(campaign_spec(runs, duration, batch=True), list(range(runs)))
    t0 = time.perf_counter()
    rows = fly_job(todo)
    wall = time.perf_counter() - t0
    if not all(r["ok"] for r in rows):
        raise RuntimeError("a benchmark campaign run was lost")
    return _figures(runs, duration, wall)


def campaign_throughput(runs: int, duration: float, workers: int) -> dict:
    """A campaign of ``runs`` flights of ``duration`` simulated s, one by one, on a local
    cluster of ``workers`` processes (one run per job) and batched on one core; the speed-ups
    of the last two over the first."""
    one = campaign_one_by_one(runs, duration)
    pool = campaign_pool(runs, duration, workers)
    batched = campaign_batched(runs, duration)
    return {"runs": runs, "duration_s": duration, "one_by_one": one, "pool": pool,
            "batched": batched, "pool_speedup": one["wall_s"] / pool["wall_s"],
            "batched_speedup": one["wall_s"] / batched["wall_s"]}


# -- the whole bench -------------------------------------------------------------------------
def run(plan: Plan) -> tuple[dict, dict]:
    """Every figure; returns (the JSON document, details for the table)."""
    detail: dict = {"plan": plan}
    _log(f"control step along {plan.simulate_s:g} s of the paper's closed loop")
    step = control_step_us(plan.simulate_s)

    _log(f"simulate: paper, {plan.repeats} x {plan.simulate_s:g} s")
    sim = simulate_rtf(plan.simulate_s, plan.repeats)
    detail["simulate_runs"] = sim

    from groundstation.launcher import lockstep_cpu

    _log(f"UDP ping-pong: {plan.repeats} x {plan.pingpong_s:g} s, both processes on one CPU "
         "(as the lockstep pair), then once unpinned")
    pp = [udp_pingpong(plan.pingpong_s, lockstep_cpu(0)) for _ in range(plan.repeats)]
    detail["pingpong_runs"] = pp
    detail["pingpong_unpinned"] = udp_pingpong(plan.pingpong_s)

    flights = []
    for i in range(plan.repeats):
        _log(f"lockstep flight {i + 1}/{plan.repeats}: gcs sitl paper, {plan.flight_s:g} s")
        flights.append(sitl_flight(plan.flight_s))
    steps = [f[0] for f in flights]
    rtf = [f[1] for f in flights]
    detail["lockstep_runs"] = steps
    detail["sitl_runs"] = rtf

    jitter = {}
    for rate in REALTIME_RATES:
        _log(f"real time at {rate} Hz: {plan.realtime_s:g} s, two 50 Hz ground-station links")
        j = realtime_jitter(rate, plan.realtime_s)
        detail[f"rt{rate}"] = j
        jitter[str(rate)] = {k: j[k] for k in ("p50", "p99", "max", "overruns")}

    from groundstation.campaign.engine import default_workers

    _log(f"campaign: {plan.campaign_runs} runs of {plan.campaign_s:g} s, one by one, then on "
         f"a local cluster of {default_workers()} workers")
    campaign = campaign_throughput(plan.campaign_runs, plan.campaign_s, default_workers())
    _log(f"batch_speedup: {plan.batch_s:g} s flights, batches of {plan.batch_sizes}, one core")
    batch = batch_speedup(plan.batch_s, plan.batch_sizes)

    ping = statistics.median(pp)
    lock = statistics.median(steps)
    doc = {
        "control_step_us": step,
        "simulate_rtf": statistics.median(sim),
        "udp_pingpong_steps_per_s": ping,
        "lockstep_steps_per_s": lock,
        "lockstep_vs_pingpong": lock / ping,
        "sitl_rtf": statistics.median(rtf),
        "realtime_jitter_us": jitter,
        "campaign": campaign,
        "batch_speedup": batch,
    }
    return doc, detail


def _runs(xs: list[float], fmt: str) -> str:
    return "runs " + ", ".join(format(x, fmt) for x in xs)


def print_table(doc: dict, detail: dict, wall: float) -> None:
    from rich.console import Console
    from rich.table import Table

    plan: Plan = detail["plan"]
    t = Table(title=f"gcs bench (paper, 500 Hz; medians of {plan.repeats} where repeated)")
    t.add_column("figure")
    t.add_column("value", justify="right")
    t.add_column("detail")
    cs = doc["control_step_us"]
    t.add_row("control_step_us", f"{cs['median']:.1f}",
              f"median; p99 {cs['p99']:.1f} us, every step of {plan.simulate_s:g} s")
    t.add_row("simulate_rtf", f"{doc['simulate_rtf']:.1f}x",
              f"{plan.simulate_s:g} s in process; {_runs(detail['simulate_runs'], '.1f')}")
    t.add_row("udp_pingpong_steps_per_s", f"{doc['udp_pingpong_steps_per_s']:.0f}",
              "one CPU; " + _runs(detail["pingpong_runs"], ".0f")
              + f"; unpinned {detail['pingpong_unpinned']:.0f}")
    t.add_row("lockstep_steps_per_s", f"{doc['lockstep_steps_per_s']:.0f}",
              f"{plan.flight_s:g} s flights; {_runs(detail['lockstep_runs'], '.0f')}")
    t.add_row("lockstep_vs_pingpong", f"{doc['lockstep_vs_pingpong']:.3f}", "")
    t.add_row("sitl_rtf", f"{doc['sitl_rtf']:.1f}x", _runs(detail["sitl_runs"], ".1f"))
    for rate, j in doc["realtime_jitter_us"].items():
        d = detail[f"rt{rate}"]
        rx = "/".join(f"{x:.0f}" for x in d["rx_hz"])
        t.add_row(f"realtime_jitter_us {rate} Hz", f"p50 {j['p50']}",
                  f"p99 {j['p99']}, max {j['max']} us, overruns {j['overruns']}; "
                  f"{d['steps']} steps, ATTITUDE rx {rx} Hz (gcs/api)")
    c = doc["campaign"]
    one, pool = c["one_by_one"], c["pool"]
    t.add_row("campaign flights/s", f"{pool['flights_per_s']:.2f}",
              f"{c['runs']} x {c['duration_s']:g} s on {pool['workers']} workers "
              f"({pool['sim_s_per_s']:.0f} sim s/s, start-up {pool['startup_s']:.1f} s); one "
              f"by one {one['flights_per_s']:.2f} ({one['sim_s_per_s']:.0f} sim s/s): "
              f"{c['pool_speedup']:.2f}x; batched on one core "
              f"{c['batched']['flights_per_s']:.2f} ({c['batched_speedup']:.1f}x)")
    b = doc["batch_speedup"]
    t.add_row("batch_speedup scalar", f"{b['scalar']:.0f}",
              f"vehicle-steps/s of gcs simulate's loop, {b['duration_s']:g} s flights")
    for n, f in b["sizes"].items():
        t.add_row(f"batch_speedup N={n}", f"{f['speedup']:.1f}x",
                  f"{f['steps_per_s']:.0f} vehicle-steps/s, {f['bytes_per_vehicle'] / 1000:.1f} "
                  "kB per vehicle")
    try:
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "?"
    t.caption = f"wall {wall:.0f} s; {os.cpu_count()} CPUs, load average {load}"
    Console().print(t)
