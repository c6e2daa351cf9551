"""QGroundControl's ``.params`` text format, shared by the firmware's parameter store and the
ground station (``gcs param save|load``).

A file is a header of ``#`` comment lines, as QGroundControl writes it::

    # Onboard parameters for Vehicle 1
    #
    # Stack: PX4 Pro
    # Vehicle: Multi-Rotor
    # Version: maneuver-sitl 0.1.0
    #
    # MAV ID  COMPONENT ID  PARAM NAME  VALUE (TYPE)

followed by one tab-separated line per parameter::

    sysid<TAB>compid<TAB>NAME<TAB>VALUE<TAB>TYPE

with TYPE the MAV_PARAM_TYPE number (9 REAL32, 6 INT32; the other MAVLink integer types 1-8
and 10 REAL64 are read too). Floats are written in ``repr`` form (the shortest text that reads
back as the same double, so a float32 value survives exactly), integers as integers. Values
carry the parameter's own unit (see ``fcu.params``).

Writing is atomic (temporary file in the same folder, fsync, rename). Fault injection for
crash tests: with the environment variable ``FCU_FAULT_SAVE_STALL`` set to a number of seconds,
``write_params`` sleeps that long after the temporary file has been written and fsynced and
before the rename (so a test can kill the process at exactly that point). Reading raises
``ValueError("path:line: reason")`` on a malformed line; unknown parameter names are returned
as they are (whether they are acceptable is the caller's business).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

from fcu.params import BY_NAME
from fcu.platform.atomic import atomic_write_bytes

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9

#: MAV_PARAM_TYPE numbers this module reads, and their names.
PARAM_TYPES: dict[int, str] = {
    1: "UINT8", 2: "INT8", 3: "UINT16", 4: "INT16", 5: "UINT32", 6: "INT32", 7: "UINT64",
    8: "INT64", 9: "REAL32", 10: "REAL64",
}
_FLOAT_TYPES = (9, 10)

HEADER_COLUMNS = "# MAV ID  COMPONENT ID  PARAM NAME  VALUE (TYPE)"


@dataclass(frozen=True, slots=True)
class ParamEntry:
    """One parameter line of a ``.params`` file (``line`` is its 1-based line number)."""

    sysid: int
    compid: int
    name: str
    value: float
    type: int
    line: int


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("maneuver-sitl")
    except Exception:  # noqa: BLE001 - not installed: the header line is informational only
        return "dev"


def param_type_for(name: str, value: float) -> int:
    """The MAV_PARAM_TYPE a value is written with: from the parameter table for a known name,
    else INT32 for a Python ``int`` and REAL32 for anything else."""
    p = BY_NAME.get(name)
    if p is not None:
        return MAV_PARAM_TYPE_INT32 if p.kind == "i" else MAV_PARAM_TYPE_REAL32
    if isinstance(value, int) and not isinstance(value, bool):
        return MAV_PARAM_TYPE_INT32
    return MAV_PARAM_TYPE_REAL32


def format_value(value: float, ptype: int) -> str:
    """Render one value: integers as integers, floats in ``repr`` form. Raises ValueError for a
    non-finite value or a non-integral value of an integer type."""
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"value {value!r} is not finite")
    if ptype in _FLOAT_TYPES:
        return repr(v)
    if v != int(v):
        raise ValueError(f"value {value!r} is not an integer but the type is "
                         f"{PARAM_TYPES.get(ptype, ptype)}")
    return str(int(v))


def format_params(values: Mapping[str, float], sysid: int = 1, compid: int = 1) -> str:
    """Render ``{name: value}`` as ``.params`` text (QGroundControl's header, names in the given
    order). Raises ValueError for a name that cannot be written or a bad value."""
    lines = [
        f"# Onboard parameters for Vehicle {sysid}",
        "#",
        "# Stack: PX4 Pro",
        "# Vehicle: Multi-Rotor",
        f"# Version: maneuver-sitl {_version()}",
        "#",
        HEADER_COLUMNS,
    ]
    for name, value in values.items():
        if not name or len(name) > 16 or any(c.isspace() or c == "#" for c in name):
            raise ValueError(f"cannot write parameter name {name!r}")
        ptype = param_type_for(name, value)
        try:
            text = format_value(value, ptype)
        except ValueError as e:
            raise ValueError(f"{name}: {e}") from None
        lines.append(f"{sysid}\t{compid}\t{name}\t{text}\t{ptype}")
    return "\n".join(lines) + "\n"


#: Environment variable: seconds ``write_params`` stalls between the fsync of the temporary
#: file and the rename (fault injection for crash tests; unset, empty or <= 0: no stall).
FAULT_SAVE_STALL_ENV = "FCU_FAULT_SAVE_STALL"


def _fault_save_stall() -> float:
    try:
        s = float(os.environ.get(FAULT_SAVE_STALL_ENV, "") or 0.0)
    except ValueError:
        return 0.0
    return s if math.isfinite(s) and s > 0 else 0.0


def write_params(path: Path | str, values: Mapping[str, float], sysid: int = 1,
                 compid: int = 1) -> None:
    """Write ``{name: value}`` to ``path`` in ``.params`` format, atomically (see the module
    docstring for the ``FCU_FAULT_SAVE_STALL`` fault-injection hook)."""
    data = format_params(values, sysid, compid).encode("utf-8")
    stall = _fault_save_stall()
    atomic_write_bytes(Path(path), data,
                       before_rename=(lambda: time.sleep(stall)) if stall else None)


def _parse_int(field: str, what: str, lo: int, hi: int) -> int:
    try:
        v = int(field)
    except ValueError:
        raise ValueError(f"{what} {field!r} is not an integer") from None
    if not lo <= v <= hi:
        raise ValueError(f"{what} {v} is outside [{lo}, {hi}]")
    return v


def _parse_line(line: str) -> tuple[int, int, str, float, int]:
    fields = [f.strip() for f in line.split("\t")]
    if len(fields) != 5:
        raise ValueError(f"expected 5 tab-separated fields (sysid, compid, name, value, type), "
                         f"got {len(fields)}")
    s_sys, s_comp, name, s_value, s_type = fields
    sysid = _parse_int(s_sys, "sysid", 0, 255)
    compid = _parse_int(s_comp, "compid", 0, 255)
    if not name:
        raise ValueError("empty parameter name")
    if len(name) > 16:
        raise ValueError(f"parameter name {name!r} is longer than 16 characters")
    ptype = _parse_int(s_type, "type", 0, 255)
    if ptype not in PARAM_TYPES:
        raise ValueError(f"unknown type {ptype} (MAV_PARAM_TYPE: 9 REAL32, 6 INT32)")
    try:
        value = float(s_value)
    except ValueError:
        raise ValueError(f"value {s_value!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"value {s_value!r} is not a finite number")
    if ptype in _FLOAT_TYPES:
        return sysid, compid, name, value, ptype
    if value != int(value):
        raise ValueError(f"value {s_value!r} is not an integer but the type is "
                         f"{PARAM_TYPES[ptype]}")
    return sysid, compid, name, int(value), ptype


def _scan(lines: Iterable[tuple[int, str | None]]) -> Iterator[tuple[int, ParamEntry | str]]:
    """Each parameter line of ``lines`` ((line number, text or None if it is not UTF-8)) as
    (line number, its entry, or the reason it is not one)."""
    for lineno, raw in lines:
        if raw is None:
            yield lineno, "not UTF-8 text"
            continue
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        try:
            sysid, compid, name, value, ptype = _parse_line(raw.rstrip("\r\n"))
        except ValueError as e:
            shown = line if len(line) <= 40 else line[:37] + "..."
            yield lineno, f"{e}: {shown!r}"
            continue
        yield lineno, ParamEntry(sysid, compid, name, value, ptype, lineno)


def parse_entries(text: str, source: str = "<string>") -> list[ParamEntry]:
    """Parse ``.params`` text; ``source`` names it in errors (ValueError ``source:line:
    reason`` on the first malformed line)."""
    out: list[ParamEntry] = []
    for lineno, e in _scan(enumerate(text.splitlines(), start=1)):
        if isinstance(e, str):
            raise ValueError(f"{source}:{lineno}: {e}")
        out.append(e)
    return out


def read_store(path: Path | str) -> tuple[list[ParamEntry], list[str]]:
    """Every sound parameter line of a ``.params`` file, and one problem (``path:line:
    reason: 'the line'``) per line that is not: a malformed line costs that line only. Raises
    OSError if the file cannot be read."""
    def decoded(data: bytes) -> Iterator[tuple[int, str | None]]:
        for lineno, raw in enumerate(data.split(b"\n"), start=1):
            try:
                yield lineno, raw.decode("utf-8")
            except UnicodeDecodeError:
                yield lineno, None

    entries: list[ParamEntry] = []
    problems: list[str] = []
    for lineno, e in _scan(decoded(Path(path).read_bytes())):
        if isinstance(e, str):
            problems.append(f"{path}:{lineno}: {e}")
        else:
            entries.append(e)
    return entries, problems


def keep_aside(path: Path, now: float | None = None) -> Path:
    """Copy ``path`` to ``path.bad-<UTC time>`` (atomically, never over an earlier copy) and
    return the copy's path: what a store keeps of a file it could not read whole, before
    anything overwrites it."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(time.time() if now is None else now))
    dest = path.with_name(f"{path.name}.bad-{stamp}")
    n = 1
    while dest.exists():
        n += 1
        dest = path.with_name(f"{path.name}.bad-{stamp}-{n}")
    atomic_write_bytes(dest, path.read_bytes())
    return dest


def read_entries(path: Path | str) -> list[ParamEntry]:
    """Read every parameter line of a ``.params`` file (with ids, types and line numbers).
    Raises OSError if it cannot be read, ValueError on a malformed line."""
    data = Path(path).read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        lineno = data[: e.start].count(b"\n") + 1
        raise ValueError(f"{path}:{lineno}: not UTF-8 text") from None
    return parse_entries(text, str(path))


def read_params(path: Path | str) -> dict[str, float]:
    """Read a ``.params`` file into ``{name: value}`` (int for integer types, float else).
    Raises ValueError on a malformed line or a name given twice."""
    out: dict[str, float] = {}
    first: dict[str, int] = {}
    for e in read_entries(path):
        if e.name in out:
            raise ValueError(f"{path}:{e.line}: parameter {e.name} given twice "
                             f"(first on line {first[e.name]})")
        out[e.name] = e.value
        first[e.name] = e.line
    return out
