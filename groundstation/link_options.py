"""The vehicle-link options every ``gcs`` command that talks to a vehicle takes, and the
connection they describe::

    --connect HOST:PORT   the vehicle's local ground-station port (default 127.0.0.1:18570 +
                          sysid - 1, PX4 SITL's instance scheme: QGroundControl and MAVSDK may
                          hold 14550 and 14540 meanwhile)
    --sysid N             the vehicle's system id (default 1)
    --timeout S           how long to wait for answers: a parameter list gets the whole time, a
                          single request or command a third of it per attempt (default 3)
    --signing-key FILE    sign everything sent with this MAVLink 2 key
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from fcu.platform.argtypes import hostport, positive, sysid
from groundstation.client.vehicle import DEFAULT_ADDR, VehicleClient
from groundstation.errors import UsageError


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
        raise UsageError(str(e)) from None
    warning = key_file_warning(path)
    if warning:
        print(f"gcs: warning: {warning}", file=sys.stderr)
    return key


def connect(args: argparse.Namespace, tlog: Any = None) -> VehicleClient:
    host, port = args.connect if args.connect is not None else (
        DEFAULT_ADDR[0], instance_port(args.sysid))
    key = signing_key_from(getattr(args, "signing_key", None))
    return VehicleClient(host, port, target_system=args.sysid, tlog=tlog, signing_key=key)


def per_try(args: argparse.Namespace) -> float:
    """Timeout of one attempt of a single request or command (three attempts in all)."""
    return max(0.1, args.timeout / 3.0)


def common_options() -> argparse.ArgumentParser:
    c = argparse.ArgumentParser(add_help=False)
    g = c.add_argument_group("vehicle link")
    g.add_argument("--connect", type=hostport, default=None, metavar="HOST:PORT",
                   help="the vehicle's local ground-station port (default 127.0.0.1:18570 "
                   "for --sysid 1, 18570 + sysid - 1 for the others, as PX4 SITL and gcs "
                   "sitl --vehicles number them)")
    g.add_argument("--sysid", type=sysid(), default=1,
                   help="the vehicle's system id (default 1)")
    g.add_argument("--timeout", type=positive("--timeout"), default=3.0, metavar="S",
                   help="seconds to wait for the vehicle's answers (default 3)")
    g.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing key file (64 hexadecimal characters): sign "
                   "everything sent, as a vehicle started with fcu --signing-key requires")
    return c
