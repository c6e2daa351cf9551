"""The ground-station commands that talk to a running vehicle (``fcu``) over MAVLink::

    gcs upload SCENARIO                 set every scenario parameter that differs on the vehicle
    gcs param list [--pattern GLOB]     NAME VALUE table
    gcs param get NAME
    gcs param set NAME VALUE
    gcs param save FILE                 QGroundControl .params format
    gcs param load FILE
    gcs arm | disarm | start | stop     (stop = disarm)
    gcs record --out DIR [--duration S] [--rate HZ]
    gcs watch [--duration S]

Common options: ``--connect HOST:PORT`` (the vehicle's ground-station port, default
127.0.0.1:(14550 + sysid - 1), PX4's instance scheme), ``--sysid N`` (the vehicle's system
id, default 1), ``--timeout S`` (how long
to wait for the vehicle's answers; a parameter list gets the whole time, a single request or
command a third of it per attempt, three attempts; default 3 s), ``--signing-key FILE`` (sign
everything sent with the MAVLink 2 key in FILE, 64 hexadecimal characters, as a vehicle started
with ``fcu --signing-key`` requires for parameter writes, commands and mission uploads; a bad
file is bad input, exit 2).

Errors: bad input raises ``groundstation.cli.UsageError`` (exit 2, nothing sent); a vehicle that
does not answer raises ``groundstation.client.vehicle.ClientError`` (exit 1); a refused parameter or
command is reported and the command returns 1.
"""

from __future__ import annotations

import argparse
import difflib
import fnmatch
import math
import sys
import tempfile
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from fcu.platform.argtypes import hostport, int_range, positive
from fcu.platform.atomic import atomic_copy
from groundstation.client.vehicle import (
    DEFAULT_ADDR,
    ClientError,
    VehicleClient,
    format_value,
    result_name,
    wire_value,
)

DEBUG_FLOAT_ARRAY = 350
MANEUVER_ARRAY = "maneuver"
MAV_RESULT_ACCEPTED = 0
MAV_MODE_FLAG_SAFETY_ARMED = 128
UPLOAD_PASSES = 3  # refused sets are retried while a pass makes progress (order dependencies)


def _usage_error(message: str) -> Exception:
    """A ``groundstation.cli.UsageError`` (imported late: cli imports this module).

    Under ``python -m groundstation.cli`` the running cli is the module ``__main__``, and
    importing ``groundstation.cli`` would create a second copy with a second UsageError class
    that ``__main__.main`` does not catch; the running module's class is used then."""
    main = sys.modules.get("__main__")
    spec = getattr(main, "__spec__", None)
    if spec is not None and spec.name == "groundstation.cli" and hasattr(main, "UsageError"):
        return main.UsageError(message)
    from groundstation.cli import UsageError

    return UsageError(message)


# -- shared helpers -------------------------------------------------------------------------
def instance_port(sysid: int, base: int = DEFAULT_ADDR[1]) -> int:
    """The ground-station port of vehicle ``sysid`` in PX4's instance scheme: instance
    sysid - 1 listens on base + instance (``gcs sitl --vehicles N``)."""
    return base + sysid - 1


def signing_key_from(path: str | Path | None) -> bytes | None:
    """The key of ``--signing-key FILE`` (None without the option); a bad file is a UsageError
    naming it (never its content); a file others can read gets a warning on stderr."""
    if path is None:
        return None
    from fcu.mavlink.signing import key_file_warning, load_key

    try:
        key = load_key(path)
    except ValueError as e:
        raise _usage_error(str(e)) from None
    warning = key_file_warning(path)
    if warning:
        print(f"gcs: warning: {warning}", file=sys.stderr)
    return key


def _connect(args: argparse.Namespace, tlog: Any = None) -> VehicleClient:
    host, port = args.connect if args.connect is not None else (
        DEFAULT_ADDR[0], instance_port(args.sysid))
    key = signing_key_from(getattr(args, "signing_key", None))
    return VehicleClient(host, port, target_system=args.sysid, tlog=tlog, signing_key=key)


def _per_try(args: argparse.Namespace) -> float:
    """Timeout of one attempt of a single request or command (three attempts in all)."""
    return max(0.1, args.timeout / 3.0)


