"""Link faults the plant bridge injects, as ArduPilot's SIM_UART_LOSS does: every state datagram
sent (resends included) and every actuator reply received is lost with probability ``loss``,
duplicated with ``dup``, or held back and delivered after the next one with ``reorder``
(receive-side faults act on the decoded reply); ``delay`` adds a fixed latency to every state
datagram (the bridge's send queue). The fate of the i-th datagram of each direction depends only
on (seed, direction, i), so a run is reproducible given the seed. See docs/faults.md.
"""

from __future__ import annotations

import argparse
import math
import random
from dataclasses import dataclass

from fcu.platform.argtypes import bounded, int_range, probability


@dataclass(frozen=True)
class FaultSpec:
    """Link faults to inject: probabilities per datagram (0..1), delay [s], RNG seed."""

    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("loss", "dup", "reorder"):
            p = getattr(self, name)
            if not (math.isfinite(p) and 0.0 <= p <= 1.0):
                raise ValueError(f"{name} must be a probability within [0, 1], got {p!r}")
        if not (math.isfinite(self.delay) and 0.0 <= self.delay <= 10.0):
            raise ValueError(f"delay must be within [0, 10] s, got {self.delay!r}")

    @property
    def active(self) -> bool:
        return bool(self.loss or self.dup or self.reorder or self.delay)


@dataclass
class FaultStats:
    """What the fault injector did (counts of datagrams)."""

    lost_tx: int = 0  # state datagrams never sent
    dup_tx: int = 0  # state datagrams sent twice
    reordered_tx: int = 0  # state datagrams held and sent after the next one
    lost_rx: int = 0  # actuator replies dropped after decoding
    dup_rx: int = 0  # actuator replies handled twice
    reordered_rx: int = 0  # actuator replies held and handled after the next one
    delayed: int = 0  # state datagrams that went through the delay queue


class FaultInjector:
    """Decides the fate of each datagram of one direction ("tx" or "rx").

    Three uniform draws per datagram, always (loss, dup, reorder), from an RNG per direction
    seeded with (seed, direction): the i-th datagram's fate depends on nothing else.
    """

    def __init__(self, spec: FaultSpec, stats: FaultStats) -> None:
        self.spec = spec
        self.stats = stats
        self._rng = {d: random.Random(f"{spec.seed}/{d}") for d in ("tx", "rx")}
        self._held: dict[str, object] = {}

    def route(self, direction: str, item: object) -> list:
        """What to deliver now in place of ``item``: nothing (lost, or held back), the item
        (twice if duplicated), followed by a datagram held back earlier."""
        rng = self._rng[direction]
        spec = self.spec
        lost = rng.random() < spec.loss
        dup = rng.random() < spec.dup
        reorder = rng.random() < spec.reorder
        st = self.stats
        if lost:  # a held datagram waits for the next one that really goes out
            setattr(st, f"lost_{direction}", getattr(st, f"lost_{direction}") + 1)
            return []
        out = [item, item] if dup else [item]
        if dup:
            setattr(st, f"dup_{direction}", getattr(st, f"dup_{direction}") + 1)
        held = self._held.pop(direction, None)
        if held is not None:
            return out + [held]
        if reorder:
            setattr(st, f"reordered_{direction}", getattr(st, f"reordered_{direction}") + 1)
            self._held[direction] = item
            return out[1:]
        return out


def add_fault_options(p: argparse.ArgumentParser) -> None:
    """The link-fault options (``--loss --dup --reorder --delay --fault-seed``), shared by
    ``sim-bridge`` and ``gcs sitl`` so both parse the same values the same way."""
    f = p.add_argument_group("link faults (per datagram, both directions; see docs/faults.md)")
    f.add_argument("--loss", type=probability("--loss"), default=0.0, metavar="P",
                   help="probability that a state frame sent or an actuator reply received is "
                        "lost (default 0)")
    f.add_argument("--dup", type=probability("--dup"), default=0.0, metavar="P",
                   help="probability that a datagram is duplicated (default 0)")
    f.add_argument("--reorder", type=probability("--reorder"), default=0.0, metavar="P",
                   help="probability that a datagram is held and delivered after the next one "
                        "(default 0)")
    f.add_argument("--delay", type=bounded("--delay", 0.0, 10000.0, unit="ms"), default=0.0,
                   metavar="MS",
                   help="fixed extra latency of every state frame sent [ms] (default 0)")
    f.add_argument("--fault-seed", type=int_range("--fault-seed", 0, 2**63 - 1), default=0,
                   metavar="N",
                   help="seed of the fault pattern (default 0): same seed, same faults")
