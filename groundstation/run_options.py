"""The options of a flight (``gcs simulate``, ``gcs sitl``): where its outputs go, how long and
how fast it flies, and what the error summary leaves out; checked before anything runs."""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass
from pathlib import Path

from fcu.platform.argtypes import nonnegative, positive, rate_hz
from groundstation.errors import UsageError
from sim_bridge.scenario import Scenario

MAX_TRANSIENT_S = 50.0  # the default transient: min(50 s, a quarter of the flight)


def add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="built-in scenario name (e.g. paper) or a .toml file")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--duration", type=positive("--duration"), metavar="S",
                   help="maneuver seconds (default: the scenario's run.duration)")
    p.add_argument("--rate", type=rate_hz(), metavar="HZ",
                   help="control rate in Hz (default: the scenario's run.rate, 500 Hz for paper)")
    p.add_argument("--transient", type=nonnegative("--transient"), metavar="S",
                   help="seconds excluded from the error summary (default min(50, duration/4))")


@dataclass(frozen=True)
class RunSettings:
    duration: float  # [s]
    rate: float  # [Hz]
    transient: float  # [s]
    out: Path


def run_settings(args: argparse.Namespace, sc: Scenario) -> RunSettings:
    """The flight's settings (the scenario's where the options say nothing); UsageError for a
    flight of less than one step or an output path that cannot be a directory."""
    duration = args.duration if args.duration is not None else sc.duration
    rate = args.rate if args.rate is not None else sc.rate
    if rate * duration < 1.0:
        raise UsageError(f"--duration {duration:g} at --rate {rate:g} is less than one step")
    transient = args.transient if args.transient is not None else default_transient(duration)
    return RunSettings(duration, rate, transient, checked_out_dir(args.out))


def default_transient(duration: float) -> float:
    """Seconds the error summary leaves out when nothing says: min(50 s, a quarter of the
    flight's ``duration`` [s])."""
    return min(MAX_TRANSIENT_S, duration / 4.0)


def checked_out_dir(text: str) -> Path:
    """``--out DIR`` that is a directory or does not exist yet, under a directory (nothing is
    made here: ``make_out_dir`` does that once every other check has passed)."""
    out = Path(text)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory")
    parent = out.absolute()
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise UsageError(f"--out {out}: {parent} is not a directory")
    return out


def make_out_dir(out: Path) -> Path:
    """Make ``--out DIR``; a UsageError naming it if it cannot be made or written."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"--out {out}: cannot create the directory: {e.strerror or e}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise UsageError(f"--out {out}: the directory is not writable")
    return out
