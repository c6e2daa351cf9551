"""A scenario file's dotted keys, as campaigns name what they change: ``vehicle.m``,
``initial.r`` (a vector) or ``initial.r.2`` (one of its components), ``controller.c1``,
``path.z.terms.0.a``, ``speed.mode``, ``run.duration`` ...

The keys are those of the scenario schema (sim_bridge.scenario): every row of the parameter
table (fcu.params, its ``key`` column) and of the plant's table (sim_bridge.plant.VEHICLE),
their vectors (``controller.J``, ``vehicle.J``), the initial state and the run. A value is put
into a parsed scenario document (``set_key``) and the document is then validated as a whole by
sim_bridge.scenario.parse_scenario, as a file would be.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from fcu import params as ptable
from fcu.platform.argtypes import RATE_HZ
from sim_bridge.plant import VEHICLE

VECTOR = 3  # components of a vector key


@dataclass(frozen=True)
class KeyInfo:
    """What a key holds: ``kind`` "number", "vector" (3 numbers), "string" (one of
    ``choices``) or "bool"; numbers and vector components within [lo, hi] where the tables
    bound them (None: checked when the scenario is parsed)."""

    kind: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()


def _table_keys() -> dict[str, KeyInfo]:
    out: dict[str, KeyInfo] = {}
    for p in (*ptable.PARAMS, *VEHICLE):
        base, _, last = p.key.rpartition(".")
        if p.key == "speed.mode":
            out[p.key] = KeyInfo("string", choices=tuple(ptable.SPEED_MODES))
        elif last == "f" and p.key.startswith("path."):
            names = tuple(n for n in ptable.FUNCTION_CODES if n != "off")
            out[p.key] = KeyInfo("string", choices=names)
        elif last.isdigit() and not base.startswith("path."):  # controller.J.0, vehicle.J.1
            out[p.key] = KeyInfo("number", p.lo, p.hi)
            out[base] = KeyInfo("vector", p.lo, p.hi)
        else:
            out[p.key] = KeyInfo("number", p.lo, p.hi)
    return out


def _other_keys() -> dict[str, KeyInfo]:
    out = {"initial.stand": KeyInfo("bool"), "run.duration": KeyInfo("number", 0.0, None),
           "run.rate": KeyInfo("number", RATE_HZ[0], RATE_HZ[1])}
    for v in ("r", "v", "eta", "omega"):
        out[f"initial.{v}"] = KeyInfo("vector")
        for i in range(VECTOR):
            out[f"initial.{v}.{i}"] = KeyInfo("number")
    return out


KEYS: dict[str, KeyInfo] = {**_table_keys(), **_other_keys()}


def key_info(key: str) -> KeyInfo | None:
    """What ``key`` holds, or None if the scenario schema has no such key."""
    return KEYS.get(key)


def value_problem(key: str, value: Any) -> str | None:
    """Why ``value`` cannot be the value of ``key`` (its kind, or a range of the tables), or
    None. Ranges that depend on other values are the scenario parser's to check."""
    info = KEYS[key]
    if info.kind == "bool":
        return None if isinstance(value, bool) else f"must be true or false, got {value!r}"
    if info.kind == "string":
        if value in info.choices:
            return None
        return f"must be one of {', '.join(info.choices)}, got {value!r}"
    if info.kind == "vector":
        if not isinstance(value, list) or len(value) != VECTOR:
            return f"must be a list of {VECTOR} numbers, got {value!r}"
        return next(filter(None, (_number_problem(info, x) for x in value)), None)
    return _number_problem(info, value)


def _number_problem(info: KeyInfo, x: Any) -> str | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return f"must be a number, got {x!r}"
    if info.lo is not None and x < info.lo or info.hi is not None and x > info.hi:
        lo = "-inf" if info.lo is None else f"{info.lo:g}"
        hi = "inf" if info.hi is None else f"{info.hi:g}"
        return f"{x!r} is outside the key's range [{lo}, {hi}]"
    return None


def set_key(doc: dict, key: str, value: Any) -> None:
    """Put ``value`` at dotted ``key`` of a parsed scenario document, in place: tables are made
    where the document has none (``landing.speed`` without a [landing] table), a number in a
    dotted part indexes a list (``initial.r.2``, ``path.x.terms.0.a``), which must exist in the
    document. Raises ValueError naming what is missing."""
    parts = key.split(".")
    node: Any = doc
    for i, part in enumerate(parts[:-1]):
        node = _child(node, part, ".".join(parts[: i + 1]), parts[i + 1].isdigit())
    last = parts[-1]
    if isinstance(node, list):
        node[_index(node, last, key)] = copy.deepcopy(value)
    else:
        node[last] = copy.deepcopy(value)


def _child(node: Any, part: str, where: str, list_next: bool) -> Any:
    if isinstance(node, list):
        return node[_index(node, part, where)]
    if part not in node:
        if list_next:
            raise ValueError(f"{where}: the scenario has no {where} whose component to set; "
                             f"set {where} itself")
        node[part] = {}
    child = node[part]
    if not isinstance(child, (dict, list)):
        raise ValueError(f"{where}: is a value in the scenario, not a table")
    return child


def _index(node: list, part: str, where: str) -> int:
    if not part.isdigit() or int(part) >= len(node):
        raise ValueError(f"{where}: the scenario's list has {len(node)} entries; the key "
                         "indexes one it does not have")
    return int(part)


def columns(key: str, value: Any) -> dict[str, Any]:
    """The result columns of a key's value: the key itself, or ``key.i`` per component of a
    vector (the same dotted names a campaign can vary one component by)."""
    if isinstance(value, list):
        return {f"{key}.{i}": x for i, x in enumerate(value)}
    return {key: value}