def _known_name(name: str) -> str:
    from fcu.params import BY_NAME

    if name in BY_NAME:
        return name
    if name.upper() in BY_NAME:
        return name.upper()
    close = difflib.get_close_matches(name.upper(), list(BY_NAME), n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    raise _usage_error(f"unknown parameter {name!r}{hint}; `gcs params` lists them")


def _parse_value(name: str, text: str) -> float:
    """A command-line value for parameter ``name`` as the vehicle holds it."""
    try:
        x = float(text)
    except ValueError:
        raise _usage_error(f"{name}: value must be a number, got {text!r}") from None
    if not math.isfinite(x):
        raise _usage_error(f"{name}: value must be a finite number, got {text!r}")
    try:
        return wire_value(name, x)
    except ValueError as e:
        raise _usage_error(str(e)) from None


def set_many(client: VehicleClient, wanted: Mapping[str, float], current: Mapping[str, float],
             args: argparse.Namespace, verb: str) -> int:
    """Set every parameter of ``wanted`` whose value differs from ``current`` (both as the
    vehicle holds them); refused sets are retried in later passes while a pass makes progress
    (a change can depend on another, e.g. LIM_KHAT_MIN < LIM_KHAT_MAX). Prints one line per
    final refusal and a summary; returns the exit code (1 if anything was refused)."""
    unknown = [n for n in wanted if n not in current]
    todo = [n for n in wanted if n in current and current[n] != wanted[n]]
    unchanged = len(wanted) - len(todo) - len(unknown)
    refused: dict[str, tuple[float, str | None]] = {}
    done = 0
    for _ in range(UPLOAD_PASSES):
        refused = {}
        for name in todo:
            ok, echoed, reason = client.param_set(name, wanted[name], timeout=_per_try(args))
            if ok:
                done += 1
            else:
                refused[name] = (echoed, reason)
        if not refused or len(refused) == len(todo):
            break
        todo = list(refused)
    for name in unknown:
        print(f"gcs: refused {name}: the vehicle has no such parameter", file=sys.stderr)
    for name, (echoed, reason) in refused.items():
        print(f"gcs: refused {name} = {format_value(wanted[name])}: "
              f"{reason or 'no reason given'} (stays {format_value(echoed)})", file=sys.stderr)
    bad = len(refused) + len(unknown)
    tail = f", {bad} refused" if bad else ""
    print(f"{verb} {done} parameters ({unchanged} unchanged{tail})")
    return 1 if bad else 0


# -- upload and param -----------------------------------------------------------------------
def cmd_upload(args: argparse.Namespace) -> int:
    """``gcs upload SCENARIO``: make the vehicle's parameters the scenario's."""
    from sim_bridge.scenario import load_scenario

    sc = load_scenario(args.scenario)  # ScenarioError (exit 2) before anything is sent
    wanted = {n: wire_value(n, v) for n, v in sc.params.items()}
    with _connect(args) as client:
        current = client.param_list(args.timeout)
        code = set_many(client, wanted, current, args, "uploaded")
        if code == 0:  # the mission needs the MIS_ parameters first
            from groundstation.client.mission import clear_mission, upload_mission

            if sc.waypoints:
                items = sc.mission_items()
                upload_mission(client, items)
                print(f"uploaded a mission of {len(items)} items ({len(sc.waypoints)} "
                      "waypoints)")
            else:  # the file's [path] is to be flown: no mission left over from before
                clear_mission(client)
        return code


def cmd_mission_upload(args: argparse.Namespace) -> int:
    """``gcs mission upload FILE``: send only the file's [mission] with the mission protocol."""
    from groundstation.client.mission import upload_mission
    from sim_bridge.scenario import load_scenario

    sc = load_scenario(args.scenario)
    if not sc.waypoints:
        raise _usage_error(f"{args.scenario} has no [mission] waypoints")
    items = sc.mission_items()
    with _connect(args) as client:
        upload_mission(client, items)
    print(f"uploaded a mission of {len(items)} items ({len(sc.waypoints)} waypoints)")
    return 0


def cmd_mission_download(args: argparse.Namespace) -> int:
    """``gcs mission download``: read the vehicle's mission back and print it (ENU metres)."""
    from pymavlink.dialects.v20 import common as M

    from groundstation.client.mission import download_mission

    with _connect(args) as client:
        items = download_mission(client)
    print(f"{len(items)} items")
    for it in items:
        if it.command == M.MAV_CMD_NAV_WAYPOINT and it.is_local:
            e, n, u = it.enu()
            print(f"{it.seq:3d} WAYPOINT      x {e:.4f}  y {n:.4f}  z {u:.4f}   (ENU m)")
        elif it.command == M.MAV_CMD_DO_CHANGE_SPEED:
            print(f"{it.seq:3d} CHANGE_SPEED  {it.param2:g} m/s")
        else:
            print(f"{it.seq:3d} command {it.command} frame {it.frame} x {it.x} y {it.y} "
                  f"z {it.z:g}")
    return 0


def cmd_mission_clear(args: argparse.Namespace) -> int:
    """``gcs mission clear``: remove the mission (the PTH_ path is flown again)."""
    from groundstation.client.mission import clear_mission

    with _connect(args) as client:
        clear_mission(client)
    print("mission cleared")
    return 0


def cmd_param_list(args: argparse.Namespace) -> int:
    """``gcs param list``: NAME VALUE of every (matching) parameter."""
    with _connect(args) as client:
        values = client.param_list(args.timeout)
    pattern = args.pattern.upper() if args.pattern else None
    rows = [(n, v) for n, v in values.items()
            if pattern is None or fnmatch.fnmatchcase(n.upper(), pattern)]
    if not rows:
        print(f"gcs: no parameter matches {args.pattern!r}", file=sys.stderr)
        return 1
    print(f"{'NAME':16s} VALUE")
    for name, value in rows:
        print(f"{name:16s} {format_value(value)}")
    return 0


def cmd_param_get(args: argparse.Namespace) -> int:
    """``gcs param get NAME``: prints ``NAME VALUE``."""
    name = _known_name(args.name)
    with _connect(args) as client:
        value = client.param_get(name, timeout=_per_try(args))
    print(f"{name} {format_value(value)}")
    return 0


def cmd_param_set(args: argparse.Namespace) -> int:
    """``gcs param set NAME VALUE``: prints ``NAME VALUE`` (the echo); 1 if refused."""
    name = _known_name(args.name)
    value = _parse_value(name, args.value)
    with _connect(args) as client:
        ok, echoed, reason = client.param_set(name, value, timeout=_per_try(args))
    if not ok:
        print(f"gcs: error: {name} = {format_value(value)} refused: "
              f"{reason or 'no reason given'} ({name} stays {format_value(echoed)})",
              file=sys.stderr)
        return 1
    print(f"{name} {format_value(echoed)}")
    return 0


def cmd_param_save(args: argparse.Namespace) -> int:
    """``gcs param save FILE``: the vehicle's parameters in QGroundControl's format."""
    from fcu.mavlink.params_file import write_params

    path = Path(args.file)
    if path.is_dir():
        raise _usage_error(f"{path} is a directory")
    with _connect(args) as client:
        values = client.param_list(args.timeout)
    try:
        write_params(path, values, sysid=args.sysid, compid=1)
    except (OSError, ValueError) as e:
        raise _usage_error(f"cannot write {path}: {e}") from None
    print(f"saved {len(values)} parameters to {path}")
    return 0


def cmd_param_load(args: argparse.Namespace) -> int:
    """``gcs param load FILE``: set every parameter of a .params file that differs."""
    from fcu.mavlink.params_file import read_params
    from fcu.params import BY_NAME

    try:
        values = read_params(args.file)
    except OSError as e:
        raise _usage_error(f"cannot read {args.file}: {e.strerror or e}") from None
    except ValueError as e:
        raise _usage_error(str(e)) from None
    wanted: dict[str, float] = {}
    for name, v in values.items():
        if name not in BY_NAME:
            wanted[name] = v  # reported as refused by set_many (the vehicle has no such name)
            continue
        try:
            wanted[name] = wire_value(name, v)
        except ValueError as e:
            raise _usage_error(f"{args.file}: {e}") from None
    with _connect(args) as client:
        current = client.param_list(args.timeout)
        return set_many(client, wanted, current, args, "loaded")


# -- arming and the maneuver ----------------------------------------------------------------
def _report(verb: str, result: int, reason: str | None) -> int:
    tail = f" ({reason})" if reason else ""
    print(f"{verb}: {result_name(result)}{tail}")
    return 0 if result == MAV_RESULT_ACCEPTED else 1


def cmd_arm(args: argparse.Namespace) -> int:
    """``gcs arm``."""
    with _connect(args) as client:
        result = client.arm(timeout=_per_try(args))
        return _report("arm", result, client.last_reason)


def cmd_disarm(args: argparse.Namespace) -> int:
    """``gcs disarm`` / ``gcs stop`` (disarming ends a running maneuver)."""
    with _connect(args) as client:
        result = client.disarm(timeout=_per_try(args))
        return _report(args.command, result, client.last_reason)


def cmd_start(args: argparse.Namespace) -> int:
    """``gcs start``: MAV_CMD_MISSION_START."""
    with _connect(args) as client:
        result = client.start(timeout=_per_try(args))
        return _report("start", result, client.last_reason)


def cmd_land(args: argparse.Namespace) -> int:
    """``gcs land``: MAV_CMD_NAV_LAND (hold the path point, descend at LND_SPEED, disarm on
    touchdown)."""
    from pymavlink.dialects.v20 import common as M

    with _connect(args) as client:
        result = client.command(M.MAV_CMD_NAV_LAND, timeout=_per_try(args))
        return _report("land", result, client.last_reason)


# -- record ---------------------------------------------------------------------------------
def maneuver_row(msg: Any, width: int) -> tuple[float, ...] | None:
    """The telemetry row a DEBUG_FLOAT_ARRAY "maneuver" carries (float32 values as floats)."""
    if msg.get_type() != "DEBUG_FLOAT_ARRAY":
        return None
    name = msg.name.decode("ascii", "replace") if isinstance(msg.name, bytes) else msg.name
    if name.split("\x00", 1)[0] != MANEUVER_ARRAY:
        return None
    data = msg.data
    if len(data) < width:
        return None
    return tuple(float(x) for x in data[:width])


def sorted_rows(rows: Iterable[tuple[float, ...]]) -> list[tuple[float, ...]]:
    """Rows sorted by t (column 0), one per t (the first received wins)."""
    by_t: dict[float, tuple[float, ...]] = {}
    for r in rows:
        by_t.setdefault(r[0], r)
    return [by_t[t] for t in sorted(by_t)]


def cmd_record(args: argparse.Namespace) -> int:
    """``gcs record --out DIR``: telemetry.csv and flight.tlog of what the vehicle streams."""
    from groundstation.analysis import telemetry

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise _usage_error(f"--out {out} exists and is not a directory")
    width = len(telemetry.COLUMNS)
    rows: list[tuple[float, ...]] = []
    received = 0
    with tempfile.SpooledTemporaryFile(max_size=16 << 20) as tlog:
        with _connect(args, tlog=tlog) as client:
            result = client.set_message_interval(DEBUG_FLOAT_ARRAY, 1e6 / args.rate,
                                                 timeout=_per_try(args))
            if result != MAV_RESULT_ACCEPTED:
                raise ClientError(f"the vehicle refused to stream DEBUG_FLOAT_ARRAY at "
                                  f"{args.rate:g} Hz: {result_name(result)}")
            until = f"for {args.duration:g} s" if args.duration else "until Ctrl-C"
            print(f"gcs: recording at {args.rate:g} Hz {until}", file=sys.stderr, flush=True)
            end = time.monotonic() + args.duration if args.duration else math.inf
            try:
                while (now := time.monotonic()) < end:
                    for msg in client.recv(min(0.05, end - now)):
                        received += 1
                        row = maneuver_row(msg, width)
                        if row is not None:
                            rows.append(row)
            except KeyboardInterrupt:
                print("gcs: recording stopped", file=sys.stderr)
            try:  # back to the default (off); best effort
                client.set_message_interval(DEBUG_FLOAT_ARRAY, 0, timeout=0.2, retries=1)
            except ClientError:
                pass
        table = sorted_rows(rows)
        out.mkdir(parents=True, exist_ok=True)
        atomic_copy(tlog, out / "flight.tlog")
    if not table:
        print(f"gcs: warning: no maneuver telemetry received ({received} messages in "
              f"{out / 'flight.tlog'}); is the maneuver running?", file=sys.stderr)
        return 1
    telemetry.write_csv(out / "telemetry.csv", table)
    span = table[-1][0] - table[0][0]
    print(f"recorded {len(table)} rows (t {table[0][0]:.3f} .. {table[-1][0]:.3f} s, "
          f"{len(rows) - len(table)} duplicates dropped), {received} messages; "
          f"{out}/: telemetry.csv, flight.tlog")
    if span > 0 and len(table) < 0.5 * args.rate * span:
        print(f"gcs: warning: {len(table)} rows over {span:.2f} s of flight is fewer than "
              f"half of {args.rate:g} Hz", file=sys.stderr)
    return 0


# -- watch ----------------------------------------------------------------------------------
PX4_MAIN_MODES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
                  7: "STABILIZED", 8: "RATTITUDE"}
