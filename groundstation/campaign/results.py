"""A campaign's result table, one row per run in run order, written as DIR/runs.parquet,
DIR/runs.csv and DIR/summary.md (with the plots of groundstation.campaign.plots).

Columns: ``run``, ``seed``, the varied keys (``key``, or ``key.i`` per component of a vector),
the metrics (groundstation.campaign.runner.METRICS), ``sat_steps``, ``ok``, ``reason``,
``wall_s``. CSV floats are written in their shortest round-trip form.
"""

from __future__ import annotations

import csv
import io
import math
import statistics
from collections import Counter
from pathlib import Path
from typing import Any

from fcu.platform.atomic import atomic_write_bytes
from groundstation.analysis import failures as F
from groundstation.campaign.runner import METRICS

TAIL = ("sat_steps", "ok", "reason", "wall_s")


def columns(rows: list[dict[str, Any]]) -> list[str]:
    """The table's columns: run, seed, the key columns (as the rows have them), the metrics,
    then TAIL."""
    fixed = {"run", "seed", *METRICS, *TAIL}
    keys: dict[str, None] = {}
    for r in rows:
        keys.update((k, None) for k in r if k not in fixed)
    return ["run", "seed", *keys, *METRICS, *TAIL]


def key_columns(cols: list[str]) -> list[str]:
    """The varied-key columns of a table's columns."""
    return [c for c in cols if c not in {"run", "seed", *METRICS, *TAIL}]


def cell(x: Any) -> str:
    """A value as runs.csv writes it."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return repr(x)
    return "" if x is None else str(x)


def csv_bytes(rows: list[dict[str, Any]], cols: list[str]) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([cell(r.get(c)) for c in cols])
    return buf.getvalue().encode()


def write_parquet(path: Path, rows: list[dict[str, Any]], cols: list[str]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({c: [r.get(c) for r in rows] for c in cols})
    buf = pa.BufferOutputStream()
    pq.write_table(table, buf)
    atomic_write_bytes(path, buf.getvalue().to_pybytes())


def _fmt(x: Any) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def reason_kind(reason: str) -> str:
    """ground contact, divergence, refusal or crash (the reason's first words)."""
    for kind in (F.GROUND, F.DIVERGENCE, F.REFUSAL, F.CRASH):
        if reason.startswith(kind):
            return kind
    return reason


def summary_md(spec: Any, rows: list[dict[str, Any]], cols: list[str], plots: list[str],
               command: str) -> str:
    """DIR/summary.md: what was flown, how many runs were lost and why, the metrics' spread."""
    ok = [r for r in rows if r["ok"]]
    lost = Counter(reason_kind(r["reason"]) for r in rows if not r["ok"])
    lost_text = ", ".join(f"{k} {v}" for k, v in sorted(lost.items())) or "none"
    lines = [f"# Campaign {Path(spec.source).name}", "",
             f"`{command}`: scenario `{spec.scenario_source}`, mode {spec.mode}, "
             f"{spec.total} runs ({spec.runs} draws x {spec.grid_points} grid points), seed "
             f"{spec.seed}. Flew the whole duration: {len(ok)}; lost: {len(rows) - len(ok)} "
             f"({lost_text}).", ""]
    keys = key_columns(cols)
    if keys:
        lines += ["| varied key | min | max |", "|---|---|---|"]
        for k in keys:
            vals = [r[k] for r in rows if isinstance(r.get(k), (int, float))]
            if vals:
                lines.append(f"| `{k}` | {_fmt(min(vals))} | {_fmt(max(vals))} |")
        lines.append("")
    lines += ["Metrics over the runs that flew the whole duration (summary.json's names):", "",
              "| metric | min | median | max |", "|---|---|---|---|"]
    for m in (*METRICS, "sat_steps"):
        vals = [r[m] for r in ok if isinstance(r[m], (int, float)) and math.isfinite(r[m])]
        if vals:
            lines.append(f"| {m} | {_fmt(min(vals))} | {_fmt(statistics.median(vals))} | "
                         f"{_fmt(max(vals))} |")
    lines += ["", *[f"![{p}]({p})" for p in plots], ""]
    first = [r for r in rows if not r["ok"]][:20]
    if first:
        lines += ["Lost runs (the first 20):", "", "| run | " + " | ".join(keys) + " | reason |",
                  "|---|" + "---|" * len(keys) + "---|"]
        lines += [f"| {r['run']} | " + " | ".join(_fmt(r.get(k)) for k in keys)
                  + f" | {r['reason']} |" for r in first]
        lines.append("")
    return "\n".join(lines)


def write_all(out: Path, spec: Any, rows: list[dict[str, Any]], command: str) -> list[str]:
    """Write runs.parquet, runs.csv, the plots and summary.md; returns the file names."""
    from groundstation.campaign import plots

    rows = sorted(rows, key=lambda r: r["run"])
    cols = columns(rows)
    write_parquet(out / "runs.parquet", rows, cols)
    atomic_write_bytes(out / "runs.csv", csv_bytes(rows, cols))
    pngs = plots.draw_all(out, rows, key_columns(cols))
    atomic_write_bytes(out / "summary.md", summary_md(spec, rows, cols, pngs, command).encode())
    return ["runs.parquet", "runs.csv", "summary.md", *pngs]
