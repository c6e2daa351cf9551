"""``gcs simulate SCENARIO --batch FILE``: one scenario flown by many vehicles at once, each with
its own values.

FILE is a CSV table: a header of scenario keys (groundstation.campaign.keys: ``vehicle.m``,
``initial.r.2``, ``controller.c1``, ``speed.mode`` ...; a vector by its components), then one
line per vehicle with its values. Vehicle i's scenario is SCENARIO with line i's values put in,
validated as a file; all of them fly together where they can (groundstation.analysis.batch),
and DIR/batch.csv gets one row per vehicle: ``vehicle`` (the line's index, from 0), its values,
the metrics of a campaign's rows (groundstation.campaign.runner), ``sat_steps``, ``ok``,
``reason``, ``wall_s``.

A bad FILE (an unknown key, a value of the wrong kind, a vehicle whose scenario the schema
refuses) is one error naming the line and the column: exit 2, nothing flown or written.
"""

from __future__ import annotations

import copy
import csv
import tomllib
from pathlib import Path
from typing import Any

from groundstation.campaign import keys as K
from groundstation.campaign.results import TAIL
from groundstation.campaign.runner import METRICS, RunTask, scenario_doc
from groundstation.errors import UsageError
from sim_bridge.scenario import ScenarioError, parse_scenario, resolve


def _value(key: str, text: str) -> Any:
    kind = K.KEYS[key].kind
    if kind == "string":
        return text
    if kind == "bool":
        if text not in ("true", "false"):
            raise ValueError(f"must be true or false, got {text!r}")
        return text == "true"
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"must be a number, got {text!r}") from None


def _header(path: Path, header: list[str] | None) -> list[str]:
    if not header:
        raise UsageError(f"--batch {path}: empty (expected a header of scenario keys)")
    for col in header:
        info = K.key_info(col)
        if info is None or info.kind == "vector":
            why = ("a vector: give its components (key.0, key.1, key.2)" if info else
                   "not a scenario key (e.g. vehicle.m, initial.r.2, controller.c1)")
            raise UsageError(f"--batch {path}: column {col!r}: {why}")
    if len(set(header)) != len(header):
        raise UsageError(f"--batch {path}: a column is given twice")
    return header


def read_tasks(path: Path, scenario: str, duration: float | None,
               rate: float | None) -> list[RunTask]:
    """The vehicles of FILE as RunTasks of SCENARIO (``duration``/``rate`` [s]/[Hz] override
    the scenario's run), each vehicle's scenario checked; raises UsageError or ScenarioError."""
    label, data = resolve(scenario)
    doc = tomllib.loads(data.decode("utf-8"))
    for key, value in (("run.duration", duration), ("run.rate", rate)):
        if value is not None:
            K.set_key(doc, key, value)
    try:
        with open(path, newline="") as f:
            lines = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f"--batch {path}: cannot read: {e}") from None
    header = _header(path, lines[0] if lines else None)
    tasks = []
    for i, rec in enumerate(lines[1:]):
        where = f"--batch {path}:{i + 2}"
        if len(rec) != len(header):
            raise UsageError(f"{where}: {len(rec)} values for {len(header)} columns")
        values = {}
        for col, text in zip(header, rec):
            try:
                values[col] = _value(col, text.strip())
            except ValueError as e:
                raise UsageError(f"{where}: column {col}: {e}") from None
        task = RunTask(i, 0, values, doc, label, "simulate", None, True)
        try:
            parse_scenario(copy.deepcopy(scenario_doc(task)), f"{label} vehicle {i}")
        except (ScenarioError, ValueError) as e:
            raise UsageError(f"{where}: {e}") from None
        tasks.append(task)
    if not tasks:
        raise UsageError(f"--batch {path}: no vehicle (a header and at least one line)")
    return tasks


def columns(tasks: list[RunTask]) -> list[str]:
    """DIR/batch.csv's columns."""
    keys = list(tasks[0].values)
    return ["vehicle", *keys, *METRICS, *TAIL]


def table_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The runner's rows as batch.csv rows (``vehicle`` for ``run``, no seed)."""
    return [{"vehicle": r["run"], **{k: v for k, v in r.items() if k not in ("run", "seed")}}
            for r in rows]