PX4_AUTO_SUB_MODES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}


def px4_mode(custom_mode: int) -> str:
    """PX4's mode name from HEARTBEAT.custom_mode (main mode << 16 | sub mode << 24)."""
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    name = PX4_MAIN_MODES.get(main, f"MODE{main}")
    if main == 4:
        name += "." + PX4_AUTO_SUB_MODES.get(sub, str(sub))
    return name


class WatchState:
    """What ``gcs watch`` shows, updated message by message."""

    def __init__(self) -> None:
        self.armed: bool | None = None
        self.mode = "?"
        self.r: tuple[float, float, float] | None = None
        self.r_d: tuple[float, float, float] | None = None
        self.named: dict[str, float] = {}
        self.thrust: float | None = None
        self.drop_pct: float | None = None
        self.att: tuple[float, float, float] | None = None  # NED Euler angles [rad]
        self.att_d: tuple[float, float, float] | None = None
        self.mission: tuple[int, int, int] | None = None  # (seq, total, mission_state)
        self.reached: int | None = None
        self.last_hb = -math.inf
        self._stamps: list[float] = []

    def update(self, msg: Any, now: float) -> None:
        """Take one message received at ``now`` (time.monotonic)."""
        from fcu.frames import ned_to_enu

        self._stamps.append(now)
        t = msg.get_type()
        if t == "HEARTBEAT":
            self.armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = px4_mode(msg.custom_mode)
            self.last_hb = now
        elif t == "LOCAL_POSITION_NED":
            self.r = tuple(ned_to_enu((msg.x, msg.y, msg.z)))
        elif t == "POSITION_TARGET_LOCAL_NED":
            self.r_d = tuple(ned_to_enu((msg.x, msg.y, msg.z)))
        elif t == "NAMED_VALUE_FLOAT":
            name = msg.name.decode() if isinstance(msg.name, bytes) else msg.name
            self.named[name.split("\x00", 1)[0]] = float(msg.value)
        elif t == "ATTITUDE_TARGET":
            from fcu.frames import euler_from_quat

            self.thrust = float(msg.thrust)
            self.att_d = euler_from_quat(msg.q)
        elif t == "ATTITUDE":
            self.att = (msg.roll, msg.pitch, msg.yaw)
        elif t == "MISSION_CURRENT":
            self.mission = (msg.seq, getattr(msg, "total", 0), getattr(msg, "mission_state", 0))
        elif t == "MISSION_ITEM_REACHED":
            self.reached = msg.seq
        elif t == "SYS_STATUS":
            self.drop_pct = msg.drop_rate_comm / 100.0 if msg.drop_rate_comm >= 0 else None

    def rate(self, now: float) -> float:
        """Messages per second over the last second."""
        self._stamps = [s for s in self._stamps if now - s <= 1.0]
        return float(len(self._stamps))

    def fields(self, now: float, last_text: str | None) -> list[tuple[str, str]]:
        """(label, text) pairs of everything shown."""
        def num(x: float | None, fmt: str = ".3f") -> str:
            return "-" if x is None else format(x, fmt)

        def vec(v: tuple[float, float, float] | None) -> str:
            return "-" if v is None else f"({v[0]:+.3f}, {v[1]:+.3f}, {v[2]:+.3f})"

        err = None
        if self.r is not None and self.r_d is not None:
            err = math.dist(self.r, self.r_d)
        n = self.named
        rho_dot = n["v_s"] - n["w_s"] if "v_s" in n and "w_s" in n else None
        att_err = None
        if self.att is not None and self.att_d is not None:
            d = [a - b for a, b in zip(self.att, self.att_d)]
            d[2] = (d[2] + math.pi) % (2 * math.pi) - math.pi
            att_err = math.sqrt(sum(x * x for x in d))
        states = {1: "not started", 2: "active", 3: "paused", 4: "complete"}
        if self.mission is None or self.mission[1] in (0, 65535):
            mission = "none (parameter path)"
        else:
            seq, total, st = self.mission
            mission = f"item {seq} of {total}, {states.get(st, '-')}"
            if self.reached is not None:
                mission += f", reached {self.reached}"
        since = now - self.last_hb
        armed = "-" if self.armed is None else ("ARMED" if self.armed else "disarmed")
        return [
            ("state", f"{armed} {self.mode}"),
            ("r (ENU) [m]", vec(self.r)),
            ("r_d [m]", vec(self.r_d)),
            ("|r - r_d| [m]", num(err, ".4f")),
            ("|eta - eta_d| [rad]", num(att_err, ".4f")),
            ("m_hat [kg]", num(n.get("m_hat"), ".4f")),
            ("rho", num(n.get("rho"), ".4f")),
            ("w_s / v_s [1/s]", f"{num(n.get('w_s'), '.4f')} / {num(n.get('v_s'), '.4f')}"),
            ("rho_dot [1/s]", num(rho_dot, ".4f")),
            ("thrust [0..1]", num(self.thrust)),
            ("mission", mission),
            ("link", f"heartbeat {'-' if math.isinf(since) else f'{since:.1f} s'} ago, "
                     f"{self.rate(now):.0f} msg/s, drops "
                     f"{'-' if self.drop_pct is None else f'{self.drop_pct:.2f} %'}"),
            ("statustext", last_text or "-"),
        ]

    def line(self, now: float, last_text: str | None) -> str:
        """One plain line (when stdout is not a terminal)."""
        return " | ".join(f"{k} {v}" for k, v in self.fields(now, last_text))


