"""One run of a campaign, as a worker flies it: the run's scenario built and validated like a
file, flown (``mode = "simulate"``: groundstation.analysis.simulate in this process; ``"sitl"``:
groundstation.sitl.fly, fcu and sim-bridge processes in lockstep on free ports of its own), and
reduced to one result row.

A row: ``run``, ``seed``, the values the run set (one column per key, ``key.i`` per component of
a vector), the metrics (METRICS: as summary.json names them, groundstation.analysis.telemetry),
``sat_steps``, ``ok``, ``reason`` and ``wall_s``. A run is lost by the rules of
groundstation.analysis.failures (ground contact, divergence); a scenario the schema or the
firmware's checks refuse is a "refusal", a run that raised or whose processes failed a "crash".
The metrics of a lost run are those of the rows it flew until then (NaN when it flew none).
"""

from __future__ import annotations

import copy
import math
import re
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from groundstation.analysis import failures as F
from groundstation.analysis import telemetry
from groundstation.campaign import keys as K
from groundstation.run_options import default_transient
from sim_bridge.scenario import Scenario, ScenarioError, parse_scenario

METRICS = ("t_end", "m_hat_final", "pos_err_rms", "pos_err_max", "att_err_rms", "att_err_max",
           "speed_err_max", "tilt_max", "thrust_max")
SAT_STEPS = re.compile(r"saturated steps (\d+)")
PORT_TRIES = 3  # a port taken between choosing it and binding it: the flight starts again


@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run: the run's plan and the campaign's scenario document
    (with the overrides), where it came from, the mode, the transient (None: default) and
    whether simulate runs fly batched (groundstation.analysis.batch)."""

    run: int
    seed: int
    values: dict[str, Any]
    doc: dict
    source: str
    mode: str
    transient: float | None
    batch: bool = True


def scenario_doc(task: RunTask) -> dict:
    """The run's scenario document: the campaign's with the run's values (a copy)."""
    doc = copy.deepcopy(task.doc)
    for key, value in task.values.items():
        K.set_key(doc, key, value)
    return doc


def scenario_of(task: RunTask) -> Scenario:
    """The run's scenario, validated as a file; raises ScenarioError or ValueError."""
    return parse_scenario(scenario_doc(task), f"{task.source} run {task.run}")


def key_columns(values: dict[str, Any]) -> dict[str, Any]:
    """The result columns of a run's values (keys.columns of each)."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        out.update(K.columns(key, value))
    return out


def metrics(rows: list, sc: Scenario, transient: float) -> dict[str, float]:
    """METRICS of a flight's telemetry rows (NaN for a flight of no rows)."""
    if not rows:
        return {m: math.nan for m in METRICS}
    cols = {c: [r[i] for r in rows] for i, c in enumerate(telemetry.COLUMNS)}
    s = telemetry.summary(cols, sc.plant.m, transient)
    return {m: s[m] for m in METRICS}


def _row(task: RunTask) -> dict[str, Any]:
    return {"run": task.run, "seed": task.seed, **key_columns(task.values)}


def _transient(task: RunTask, sc: Scenario) -> float:
    return task.transient if task.transient is not None else default_transient(sc.duration)


def run_task(task: RunTask) -> dict[str, Any]:
    """Fly one run; its result row (never raises for a run's own failure)."""
    t0 = time.perf_counter()
    row = _row(task)
    try:
        sc = scenario_of(task)
    except (ScenarioError, ValueError) as e:
        return _finish(row, {m: math.nan for m in METRICS}, 0, f"{F.REFUSAL}: {e}", t0)
    transient = _transient(task, sc)
    try:
        if task.mode == "sitl":
            rows, sat_steps, failure = fly_sitl(sc, scenario_doc(task))
        else:
            rows, sat_steps, failure = fly_simulate(sc)
    except Exception as e:  # noqa: BLE001 - a run that raised is a crash row, not a dead worker
        return _finish(row, {m: math.nan for m in METRICS}, 0,
                       f"{F.CRASH}: {type(e).__name__}: {e}", t0)
    return _finish(row, metrics(rows, sc, transient), sat_steps, failure or "", t0)


def _finish(row: dict, m: dict, sat_steps: int, reason: str, t0: float,
            wall: float | None = None) -> dict[str, Any]:
    row.update(m)
    row.update({"sat_steps": int(sat_steps), "ok": not reason, "reason": reason,
                "wall_s": time.perf_counter() - t0 if wall is None else wall})
    return row


