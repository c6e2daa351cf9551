"""The ground-station commands that talk to a running vehicle (``fcu``) over MAVLink::

    gcs upload SCENARIO                 set every scenario parameter that differs on the vehicle
    gcs param list [--pattern GLOB]     NAME VALUE table
    gcs param get NAME
    gcs param set NAME VALUE
    gcs param save FILE                 QGroundControl .params format
    gcs param load FILE
    gcs arm | disarm | start | stop     (stop = disarm)
    (the flight modes, takeoff ... rtl: groundstation.modes)
    gcs record --out DIR [--duration S] [--rate HZ]
    gcs watch [--duration S]

Common options (groundstation.link_options): ``--connect HOST:PORT`` (the vehicle's local
ground-station port, default 127.0.0.1:(18570 + sysid - 1), as PX4 SITL numbers it),
``--sysid N`` (the vehicle's system id, default 1), ``--timeout S`` (how long to wait for the
vehicle's answers; a parameter list gets the whole time, a single request or command a third
of it per attempt, three attempts; default 3 s), ``--signing-key FILE`` (sign
everything sent with the MAVLink 2 key in FILE, 64 hexadecimal characters, as a vehicle started
with ``fcu --signing-key`` requires for parameter writes, commands and mission uploads; a bad
file is bad input, exit 2).

Errors: bad input raises ``groundstation.errors.UsageError`` (exit 2, nothing sent); a vehicle that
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

from fcu.platform.argtypes import parse_float, positive
from fcu.platform.atomic import atomic_copy
from groundstation.client.vehicle import (
    ClientError,
    format_value,
    result_name,
    wire_value,
)
from groundstation.errors import UsageError
from groundstation.link_options import common_options, connect, per_try

DEBUG_FLOAT_ARRAY = 350
MANEUVER_ARRAY = "maneuver"
MAV_RESULT_ACCEPTED = 0
MAV_MODE_FLAG_SAFETY_ARMED = 128


# -- shared helpers -------------------------------------------------------------------------
def _known_name(name: str) -> str:
    from fcu.params import BY_NAME

    if name in BY_NAME:
        return name
    if name.upper() in BY_NAME:
        return name.upper()
    close = difflib.get_close_matches(name.upper(), list(BY_NAME), n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    raise UsageError(f"unknown parameter {name!r}{hint}; `gcs params` lists them")


def _parse_value(name: str, text: str) -> float:
    """A command-line value for parameter ``name`` as the vehicle holds it."""
    try:
        x = parse_float(text)
    except ValueError:
        raise UsageError(f"{name}: value must be a number, got {text!r}") from None
    if not math.isfinite(x):
        raise UsageError(f"{name}: value must be a finite number, got {text!r}")
    try:
        return wire_value(name, x)
    except ValueError as e:
        raise UsageError(str(e)) from None


def _report_params(res, verb: str, values: Mapping[str, float]) -> int:
    """Print one line per refusal and a summary; the exit code (1 if anything was refused)."""
    for name in res.unknown:
        print(f"gcs: refused {name}: the vehicle has no such parameter", file=sys.stderr)
    for name, (echoed, reason) in res.refused.items():
        print(f"gcs: refused {name} = {format_value(values[name])}: "
              f"{reason or 'no reason given'} (stays {format_value(echoed)})", file=sys.stderr)
    bad = len(res.refused) + len(res.unknown)
    tail = f", {bad} refused" if bad else ""
    print(f"{verb} {res.changed} parameters ({res.unchanged} unchanged{tail})")
    if res.store_error:
        print(f"gcs: error: the vehicle took them but {res.store_error}: they are lost at its "
              "next reboot", file=sys.stderr)
    return 0 if res.ok else 1


# -- upload and param -----------------------------------------------------------------------
def cmd_upload(args: argparse.Namespace) -> int:
    """``gcs upload SCENARIO``: make the vehicle's parameters the scenario's, then its mission."""
    from groundstation.client.upload import upload_scenario
    from sim_bridge.scenario import load_scenario

    sc = load_scenario(args.scenario)  # ScenarioError (exit 2) before anything is sent
    with connect(args) as client:
        res, items = upload_scenario(client, sc, timeout=per_try(args),
                                     list_timeout=args.timeout)
    code = _report_params(res, "uploaded", sc.params)
    if code == 0 and items:
        print(f"uploaded a mission of {items} items ({len(sc.waypoints)} waypoints)")
    return code


def cmd_mission_upload(args: argparse.Namespace) -> int:
    """``gcs mission upload FILE``: send only the file's [mission] with the mission protocol."""
    from groundstation.client.mission import upload_mission
    from sim_bridge.scenario import load_scenario

    sc = load_scenario(args.scenario)
    if not sc.waypoints:
        raise UsageError(f"{args.scenario} has no [mission] waypoints")
    items = sc.mission_items()
    with connect(args) as client:
        upload_mission(client, items)
    print(f"uploaded a mission of {len(items)} items ({len(sc.waypoints)} waypoints)")
    return 0


