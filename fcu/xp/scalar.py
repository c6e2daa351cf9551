"""The scalar namespace: Python floats, the firmware's path (fcu.xp). math's functions
themselves, and clips that compare as the firmware's branches did."""

from __future__ import annotations

import math
import operator

sin, cos, tan, asin, atan, atan2 = math.sin, math.cos, math.tan, math.asin, math.atan, math.atan2
tanh, sqrt, exp = math.tanh, math.sqrt, math.exp
logical_not = operator.not_


def minimum(a: float, b: float) -> float:
    """min(a, b), at a third of the builtin's cost."""
    return b if b < a else a


def maximum(a: float, b: float) -> float:
    """max(a, b), at a third of the builtin's cost."""
    return b if b > a else a


def guard(x: float, lo: float, hi: float, bit: int) -> tuple[float, int]:
    """(x clipped to [lo, hi], ``bit`` where x was outside, else 0); NaN passes unflagged."""
    if x < lo:
        return lo, bit
    if x > hi:
        return hi, bit
    return x, 0
