"""``gcs campaign SPEC.toml --out DIR [--workers N] [--scheduler tcp://HOST:PORT]``: fly every
run of a spec (groundstation.campaign.spec) on Dask, store each row as it finishes
(groundstation.campaign.store), then write the result table and its plots
(groundstation.campaign.results).

A bad spec, a bad option or a DIR holding another campaign: one error naming the field, exit 2,
nothing run or written. The same spec on the same DIR again flies only the runs not stored yet.
Exit 1 when the engine failed (stored rows kept), 130 on Ctrl-C (stored rows kept).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from concurrent.futures import CancelledError
from typing import Any

from fcu.platform.argtypes import int_range
from groundstation.campaign import store
from groundstation.campaign.runner import RunTask, crash_row, run_tasks
from groundstation.campaign.spec import CampaignSpec, load_spec
from groundstation.errors import UsageError
from groundstation.run_options import checked_out_dir, make_out_dir

SCHEDULER = re.compile(r"^tcp://[^\s:/]+:\d{1,5}$")


def tasks(spec: CampaignSpec, runs: list[int]) -> list[RunTask]:
    """The RunTasks of the given runs of a spec."""
    out = []
    for r in runs:
        p = spec.plan(r)
        out.append(RunTask(p.run, p.seed, p.values, spec.doc, spec.scenario_source, spec.mode,
                           spec.transient, spec.batch))
    return out


def fly_job(job: list[RunTask]) -> list[dict[str, Any]]:
    """A worker's job: its runs (batched where they can be, runner.run_tasks)."""
    return run_tasks(job)


def jobs_of(spec: CampaignSpec, todo: list[int], workers: int) -> list[list[RunTask]]:
    """The jobs of the runs to fly: in mode simulate with ``batch``, batches of up to ``chunk``
    runs, but no larger than the runs shared out over the ``workers``; otherwise one run each."""
    ts = tasks(spec, todo)
    size = 1
    if spec.mode == "simulate" and spec.batch:
        size = max(1, min(spec.chunk, math.ceil(len(ts) / max(1, workers))))
    return [ts[i:i + size] for i in range(0, len(ts), size)]


class _Bar:
    """The progress bar: runs done (of those to fly), lost, and the time left."""

    def __init__(self, total: int) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
        )

        self.progress = Progress(TextColumn("campaign"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("runs, {task.fields[lost]} lost"),
                                 TimeRemainingColumn(), console=Console(stderr=True),
                                 transient=True)
        self.task = self.progress.add_task("runs", total=total, lost=0)
        self.lost = 0

    def __enter__(self) -> _Bar:
        self.progress.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.progress.__exit__(*exc)

    def advance(self, rows: list[dict[str, Any]]) -> None:
        self.lost += sum(1 for r in rows if not r["ok"])
        self.progress.update(self.task, advance=len(rows), lost=self.lost)


def _fly(spec: CampaignSpec, st: store.RowStore, todo: list[int], client: Any) -> None:
    from groundstation.campaign import engine

    with _Bar(len(todo)) as bar:
        def on_rows(rows: list[dict[str, Any]]) -> None:
            st.append(rows)
            bar.advance(rows)

        workers = len(client.scheduler_info()["workers"])
        engine.execute(client, fly_job, jobs_of(spec, todo, workers), on_rows, crash_row)


def cmd_campaign(args: argparse.Namespace) -> int:
    """``gcs campaign``: every run of the spec; the table, summary and plots in --out."""
    spec = load_spec(args.spec)  # every check before anything runs or is written
    out = checked_out_dir(args.out)
    if args.scheduler is not None and not SCHEDULER.match(args.scheduler):
        raise UsageError(f"--scheduler must be tcp://HOST:PORT, got {args.scheduler!r}")
    store.check(out, spec.raw)
    from groundstation.campaign import engine, results

    workers = args.workers or engine.default_workers()
    todo_all = list(range(spec.total))
    t0 = time.perf_counter()
    client = cluster = None
    try:
        st = store.RowStore(make_out_dir(out), spec.raw)
        todo = [r for r in todo_all if r not in st.rows]
        where = args.scheduler or f"a local cluster of {workers} worker processes"
        how = (f"{spec.mode}, batched by up to {spec.chunk}" if spec.mode == "simulate"
               and spec.batch else f"{spec.mode}, one by one")
        print(f"campaign {spec.source}: {spec.total} runs, {len(st.rows)} stored, {len(todo)} "
              f"to fly ({how}) on {where}", flush=True)
        if todo:
            try:
                client, cluster = engine.connect(workers, args.scheduler)
            except OSError as e:
                print(f"gcs: error: campaign: cannot start the engine on {where}: {e}",
                      file=sys.stderr)
                return 1
            try:
                _fly(spec, st, todo, client)
            except (OSError, RuntimeError, CancelledError) as e:
                print(f"gcs: error: campaign: the engine failed ({type(e).__name__}: {e}); "
                      f"{len(st.rows)} finished runs are stored in {out}, the same command "
                      "goes on from there", file=sys.stderr)
                return 1
    finally:
        if client is not None:
            engine.close(client, cluster)
    rows = [st.rows[r] for r in todo_all]
    command = " ".join(["gcs campaign", args.spec, "--out", str(out)])
    files = results.write_all(out, spec, rows, command)
    lost = sum(1 for r in rows if not r["ok"])
    print(f"campaign: {len(rows)} runs ({len(todo)} flown now in "
          f"{time.perf_counter() - t0:.1f} s): {len(rows) - lost} flew the whole duration, "
          f"{lost} lost; outputs in {out}/: {', '.join(files)}")
    return 0


def add_parser(sub: Any) -> None:
    """Register ``gcs campaign`` on the ``gcs`` subparsers."""
    cp = sub.add_parser("campaign", help="fly a Monte Carlo campaign or a sweep of a scenario "
                        "on Dask (docs/campaigns.md)")
    cp.add_argument("spec", help="the campaign's spec, a TOML file")
    cp.add_argument("--out", required=True, help="output directory (the same again resumes)")
    cp.add_argument("--workers", type=int_range("--workers", 1, 1024), default=None,
                    metavar="N", help="worker processes of the local cluster (default: the "
                    "CPU count)")
    cp.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                    help="run on this existing Dask cluster instead of a local one")
    cp.set_defaults(func=cmd_campaign)
