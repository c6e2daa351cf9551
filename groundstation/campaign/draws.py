"""The per-run draws of a campaign: distributions over a scenario key's values, sampled from a
generator seeded by the run alone.

    { uniform = [lo, hi] }        lo <= x <= hi (vectors: [[lo0, lo1, lo2], [hi0, hi1, hi2]])
    { loguniform = [lo, hi] }     exp of a uniform draw in [ln lo, ln hi], 0 < lo <= hi
    { normal = [mean, std] }      std >= 0 (vectors: [[means], [stds]])
    { choice = [v1, v2, ...] }    one of the values, each equally likely

Each draw of run d of a campaign with seed S comes from ``numpy.random.default_rng(seed)``
with ``seed = run_seed(S, d)``, the keys sampled in the order the spec lists them: a run's
values depend on (S, d) only, never on which worker or machine draws them, and one run can be
drawn again from its seed alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

KINDS = ("uniform", "loguniform", "normal", "choice")


@dataclass(frozen=True)
class Draw:
    """One key's distribution: ``kind`` of KINDS with its arguments (``args``: (lo, hi),
    (mean, std), each a float or a 3-list for a vector key, or the tuple of choices)."""

    key: str
    kind: str
    args: tuple

    def sample(self, rng: np.random.Generator) -> Any:
        """One value: a float, a list of 3 floats, or one of the choices."""
        if self.kind == "choice":
            return self.args[int(rng.integers(len(self.args)))]
        a, b = (np.asarray(x, dtype=float) for x in self.args)
        if self.kind == "uniform":
            x = rng.uniform(a, b)
        elif self.kind == "loguniform":
            x = np.exp(rng.uniform(np.log(a), np.log(b)))
        else:
            x = rng.normal(a, b)
        return x.tolist() if isinstance(self.args[0], list) else float(x)


def run_seed(seed: int, draw: int) -> int:
    """The seed of draw ``draw`` of a campaign seeded ``seed`` (a 32-bit integer)."""
    return int(np.random.SeedSequence([seed, draw]).generate_state(1)[0])


def args_problem(kind: str, args: Any, vector: bool) -> str | None:
    """Why ``args`` are not arguments of a ``kind`` distribution over a number (or a vector of
    3 when ``vector``), or None."""
    if kind == "choice":
        if not isinstance(args, list) or not args:
            return "choice needs a non-empty list of values"
        return None
    if not isinstance(args, list) or len(args) != 2:
        return f"{kind} needs a list of two entries, got {args!r}"
    if vector:
        if not all(isinstance(a, list) and len(a) == 3 and all(_real(x) for x in a)
                   for a in args):
            return f"{kind} over a vector key needs two lists of 3 numbers, got {args!r}"
        pairs = list(zip(args[0], args[1]))
    else:
        if not all(_real(x) for x in args):
            return f"{kind} needs two numbers, got {args!r}"
        pairs = [tuple(args)]
    return next(filter(None, (_pair_problem(kind, a, b) for a, b in pairs)), None)


def _real(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x)


def _pair_problem(kind: str, a: float, b: float) -> str | None:
    if kind == "normal":
        return None if b >= 0 else f"normal needs std >= 0, got {b!r}"
    if a > b:
        return f"{kind} needs lo <= hi, got [{a!r}, {b!r}]"
    if kind == "loguniform" and a <= 0:
        return f"loguniform needs lo > 0, got {a!r}"
    return None


def support(d: Draw) -> list[Any]:
    """The values that bound what ``d`` can draw (the range ends, or every choice); empty for
    the normal distribution, whose draws are checked run by run."""
    if d.kind == "choice":
        return list(d.args)
    if d.kind == "normal":
        return []
    return list(d.args)