def cmd_watch(args: argparse.Namespace) -> int:
    """``gcs watch``: a live view of the vehicle (plain lines when stdout is not a terminal)."""
    state = WatchState()
    end = time.monotonic() + args.duration if args.duration else math.inf
    with _connect(args) as client:
        def pump(slice_s: float) -> float:
            msgs = client.recv(slice_s)
            now = time.monotonic()
            for m in msgs:
                state.update(m, now)
            return now

        def last_text() -> str | None:
            return client.statustexts[-1] if client.statustexts else None

        try:
            if sys.stdout.isatty():
                _watch_live(state, pump, last_text, end, client.where)
            else:
                next_line = time.monotonic() + 1.0
                while (now := pump(min(0.05, max(0.0, end - time.monotonic())))) < end:
                    if now >= next_line:
                        print(state.line(now, last_text()), flush=True)
                        next_line += 1.0
                print(state.line(time.monotonic(), last_text()), flush=True)
        except KeyboardInterrupt:
            pass
    return 0


def _watch_live(state: WatchState, pump: Any, last_text: Any, end: float, where: str) -> None:
    from rich.live import Live
    from rich.table import Table
    from rich.text import Text

    def render(now: float) -> Table:
        table = Table(title=f"vehicle at {where}", show_header=False, expand=False)
        table.add_column(style="bold")
        table.add_column()
        for k, v in state.fields(now, last_text()):
            table.add_row(Text(k), Text(v))  # Text: "[m]" is a unit, not rich markup
        return table

    with Live(render(time.monotonic()), refresh_per_second=4, transient=False) as live:
        next_draw = time.monotonic()
        while (now := pump(min(0.05, max(0.0, end - time.monotonic())))) < end:
            if now >= next_draw:
                live.update(render(now))
                next_draw = now + 0.25


