"""``gcs bench --scaling``: how the cost grows with the control rate and the number of vehicles.

    gcs bench --scaling [--out DIR] [--quick]

Two sweeps of the paper scenario, each point measured once in this run (the machine is shared:
compare points of one run, not of different runs):

- control rate 100 .. 2000 Hz:
  lockstep: ``gcs sitl paper`` pinned as it flies by default, the same number of control steps at
  every rate (so the simulated duration is steps / rate): steps per second, wall microseconds
  per step, real-time factor;
  real time: the firmware against a ``--realtime`` bridge with two 50 Hz ground-station links
  (``groundstation.bench.realtime_jitter``): period error p50 / p99 / max, overruns, and the
  firmware's CPU use (fraction of one CPU) while flying;
- vehicles 1 .. 8: ``gcs sitl paper --vehicles N`` in lockstep at the default rate (vehicle i
  pinned to CPU i mod the CPU count): every vehicle's real-time factor and the stack's
  aggregate control steps per second;
- campaign workers 1, 2, 4: the benchmark campaign of groundstation.bench one by one and on a
  local Dask cluster of N workers: flights per second, simulated seconds per wall second.

Writes DIR/scaling.md (tables, the command, the machine), DIR/scaling.png (the plot) and
DIR/scaling.json. docs/scaling.md is the output of ``gcs bench --scaling --out docs``.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from groundstation import bench

RATES = (100, 250, 500, 1000, 2000)
VEHICLES = (1, 2, 4, 8)
WORKERS = (1, 2, 4)


@dataclass(frozen=True)
class ScalingPlan:
    """Run lengths of one scaling run."""

    lockstep_steps: int = 40_000  # control steps per lockstep flight, at every rate
    realtime_s: float = 10.0  # wall seconds of flight per real-time rate
    vehicle_s: float = 40.0  # simulated seconds per vehicle in the vehicle sweep
    campaign_runs: int = 24  # runs of the campaign at every worker count
    campaign_s: float = 20.0  # simulated seconds per campaign run


FULL = ScalingPlan()
QUICK = ScalingPlan(lockstep_steps=10_000, realtime_s=4.0, vehicle_s=10.0, campaign_runs=8,
                    campaign_s=10.0)


def rate_sweep(plan: ScalingPlan, rates=RATES) -> list[dict]:
    """One lockstep flight and one real-time flight per rate."""
    out = []
    for rate in rates:
        duration = plan.lockstep_steps / rate
        bench._log(f"scaling: lockstep at {rate} Hz, {plan.lockstep_steps} steps "
                   f"({duration:g} s simulated)")
        steps_s, rtf = bench.sitl_flight(duration, float(rate))
        bench._log(f"scaling: real time at {rate} Hz, {plan.realtime_s:g} s")
        rt = bench.realtime_jitter(float(rate), plan.realtime_s)
        out.append({"rate_hz": rate, "lockstep_steps_per_s": steps_s,
                    "lockstep_us_per_step": 1e6 / steps_s, "lockstep_rtf": rtf,
                    "realtime": {k: rt[k] for k in ("p50", "p99", "max", "overruns", "steps",
                                                    "cpu")}})
    return out


def _sitl_vehicles(n: int, duration: float, out: Path) -> dict:
    """``gcs sitl paper --vehicles n`` in lockstep on free ports (a block of n consecutive
    ports for each of plant, gcs and api); per-vehicle wall time of the flight phase."""
    ports = _free_blocks(n)
    cmd = [sys.executable, "-m", "groundstation.cli", "sitl", "paper", "--vehicles", str(n),
           "--duration", f"{duration:g}", "--out", str(out), "--plant-port", str(ports[0]),
           "--gcs-local-port", str(ports[1]), "--api-local-port", str(ports[2]),
           "--gcs-port", str(ports[3]), "--api-port", str(ports[4])]
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    total = time.perf_counter() - t0
    if r.returncode != 0:
        tail = (r.stderr.strip().splitlines() or ["?"])[-1]
        raise RuntimeError(f"gcs sitl --vehicles {n} failed: {tail}")
    walls = []
    for i in range(n):
        d = out if n == 1 else out / f"vehicle{i + 1}"
        walls.append(json.loads((d / "summary.json").read_text())["wall_s"])
    return {"walls": walls, "total_s": total}


def _free_blocks(n: int) -> tuple[int, ...]:
    """Five bases b such that b .. b + n - 1 are free UDP ports (PX4's instance scheme): the
    plant, local gcs and api, and remote gcs and api ports."""
    import socket

    bases: list[int] = []
    candidate = 20000 + (os.getpid() * 37) % 20000
    while len(bases) < 5:
        socks = []
        try:
            for p in range(candidate, candidate + n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", p))
            bases.append(candidate)
        except OSError:
            pass
        finally:
            for s in socks:
                s.close()
        candidate += n + 7
    return tuple(bases)


def vehicle_sweep(plan: ScalingPlan, counts=VEHICLES) -> list[dict]:
    """One ``gcs sitl --vehicles N`` run per count."""
    from sim_bridge.scenario import load_scenario

    rate = load_scenario("paper").rate
    steps = plan.vehicle_s * rate
    out = []
    for n in counts:
        bench._log(f"scaling: {n} vehicle(s) in lockstep, {plan.vehicle_s:g} s each")
        with tempfile.TemporaryDirectory(prefix="gcs-scaling-") as d:
            res = _sitl_vehicles(n, plan.vehicle_s, Path(d) / "out")
        walls = res["walls"]
        rtfs = [plan.vehicle_s / w for w in walls]
        out.append({"vehicles": n, "rtf_each": rtfs, "rtf_min": min(rtfs),
                    "rtf_median": statistics.median(rtfs),
                    "aggregate_steps_per_s": n * steps / max(walls),
                    "total_s": res["total_s"]})
    return out


def worker_sweep(plan: ScalingPlan, counts=WORKERS) -> dict:
    """The benchmark campaign (groundstation.bench.campaign_spec) one by one, then on a local
    Dask cluster of each worker count."""
    n, d = plan.campaign_runs, plan.campaign_s
    bench._log(f"scaling: campaign of {n} x {d:g} s one by one")
    one = bench.campaign_one_by_one(n, d)
    pools = []
    for w in counts:
        bench._log(f"scaling: campaign of {n} x {d:g} s on {w} worker(s)")
        pools.append(bench.campaign_pool(n, d, w))
    return {"runs": n, "duration_s": d, "one_by_one": one, "pools": pools}


def _campaign_md(c: dict) -> list[str]:
    one = c["one_by_one"]
    lines = [
        "## Campaign workers (mode simulate)",
        "",
        f"`gcs campaign`'s engine on {c['runs']} runs of the paper for {c['duration_s']:g} s "
        "each (true mass drawn in [1.5, 2.5] kg, one run per Dask job), one by one in one "
        "process, then on a local Dask cluster of N worker processes; the cluster's start-up "
        "(workers started, the project imported on each) apart.",
        "",
        "| workers | flights/s | simulated s per wall s | speed-up over one by one | "
        "start-up [s] |",
        "|---|---|---|---|---|",
        f"| one by one | {one['flights_per_s']:.2f} | {one['sim_s_per_s']:.0f} | 1.00x | - |",
    ]
    for p in c["pools"]:
        lines.append(f"| {p['workers']} | {p['flights_per_s']:.2f} | {p['sim_s_per_s']:.0f} | "
                     f"{one['wall_s'] / p['wall_s']:.2f}x | {p['startup_s']:.1f} |")
    best = max(c["pools"], key=lambda p: p["flights_per_s"])
    lines += [
        "",
        f"The throughput is best at {best['workers']} worker(s) on {os.cpu_count()} CPUs: a "
        "flight is pure Python on one core, so workers add throughput up to the CPUs there "
        "are (less what other programs of the machine take) and no further; more workers "
        "than CPUs only take turns. Beyond one machine, `--scheduler` adds the CPUs of every "
        "machine whose `dask worker` joins the cluster.",
        "",
    ]
    return lines


def _markdown(rates: list[dict], vehicles: list[dict], plan: ScalingPlan, command: str,
              wall: float, campaign: dict | None = None) -> str:
    try:
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "?"
    lines = [
        "# Scaling: control rate and number of vehicles",
        "",
        f"Made by `{command}` on {time.strftime('%Y-%m-%d')} ({wall:.0f} s): "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}, load average at the end "
        f"{load}. Every point is one measurement of this run on a shared machine: compare "
        "points with each other, expect a few tens of per cent of noise between runs. The plot "
        "is [scaling.png](scaling.png); the numbers are also in scaling.json.",
        "",
        "## Control rate (paper scenario)",
        "",
        f"Lockstep: `gcs sitl paper --rate R` for {plan.lockstep_steps} control steps at every "
        "rate (fcu and sim-bridge pinned to one CPU, as `gcs sitl` flies by default). Real time: "
        f"`fcu --mode realtime --rate R` against `sim-bridge --realtime` for {plan.realtime_s:g} "
        "s of flight with two ground-station links streaming at 50 Hz (as `gcs bench` measures "
        "jitter); period error of the firmware's ticks, and its CPU use while flying.",
        "",
        "| rate [Hz] | lockstep steps/s | µs per step | lockstep real-time factor | "
        "RT period error p50 / p99 / max [µs] | RT overruns | RT firmware CPU |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rates:
        rt = r["realtime"]
        lines.append(f"| {r['rate_hz']} | {r['lockstep_steps_per_s']:.0f} | "
                     f"{r['lockstep_us_per_step']:.0f} | {r['lockstep_rtf']:.1f}x | "
                     f"{rt['p50']} / {rt['p99']} / {rt['max']} | {rt['overruns']} | "
                     f"{100 * rt['cpu']:.0f} % |")
    us = [r["lockstep_us_per_step"] for r in rates]
    cpu = [r["realtime"]["cpu"] for r in rates]
    lines += [
        "",
        f"Lockstep: {min(us):.0f}-{max(us):.0f} µs per step over the whole range. The control "
        "step, the plant step and the two datagrams cost the same at every rate; what the "
        "ground station records costs per simulated second (`gcs sitl` asks for the telemetry "
        "row every 20 ms of the firmware clock: one row per 2 steps at 100 Hz, per 40 at "
        "2000 Hz), so a step is dearer at low rates. The wall time per simulated second grows "
        "about linearly with the rate, and the real-time factor falls as 1/rate. Real time: the "
        f"firmware's CPU use grows from {100 * cpu[0]:.0f} % to {100 * cpu[-1]:.0f} % (the "
        "control step and the telemetry, plus polling awake for `--spin-us` before every "
        "tick); the period error is set by the machine's wake-up latency and by stalls of the "
        "whole virtual machine (the max column), not by the rate.",
        "",
        "## Number of vehicles (lockstep, default rate)",
        "",
        f"`gcs sitl paper --vehicles N --duration {plan.vehicle_s:g}`: N firmware-plant pairs, "
        "vehicle i on CPU i mod the CPU count, one ground station.",
        "",
        "| vehicles | aggregate steps/s | real-time factor per vehicle (min / median) | "
        "whole command [s] |",
        "|---|---|---|---|",
    ]
    for v in vehicles:
        lines.append(f"| {v['vehicles']} | {v['aggregate_steps_per_s']:.0f} | "
                     f"{v['rtf_min']:.1f}x / {v['rtf_median']:.1f}x | {v['total_s']:.1f} |")
    best = max(vehicles, key=lambda v: v["aggregate_steps_per_s"])
    lines += [
        "",
        f"The aggregate throughput peaks at {best['vehicles']} vehicle(s) "
        f"({best['aggregate_steps_per_s']:.0f} steps/s) on {os.cpu_count()} CPUs. With more "
        "pairs than CPUs the pairs take turns on each CPU (every switch between pairs costs "
        "caches), and the one ground-station process that records every vehicle's telemetry "
        "competes with them: each vehicle flies proportionally slower.",
        "",
    ]
    if campaign is not None:
        lines += _campaign_md(campaign)
    return "\n".join(lines)


def _plot(rates: list[dict], vehicles: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    hz = [r["rate_hz"] for r in rates]
    a.loglog(hz, [r["lockstep_rtf"] for r in rates], "o-", label="lockstep real-time factor")
    a.loglog(hz, [r["lockstep_steps_per_s"] / 1000 for r in rates], "s-",
             label="lockstep steps/s [thousands]")
    a.loglog(hz, [max(r["realtime"]["p99"], 1) for r in rates], "^-",
             label="real-time period error p99 [µs]")
    a.loglog(hz, [100 * r["realtime"]["cpu"] for r in rates], "v-",
             label="real-time firmware CPU [%]")
    a.set_xlabel("control rate [Hz]")
    a.set_title("cost against the control rate")
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=8)
    n = [v["vehicles"] for v in vehicles]
    b.plot(n, [v["aggregate_steps_per_s"] / 1000 for v in vehicles], "o-",
           label="aggregate steps/s [thousands]")
    b.plot(n, [v["rtf_median"] for v in vehicles], "s-", label="real-time factor per vehicle")
    b.set_xlabel("vehicles (lockstep, 500 Hz)")
    b.set_title("cost against the number of vehicles")
    b.set_xticks(n)
    b.grid(True, alpha=0.3)
    b.legend(fontsize=8)
    fig.tight_layout()
    import io

    from fcu.platform.atomic import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def run_scaling(out: Path, quick: bool) -> int:
    """Both sweeps; writes DIR/scaling.md, .png, .json and prints the markdown."""
    from fcu.platform.atomic import atomic_write_bytes

    plan = QUICK if quick else FULL
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rates = rate_sweep(plan)
    vehicles = vehicle_sweep(plan)
    campaign = worker_sweep(plan)
    wall = time.perf_counter() - t0
    command = "gcs bench --scaling" + (" --quick" if quick else "") + f" --out {out}"
    md = _markdown(rates, vehicles, plan, command, wall, campaign)
    _plot(rates, vehicles, out / "scaling.png")
    atomic_write_bytes(out / "scaling.json", (json.dumps(
        {"rates": rates, "vehicles": vehicles, "campaign": campaign}, indent=2) + "\n").encode())
    atomic_write_bytes(out / "scaling.md", md.encode())
    print(md)
    bench._log(f"wrote {out / 'scaling.md'}, scaling.png, scaling.json")
    return 0
