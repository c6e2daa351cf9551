"""The firmware's side of the MAVLink parameter protocol, as PX4 implements it
(https://mavlink.io/en/services/parameter.html).

* PARAM_REQUEST_LIST: every parameter is streamed as PARAM_VALUE, index 0..count-1 in table
  order (``fcu.params.PARAMS``), paced by ``tick(now)``: at most ``burst`` messages per tick and
  ticks at least ``interval`` seconds apart. A new list request from the same address restarts
  that address's stream; lists to different addresses run side by side.
* PARAM_REQUEST_READ: by name (param_index -1) or by index; an unknown name or index gets no
  PARAM_VALUE but a STATUSTEXT (warning) ``unknown parameter NAME``.
* PARAM_SET: always answered with PARAM_VALUE: the new value if accepted, the current (old)
  value if refused, plus a STATUSTEXT (warning) giving the reason. An unknown name gets the
  STATUSTEXT only.

Values are held as what the wire carries: REAL32 parameters as the float32-rounded value
(a Python float), INT32 parameters as Python ints. INT32 values travel in PARAM_VALUE /
PARAM_SET's float field bytewise, as PX4 does: the four bytes of the little-endian int32,
reinterpreted as a float32.

Accepted changes are persisted atomically to the store file (``fcu.mavlink.params_file`` format) and
reported through ``on_change``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from fcu import params as P
from fcu.mavlink.params_file import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    ParamEntry,
    keep_aside,
    read_store,
    write_params,
)
from fcu.mavlink.text import (
    c_string,
    f32,
    f32_str,
    int32_to_wire,
    statustext_messages,
    wire_to_int32,
)

Addr = Any  # whatever the link's send() takes as a destination, e.g. (host, port)
SendFn = Callable[[mavlink.MAVLink_message, Addr], Any]

def _type_name(t: int) -> str:
    e = mavlink.enums.get("MAV_PARAM_TYPE", {}).get(t)
    return e.name.removeprefix("MAV_PARAM_TYPE_") if e is not None else f"type {t}"


class ParamServer:
    """The parameter table of one MAVLink component, served over the parameter protocol.

    ``store_path``: the ``.params`` file values are loaded from (if it exists) and saved to on
    every accepted change (None: nothing is persisted). ``sysid``/``compid``: this component's
    MAVLink identity (requests for other targets are not handled). ``send(msg, addr)`` sends one
    message; ``on_change(values)`` is called with a copy of all values after an accepted change.
    ``burst``: most PARAM_VALUEs of list streams per tick; ``interval``: least time between two
    sending ticks [s].

    ``locked``: optional hook ``name -> reason | None``; a reason refuses any change of that
    parameter (e.g. the path while a maneuver is flying). ``check``: optional whole-table check
    beyond the ranges, ``(values, changed name or None) -> reason | None`` (the firmware passes
    fcu.modules.navigator.param_path.table_problem, the path's Assumption 1).
    ``warnings``: what went wrong loading or saving the store (strings, newest last);
    ``load_problems``: the bad entries found at load (the sound ones are kept; a store with
    bad entries is first copied to ``FILE.bad-<time>``). ``on_store_error(reason or None)``:
    called when a save fails (with the reason, before the PARAM_VALUE echo is sent) and when
    a later save succeeds again (None).
    """

    def __init__(self, store_path: Path | str | None, sysid: int, compid: int = 1,
                 send: SendFn | None = None,
                 on_change: Callable[[dict[str, float]], None] | None = None,
                 burst: int = 10, interval: float = 0.002,
                 locked: Callable[[str], str | None] | None = None,
                 check: Callable[[dict[str, float], str | None], str | None] | None = None,
                 on_store_error: Callable[[str | None], None] | None = None) -> None:
        if send is None:
            raise TypeError("ParamServer needs a send(msg, addr) callable")
        self.store_path = Path(store_path) if store_path is not None else None
        self.sysid = sysid
        self.compid = compid
        self.send = send
        self.on_change = on_change
        self.burst = max(1, int(burst))
        self.interval = float(interval)
        self.locked = locked
        self.check = check
        self.warnings: list[str] = []
        #: what went wrong reading the store, reported at start-up and to each new peer
        self.load_problems: list[str] = []
        self.save_error: str | None = None  # why the last save failed (None: saved)
        self.on_store_error = on_store_error
        self._index = {p.name: i for i, p in enumerate(P.PARAMS)}
        self._values: dict[str, float] = {p.name: self._wire_value(p, p.default)
                                          for p in P.PARAMS}
        self._streams: dict[Addr, int] = {}  # addr -> next index of its list stream
        self._next_tick = -math.inf
        self._text_ids = itertools.cycle(range(1, 65536))
        self._load()

    # -- values --------------------------------------------------------------------------
    @property
    def count(self) -> int:
        """Number of parameters (param_count)."""
        return len(P.PARAMS)

    @property
    def values(self) -> dict[str, float]:
        """A copy of ``{name: value}`` (float32-rounded floats, ints for INT32 parameters)."""
        return dict(self._values)

    def get(self, name: str) -> float:
        """The current value of ``name`` (KeyError if there is no such parameter)."""
        return self._values[name]

    def streaming(self) -> bool:
        """True while a list stream is still sending."""
        return bool(self._streams)

    @staticmethod
    def _wire_value(p: P.ParamDef, value: float) -> float:
        return int(value) if p.kind == "i" else f32(float(value))

    @staticmethod
    def _check_value(p: P.ParamDef, v: float) -> float:
        """The value as the table's checks should see it: the decimal the float32 stands for
        (what was typed), moved onto a bound it only exceeds by float32 rounding."""
        if p.kind == "i":
            return v
        d = float(f32_str(v))
        if f32(p.lo) <= v <= f32(p.hi):
            d = min(max(d, p.lo), p.hi)
        return d

    def _table_problem(self, values: dict[str, float], changed: str | None) -> str | None:
        """Why the full table ``values`` is unacceptable, or None."""
        check = {n: self._check_value(P.BY_NAME[n], v) for n, v in values.items()}
        errors = P.validate(check)
        if errors:
            return "; ".join(errors)
        return self.check(check, changed) if self.check is not None else None

    def _refusal(self, p: P.ParamDef, v: float) -> str | None:
        """Why ``v`` (wire-rounded) is not acceptable for ``p`` on its own, or None."""
        if isinstance(v, float) and not math.isfinite(v):
            return f"{p.name}: {v!r} is not a finite number"
        c = self._check_value(p, v)
        if not (p.lo <= c <= p.hi):
            shown = str(v) if p.kind == "i" else f32_str(v)
            return f"{p.name}: {shown} is outside [{p.lo:g}, {p.hi:g}]"
        reason = p.check(c)
        return f"{p.name}: {reason}" if reason else None

    def set(self, name: str, value: float) -> str | None:
        """Set one parameter as a PARAM_SET would (without MAVLink); None if accepted, else the
        reason it was refused (the value is then unchanged)."""
        p = P.BY_NAME.get(name)
        if p is None:
            return f"unknown parameter {name}"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{name}: {value!r} is not a number"
        if not math.isfinite(value):
            return f"{name}: {value!r} is not a finite number"
        if p.kind == "i":
            if float(value) != int(value):
                return f"{name}: {value!r} is not an integer"
            v: float = int(value)
        else:
            v = f32(float(value))
            if not math.isfinite(v):  # finite double beyond float32's range
                return f"{name}: {value!r} does not fit a float32"
        return self._apply(p, v)

    def _apply(self, p: P.ParamDef, v: float) -> str | None:
        old = self._values[p.name]
        if v == old and type(v) is type(old):
            return None  # a retransmitted set: nothing to check, nothing to save
        reason = self._refusal(p, v)
        if reason:
            return reason
        if self.locked is not None:
            reason = self.locked(p.name)
            if reason:
                return f"{p.name}: {reason}"
        new = dict(self._values)
        new[p.name] = v
        reason = self._table_problem(new, p.name)
        if reason:
            return reason if reason.startswith(p.name) else f"{p.name}: {reason}"
        self._values = new
        failed_before = self.save_error is not None
        error = self._save()
        if self.on_store_error is not None and (error is not None or failed_before):
            self.on_store_error(error)
        if self.on_change is not None:
            self.on_change(dict(new))
        return None

    # -- store ---------------------------------------------------------------------------
    def _load(self) -> None:
        """Read the store entry by entry: sound entries are kept, every bad one is reported
        (``load_problems``), and a store with problems is kept aside (``FILE.bad-<time>``)
        before any save can overwrite it."""
        path = self.store_path
        if path is None or not path.exists():
            return
        try:
            entries, problems = read_store(path)
        except OSError as e:
            self._store_problem(f"parameter store {path} unreadable, using defaults: "
                                f"{e.strerror or e}")
            return
        values = dict(self._values)
        for e in entries:
            reason = self._entry_problem(e)
            if reason:
                problems.append(f"{path}:{e.line}: {reason}; skipped")
            else:
                values[e.name] = self._wire_value(P.BY_NAME[e.name], e.value)
        reason = self._table_problem(values, None)
        if reason:
            problems.append(f"{path}: the stored values are not a valid table ({reason}); "
                            "using defaults")
            values = dict(self._values)
        self._values = values
        if problems:
            self._report_load(path, problems)

    def _entry_problem(self, e: ParamEntry) -> str | None:
        p = P.BY_NAME.get(e.name)
        if p is None:
            return f"unknown parameter {e.name}"
        want = MAV_PARAM_TYPE_INT32 if p.kind == "i" else MAV_PARAM_TYPE_REAL32
        if e.type != want:
            return f"{e.name} has type {_type_name(e.type)}, expected {_type_name(want)}"
        v = self._wire_value(p, e.value)
        if p.kind == "f" and not math.isfinite(v):
            return f"{e.name}={e.value!r} does not fit a float32"
        return self._refusal(p, v)

    def _report_load(self, path: Path, problems: list[str]) -> None:
        self.warnings.extend(problems)
        try:
            aside = f"; the file is kept as {keep_aside(path).name}"
        except OSError as e:
            aside = f"; could not keep a copy of it: {e.strerror or e}"
        n = len(problems)
        self._store_problem(f"parameter store {path.name}: {n} bad entr{'y' if n == 1 else 'ies'}"
                            f" skipped, the sound ones kept{aside}")
        self.load_problems += problems[:3]

    def _store_problem(self, text: str) -> None:
        self.warnings.append(text)
        self.load_problems.append(text)

    def _save(self) -> str | None:
        """Write the store; the reason it failed (also in ``save_error``), or None. A failed
        save is tried again at the next change."""
        if self.store_path is None:
            return None
        try:
            self.store_path.parent.mkdir(parents=True, exist_ok=True)
            write_params(self.store_path, self._values, self.sysid, self.compid)
        except (OSError, ValueError) as e:
            reason = getattr(e, "strerror", None) or str(e)
            self.save_error = f"parameter store: could not save {self.store_path}: {reason}"
            self.warnings.append(self.save_error)
            return self.save_error
        self.save_error = None
        return None

    # -- MAVLink -------------------------------------------------------------------------
    def _for_us(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", None)
        tc = getattr(msg, "target_component", None)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def param_value(self, index: int) -> mavlink.MAVLink_param_value_message:
        """The PARAM_VALUE message of the parameter at ``index``."""
        p = P.PARAMS[index]
        v = self._values[p.name]
        if p.kind == "i":
            wire, ptype = int32_to_wire(int(v)), MAV_PARAM_TYPE_INT32
        else:
            wire, ptype = float(v), MAV_PARAM_TYPE_REAL32
        return mavlink.MAVLink_param_value_message(p.name.encode("ascii"), wire, ptype,
                                                   self.count, index)

    def _warn(self, text: str, addr: Addr) -> None:
        msgs = statustext_messages(mavlink.MAV_SEVERITY_WARNING, text, next(self._text_ids))
        for m in msgs:
            self.send(m, addr)

    def handle(self, msg: Any, addr: Addr, now: float = 0.0) -> bool:
        """Handle one received message from ``addr``; True if it was a parameter request for
        this component (and has been answered or queued). Never raises on what it is sent."""
        try:
            t = msg.get_type()
        except Exception:  # noqa: BLE001
            return False
        if t not in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            return False
        try:
            if not self._for_us(msg):
                return False
            if t == "PARAM_REQUEST_LIST":
                self._streams.pop(addr, None)
                self._streams[addr] = 0
            elif t == "PARAM_REQUEST_READ":
                self._handle_read(msg, addr)
            else:
                self._handle_set(msg, addr)
        except Exception as e:  # noqa: BLE001 - a malformed request must not stop the firmware
            self.warnings.append(f"{t} from {addr} not handled: {type(e).__name__}: {e}")
            return False
        return True

    def _handle_read(self, msg: Any, addr: Addr) -> None:
        index = int(msg.param_index)
        if index == -1:
            name = c_string(msg.param_id)
            i = self._index.get(name)
            if i is None:
                self._warn(f"unknown parameter {name}", addr)
                return
        elif 0 <= index < self.count:
            i = index
        else:
            self._warn(f"unknown parameter index {index}", addr)
            return
        self.send(self.param_value(i), addr)

    def _decode_set(self, p: P.ParamDef, msg: Any) -> tuple[float | None, str | None]:
        """(value, None) from a PARAM_SET for ``p``, or (None, reason)."""
        ptype = int(msg.param_type)
        want = MAV_PARAM_TYPE_INT32 if p.kind == "i" else MAV_PARAM_TYPE_REAL32
        if ptype != want:
            return None, (f"{p.name}: param_type {_type_name(ptype)} refused, the parameter "
                          f"is {_type_name(want)}")
        raw = float(msg.param_value)
        if p.kind == "i":
            return wire_to_int32(raw), None
        v = f32(raw)
        if not math.isfinite(v):
            return None, f"{p.name}: {v!r} is not a finite number"
        return v, None

    def _handle_set(self, msg: Any, addr: Addr) -> None:
        name = c_string(msg.param_id)
        p = P.BY_NAME.get(name)
        if p is None:
            self._warn(f"unknown parameter {name}", addr)
            return
        v, reason = self._decode_set(p, msg)
        if reason is None and v is not None:
            reason = self._apply(p, v)
        self.send(self.param_value(self._index[name]), addr)
        if reason:
            self._warn(reason, addr)

    def tick(self, now: float) -> int:
        """Send the next PARAM_VALUEs of the list streams (round robin over addresses): at most
        ``burst``, and nothing if the last sending tick was less than ``interval`` s ago.
        ``now`` in seconds (any monotonic clock). Returns how many were sent."""
        if not self._streams or now < self._next_tick:
            return 0
        sent = 0
        while self._streams and sent < self.burst:
            for addr in list(self._streams):
                if sent >= self.burst:
                    break
                i = self._streams[addr]
                self.send(self.param_value(i), addr)
                sent += 1
                if i + 1 >= self.count:
                    del self._streams[addr]
                else:
                    self._streams[addr] = i + 1
        self._next_tick = now + self.interval
        return sent