# -- registration ---------------------------------------------------------------------------
def _common() -> argparse.ArgumentParser:
    c = argparse.ArgumentParser(add_help=False)
    g = c.add_argument_group("vehicle link")
    g.add_argument("--connect", type=hostport, default=None, metavar="HOST:PORT",
                   help="the vehicle's ground-station port (default 127.0.0.1:14550 for "
                   "--sysid 1, 14550 + sysid - 1 for the others, as gcs sitl --vehicles "
                   "numbers them)")
    g.add_argument("--sysid", type=int_range("--sysid", 1, 255), default=1,
                   help="the vehicle's system id (default 1)")
    g.add_argument("--timeout", type=positive("--timeout"), default=3.0, metavar="S",
                   help="seconds to wait for the vehicle's answers (default 3)")
    g.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing key file (64 hexadecimal characters): sign "
                   "everything sent, as a vehicle started with fcu --signing-key requires")
    return c


def add_parsers(sub: Any) -> None:
    """Register the vehicle commands on an argparse subparsers object (``add_subparsers``)."""
    common = _common()

    up = sub.add_parser("upload", parents=[common],
                        help="set the vehicle's parameters to a scenario's")
    up.add_argument("scenario", help="built-in scenario name (e.g. paper) or a .toml file")
    up.set_defaults(func=cmd_upload)

    ms = sub.add_parser("mission", help="the vehicle's waypoint mission (upload, download, "
                        "clear)")
    msub = ms.add_subparsers(dest="mission_command", required=True)
    mu = msub.add_parser("upload", parents=[common], help="send a file's [mission] waypoints")
    mu.add_argument("scenario", help="a scenario/mission .toml file or built-in name")
    mu.set_defaults(func=cmd_mission_upload)
    md = msub.add_parser("download", parents=[common], help="read the mission back")
    md.set_defaults(func=cmd_mission_download)
    mc = msub.add_parser("clear", parents=[common], help="remove the mission")
    mc.set_defaults(func=cmd_mission_clear)

    pp = sub.add_parser("param", help="the vehicle's parameters (list, get, set, save, load)")
    psub = pp.add_subparsers(dest="param_command", required=True, metavar="ACTION")
    pl = psub.add_parser("list", parents=[common], help="NAME VALUE of every parameter")
    pl.add_argument("--pattern", metavar="GLOB", help="only names matching GLOB (e.g. 'MAN_*')")
    pl.set_defaults(func=cmd_param_list)
    pg = psub.add_parser("get", parents=[common], help="one parameter's value")
    pg.add_argument("name")
    pg.set_defaults(func=cmd_param_get)
    ps = psub.add_parser("set", parents=[common], help="set one parameter")
    ps.add_argument("name")
    ps.add_argument("value")
    ps.set_defaults(func=cmd_param_set)
    pv = psub.add_parser("save", parents=[common], help="write all parameters to a .params file")
    pv.add_argument("file")
    pv.set_defaults(func=cmd_param_save)
    pd = psub.add_parser("load", parents=[common], help="set parameters from a .params file")
    pd.add_argument("file")
    pd.set_defaults(func=cmd_param_load)

    for name, func, text in (("arm", cmd_arm, "arm the vehicle"),
                             ("disarm", cmd_disarm, "disarm (ends a running maneuver)"),
                             ("start", cmd_start, "start the maneuver (MAV_CMD_MISSION_START)"),
                             ("land", cmd_land, "land: descend at LND_SPEED and disarm on "
                              "touchdown (MAV_CMD_NAV_LAND)"),
                             ("stop", cmd_disarm, "stop the maneuver (= disarm)")):
        p = sub.add_parser(name, parents=[common], help=text)
        p.set_defaults(func=func)

    rp = sub.add_parser("record", parents=[common],
                        help="record telemetry.csv and flight.tlog from the vehicle")
    rp.add_argument("--out", required=True, help="output directory")
    rp.add_argument("--duration", type=positive("--duration"), metavar="S",
                    help="wall seconds to record (default: until Ctrl-C)")
    rp.add_argument("--rate", type=positive("--rate"), default=100.0, metavar="HZ",
                    help="telemetry rows per second of flight (default 100)")
    rp.set_defaults(func=cmd_record)

    wp = sub.add_parser("watch", parents=[common], help="a live view of the vehicle")
    wp.add_argument("--duration", type=positive("--duration"), metavar="S",
                    help="seconds to watch (default: until Ctrl-C)")
    wp.set_defaults(func=cmd_watch)