def cmd_mission_download(args: argparse.Namespace) -> int:
    """``gcs mission download``: read the vehicle's mission back and print it (ENU metres)."""
    from pymavlink.dialects.v20 import common as M

    from groundstation.client.mission import download_mission

    with connect(args) as client:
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

    with connect(args) as client:
        clear_mission(client)
    print("mission cleared")
    return 0


def cmd_param_list(args: argparse.Namespace) -> int:
    """``gcs param list``: NAME VALUE of every (matching) parameter."""
    with connect(args) as client:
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
    with connect(args) as client:
        value = client.param_get(name, timeout=per_try(args))
    print(f"{name} {format_value(value)}")
    return 0


def cmd_param_set(args: argparse.Namespace) -> int:
    """``gcs param set NAME VALUE``: prints ``NAME VALUE`` (the echo); 1 if refused, or if
    the vehicle took the value but could not store it."""
    name = _known_name(args.name)
    value = _parse_value(name, args.value)
    with connect(args) as client:
        ok, echoed, reason = client.param_set(name, value, timeout=per_try(args))
        store_error = client.store_error
    if not ok:
        print(f"gcs: error: {name} = {format_value(value)} refused: "
              f"{reason or 'no reason given'} ({name} stays {format_value(echoed)})",
              file=sys.stderr)
        return 1
    print(f"{name} {format_value(echoed)}")
    if store_error:
        print(f"gcs: error: {name} is {format_value(echoed)} on the vehicle but {store_error}: "
              "it is lost at the next reboot", file=sys.stderr)
        return 1
    return 0


def cmd_param_save(args: argparse.Namespace) -> int:
    """``gcs param save FILE``: the vehicle's parameters in QGroundControl's format."""
    from fcu.mavlink.params_file import write_params

    path = Path(args.file)
    if path.is_dir():
        raise UsageError(f"{path} is a directory")
    with connect(args) as client:
        values = client.param_list(args.timeout)
    try:
        write_params(path, values, sysid=args.sysid, compid=1)
    except (OSError, ValueError) as e:
        raise UsageError(f"cannot write {path}: {e}") from None
    print(f"saved {len(values)} parameters to {path}")
    return 0


def cmd_param_load(args: argparse.Namespace) -> int:
    """``gcs param load FILE``: set every parameter of a .params file that differs."""
    from fcu.mavlink.params_file import read_params
    from fcu.params import BY_NAME

    try:
        values = read_params(args.file)
    except OSError as e:
        raise UsageError(f"cannot read {args.file}: {e.strerror or e}") from None
    except ValueError as e:
        raise UsageError(str(e)) from None
    wanted: dict[str, float] = {}
    for name, v in values.items():
        if name not in BY_NAME:
            wanted[name] = v  # reported as refused (the vehicle has no such name)
            continue
        try:
            wanted[name] = wire_value(name, v)
        except ValueError as e:
            raise UsageError(f"{args.file}: {e}") from None
    from groundstation.client.upload import set_parameters

    with connect(args) as client:
        res = set_parameters(client, wanted, client.param_list(args.timeout), per_try(args))
    return _report_params(res, "loaded", wanted)


# -- arming and the maneuver ----------------------------------------------------------------
def _report(verb: str, result: int, reason: str | None) -> int:
    tail = f" ({reason})" if reason else ""
    print(f"{verb}: {result_name(result)}{tail}")
    return 0 if result == MAV_RESULT_ACCEPTED else 1


def cmd_arm(args: argparse.Namespace) -> int:
    """``gcs arm``."""
    with connect(args) as client:
        result = client.arm(timeout=per_try(args))
        return _report("arm", result, client.last_reason)


def cmd_disarm(args: argparse.Namespace) -> int:
    """``gcs disarm`` / ``gcs stop`` (disarming ends a running maneuver)."""
    with connect(args) as client:
        result = client.disarm(timeout=per_try(args))
        return _report(args.command, result, client.last_reason)


def cmd_start(args: argparse.Namespace) -> int:
    """``gcs start``: MAV_CMD_MISSION_START."""
    with connect(args) as client:
        result = client.start(timeout=per_try(args))
        return _report("start", result, client.last_reason)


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
        raise UsageError(f"--out {out} exists and is not a directory")
    width = len(telemetry.COLUMNS)
    rows: list[tuple[float, ...]] = []
    received = 0
    with tempfile.SpooledTemporaryFile(max_size=16 << 20) as tlog:
        with connect(args, tlog=tlog) as client:
            result = client.set_message_interval(DEBUG_FLOAT_ARRAY, 1e6 / args.rate,
                                                 timeout=per_try(args))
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


# -- registration ---------------------------------------------------------------------------
def add_parsers(sub: Any) -> None:
    """Register the vehicle commands on an argparse subparsers object (``add_subparsers``)."""
    common = common_options()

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
                             ("start", cmd_start, "start the maneuver or the mission "
                              "(MAV_CMD_MISSION_START)"),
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
