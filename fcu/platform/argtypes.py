"""Command-line value types shared by ``fcu``, ``sim-bridge`` and ``gcs``: each parses one
option value or raises argparse.ArgumentTypeError with a message naming what is wrong."""

from __future__ import annotations

import argparse
import math
import os
import re
from collections.abc import Callable

_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?|[+-]?(nan|inf|infinity)",
                     re.IGNORECASE)


def parse_float(text: str) -> float:
    """A decimal number as people type it (``2``, ``-0.5``, ``1e-3``, ``nan``, ``inf``);
    ValueError for anything else, including what Python's float() also takes: underscores
    (``1_0``), inner spaces, hexadecimal."""
    t = text.strip()
    if not _NUMBER.fullmatch(t):
        raise ValueError(f"not a number: {text!r}")
    return float(t)


class OneLineParser(argparse.ArgumentParser):
    """argparse with one-line errors: ``PROG: error: argument --X: ...`` and exit 2 (the usage
    is for --help, not for every mistake)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def hostport(text: str) -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port)."""
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def number(name: str, lo: float = -math.inf, lo_open: bool = False) -> Callable[[str], float]:
    """A finite float >= lo (> lo with ``lo_open``); ``name`` is the option, for the message."""
    def parse(text: str) -> float:
        try:
            x = parse_float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(x) or x < lo or (lo_open and x == lo):
            what = ("a positive number" if lo == 0.0 and lo_open else
                    ">= 0" if lo == 0.0 else f"a finite number above {lo:g}" if lo_open else
                    f"a finite number >= {lo:g}" if math.isfinite(lo) else "finite")
            raise argparse.ArgumentTypeError(f"{name} must be {what}, got {text!r}")
        return x

    return parse


def positive(name: str) -> Callable[[str], float]:
    """A finite float > 0."""
    return number(name, 0.0, lo_open=True)


def nonnegative(name: str) -> Callable[[str], float]:
    """A finite float >= 0."""
    return number(name, 0.0)


def int_range(name: str, lo: int, hi: int) -> Callable[[str], int]:
    """An integer within [lo, hi]."""
    def parse(text: str) -> int:
        t = text.strip()
        if not re.fullmatch(r"[+-]?\d+", t):
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}")
        v = int(t)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{name} must be within [{lo}, {hi}], got {v}")
        return v

    return parse


def bounded(name: str, lo: float, hi: float, lo_open: bool = False,
            unit: str = "") -> Callable[[str], float]:
    """A finite float within [lo, hi] ((lo, hi] with ``lo_open``); ``unit`` is for the message."""
    def parse(text: str) -> float:
        try:
            x = parse_float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (math.isfinite(x) and lo <= x <= hi) or (lo_open and x == lo):
            span = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")
            raise argparse.ArgumentTypeError(f"{name} must be within {span}, got {text!r}")
        return x

    return parse


def probability(name: str) -> Callable[[str], float]:
    """A probability: a float within [0, 1]."""
    def parse(text: str) -> float:
        try:
            return bounded(name, 0.0, 1.0)(text)
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(
                f"{name} must be a probability within [0, 1], got {text!r}") from None

    return parse


def cpu(name: str) -> Callable[[str], int]:
    """A CPU this process may run on (``os.sched_getaffinity``), for pinning with --cpu."""
    def parse(text: str) -> int:
        t = text.strip()
        if not re.fullmatch(r"[+-]?\d+", t):
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}")
        v = int(t)
        allowed = sorted(os.sched_getaffinity(0))
        if v not in allowed:
            raise argparse.ArgumentTypeError(
                f"{name} must be one of the CPUs this process may use {allowed}, got {v}")
        return v

    return parse


RATE_HZ = (1.0, 10000.0)  # the control and frame rates every process accepts [Hz]


def rate_hz(name: str = "--rate") -> Callable[[str], float]:
    """A control or frame rate within RATE_HZ [Hz]."""
    return bounded(name, RATE_HZ[0], RATE_HZ[1], unit="Hz")


def udp_port(name: str, lo: int = 0) -> Callable[[str], int]:
    """A UDP port number within [lo, 65535] (0: any free port)."""
    return int_range(name, lo, 65535)


def sysid(name: str = "--sysid") -> Callable[[str], int]:
    """A MAVLink system id within [1, 255]."""
    return int_range(name, 1, 255)