def crash_row(task: RunTask, reason: str) -> dict[str, Any]:
    """The row of a run that could not be flown at all (its job killed its workers)."""
    return _finish(_row(task), {m: math.nan for m in METRICS}, 0, reason, 0.0, 0.0)


def run_tasks(tasks: list[RunTask], min_batch: int | None = None) -> list[dict[str, Any]]:
    """Fly runs; their rows in the same order. Runs in mode simulate with ``batch`` fly together
    wherever they can (groundstation.analysis.batch: same rate, duration and path structure, no
    waypoint mission) and are at least ``min_batch`` (default batch.MIN_BATCH: fewer fly faster
    alone), the others one by one (``run_task``). A batched run's ``wall_s`` is its share of its
    batch's wall time."""
    from groundstation.analysis.batch import MIN_BATCH, batch_key, batchable, fly_batch

    least = MIN_BATCH if min_batch is None else min_batch
    rows: dict[int, dict[str, Any]] = {}
    groups: dict[tuple, list[tuple[RunTask, Scenario]]] = {}
    for task in tasks:
        if task.mode != "simulate" or not task.batch:
            rows[task.run] = run_task(task)
            continue
        try:
            sc = scenario_of(task)
        except (ScenarioError, ValueError):
            rows[task.run] = run_task(task)  # the refusal row
            continue
        if not batchable(sc):
            rows[task.run] = run_task(task)
            continue
        groups.setdefault(batch_key(sc, sc.duration, sc.rate), []).append((task, sc))
    for (_, duration, *_), items in groups.items():
        if len(items) < least:
            rows.update((task.run, run_task(task)) for task, _ in items)
            continue
        t0 = time.perf_counter()
        scs = [sc for _, sc in items]
        res = fly_batch(scs, duration, scs[0].rate, [_transient(t, sc) for t, sc in items])
        wall = (time.perf_counter() - t0) / len(items)
        for (task, _), r in zip(items, res):
            rows[task.run] = _finish(_row(task), {m: r[m] for m in METRICS}, r["sat_steps"],
                                     r["failure"] or "", t0, wall)
    return [rows[t.run] for t in tasks]


def fly_simulate(sc: Scenario) -> tuple[list, int, str | None]:
    """One run in this process: (rows, saturated steps, failure or None)."""
    from groundstation.analysis.simulate import fly

    f = fly(sc, sc.duration, sc.rate)
    return f.rows, f.sat_steps, f.failure


def fly_sitl(sc: Scenario, doc: dict) -> tuple[list, int, str | None]:
    """One run through fcu and sim-bridge processes in lockstep, on free ports of its own, in a
    temporary folder: (the firmware's onboard rows up to the first that loses the flight, the
    firmware's saturated steps over its whole flight, failure or None)."""
    import tomli_w

    from groundstation.launcher import Ports, ProcessDied, busy_port, free_ports
    from groundstation.sitl import Flight, fly

    with tempfile.TemporaryDirectory(prefix="gcs-campaign-") as d:
        work = Path(d)
        spec = work / "scenario.toml"
        spec.write_bytes(tomli_w.dumps(doc).encode())
        for attempt in range(PORT_TRIES):
            ports = Ports(*free_ports(3))
            if busy_port([ports]):
                continue
            flight = Flight(sc, str(spec), work / f"flight{attempt}", sc.duration, sc.rate,
                            False, ports, cpu=_worker_cpu())
            try:
                res = fly(flight)
                break
            except ProcessDied as e:
                if "Address already in use" not in str(e) or attempt == PORT_TRIES - 1:
                    raise
        else:
            raise RuntimeError(f"no free UDP ports for the stack in {PORT_TRIES} tries")
        m = SAT_STEPS.search(res["fcu_exit"])
        if m is None:
            raise RuntimeError(f"no saturated-steps count in the firmware's exit line: "
                               f"{res['fcu_exit']!r}")
        rows, failure = F.truncate(res["rows"])
        return rows, int(m.group(1)), failure


def _worker_cpu() -> int | None:
    """The CPU for a lockstep pair flown by this worker (a local pool's worker i: CPU i mod the
    CPU count, as gcs sitl pins vehicle i); None outside a numbered worker."""
    from groundstation.launcher import lockstep_cpu

    try:
        from distributed import get_worker

        name = get_worker().name
    except (ImportError, ValueError):
        return None
    if isinstance(name, str) and name.isdigit():
        name = int(name)
    return lockstep_cpu(name) if isinstance(name, int) else None
