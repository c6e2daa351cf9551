"""The array namespace: numpy arrays over a batch of vehicles (fcu.xp). A Python float
argument, a value the whole batch shares, still goes to math (fcu.xp.scalar), so what is
shared is computed exactly as one vehicle alone computes it."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import fcu.xp.scalar as scalar_xp


def _unary(np_f: Any, math_f: Any) -> Any:
    def f(x: Any) -> Any:
        return math_f(x) if type(x) is float else np_f(x)

    f.__name__ = np_f.__name__
    return f


def _binary(np_f: Any, py_f: Any) -> Any:
    def f(a: Any, b: Any) -> Any:
        return py_f(a, b) if type(a) is float and type(b) is float else np_f(a, b)

    f.__name__ = np_f.__name__
    return f


sin, cos, tan = _unary(np.sin, math.sin), _unary(np.cos, math.cos), _unary(np.tan, math.tan)
asin, atan = _unary(np.arcsin, math.asin), _unary(np.arctan, math.atan)
atan2 = _binary(np.arctan2, math.atan2)
tanh, sqrt, exp = _unary(np.tanh, math.tanh), _unary(np.sqrt, math.sqrt), _unary(np.exp, math.exp)
minimum = _binary(np.minimum, scalar_xp.minimum)
maximum = _binary(np.maximum, scalar_xp.maximum)
logical_not = np.logical_not


def guard(x: Any, lo: Any, hi: Any, bit: int) -> tuple[Any, Any]:
    """(x clipped to [lo, hi], ``bit`` where x was outside, else 0), elementwise."""
    if type(x) is float and type(lo) is float and type(hi) is float:
        return scalar_xp.guard(x, lo, hi, bit)
    return np.minimum(np.maximum(x, lo), hi), ((x < lo) | (x > hi)) * bit
