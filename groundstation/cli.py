"""``gcs``: the ground-station command line. Every command lives in its own module; this one
only builds the parser and maps errors to exit codes (nothing imports it).

    gcs simulate | plot | scenarios | params       offline (groundstation.offline)
    gcs sitl                                       the whole stack (groundstation.sitl)
    gcs upload | param | mission | arm | start | stop | disarm | record
                                                   a running vehicle (groundstation.commands)
    gcs takeoff | goto | hold | land | rtl | mode  its flight modes (groundstation.modes)
    gcs watch                                      a live view (groundstation.watch)
    gcs bench                                      performance figures (groundstation.bench_command)
    gcs campaign                                   Monte Carlo runs and sweeps on Dask
                                                   (groundstation.campaign.command)

Exit codes (groundstation.errors): 0 success, 2 bad input (the message names what is wrong;
nothing is written), 1 a run that failed, 130 interrupted.
"""

from __future__ import annotations

import argparse
import signal
import sys

from groundstation import bench_command, commands, modes, offline, sitl, watch
from groundstation.campaign import command as campaign
from groundstation.client.vehicle import ClientError
from groundstation.errors import EXIT_BAD_INPUT, UsageError
from sim_bridge.scenario import ScenarioError


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``gcs CMD: error: argument --X: ...`` and exit 2 (the
    usage is for --help, not for every mistake)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="gcs", description="maneuver-sitl ground station")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    offline.add_parsers(sub)
    sitl.add_parser(sub)
    commands.add_parsers(sub)
    modes.add_parsers(sub)
    watch.add_parser(sub)
    bench_command.add_parser(sub)
    campaign.add_parser(sub)
    return ap


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ScenarioError, UsageError) as e:
        print(f"gcs: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ClientError as e:
        print(f"gcs: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("gcs: interrupted", file=sys.stderr)
        return 130


def entry() -> None:
    """The ``gcs`` program. SIGTERM (kill, a service manager) and SIGHUP (the terminal closed)
    end a command as Ctrl-C does, its processes stopped and its outputs kept, instead of an exit
    that would leave the firmware and plant it started running."""
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _interrupt)
    sys.exit(main())


if __name__ == "__main__":
    entry()
