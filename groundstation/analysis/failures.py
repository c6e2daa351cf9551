"""When a flight counts as lost, and why: the rules a campaign ends a run by.

A run is lost at the first control step k where

- ground contact: the vehicle is on the ground plane (z <= sim_bridge.plant.GROUND_Z) at a
  step after the first: it came down, or it could not lift off (the plant's ground holds it
  there, sim_bridge.plant.ground_contact);
- divergence: non-finite values, the controller's output not finite (the firmware's own
  guard, which stops the maneuver; a non-finite state always makes it so, since every state
  component enters the law) or a step that cannot be computed for them (Python's math raises on
  an infinite angle, numpy gives NaN); or the vehicle flipped: |phi| or |theta| reached 90
  degrees (past that the thrust points below the horizon and the Euler angles leave
  Assumption 3).

The row of a lost step is kept when it was logged (ground contact, flipped), not when its
values were not finite; a run's telemetry ends there, and its metrics (saturated steps
included) are those of the rows flown. The same rules end a run of
every mode: the one-by-one loop (groundstation.analysis.simulate.fly), the batch
(groundstation.analysis.batch) and a SITL flight's rows (``row_failure``).

The predicates are written for a Python float or a numpy array alike (booleans combined with
``&`` and ``|``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from sim_bridge.plant import GROUND_Z

GROUND = "ground contact"
DIVERGENCE = "divergence"
REFUSAL = "refusal"
CRASH = "crash"
HALF_PI = 0.5 * math.pi

Z_COL, PHI_COL, THETA_COL = 3, 7, 8  # in the telemetry rows (fcu.modules.logger.COLUMNS)


def grounded(k: int, z: Any) -> Any:
    """On the ground plane at step k >= 1 (z [m], ENU up)."""
    return (k >= 1) & (z <= GROUND_Z)


def flipped(phi: Any, theta: Any) -> Any:
    """|phi| or |theta| [rad] at or past 90 degrees."""
    return (abs(phi) >= HALF_PI) | (abs(theta) >= HALF_PI)


def ground_text(t: float) -> str:
    return f"{GROUND} at t = {t:.6g} s"


def flipped_text(t: float) -> str:
    return f"{DIVERGENCE}: flipped (|phi| or |theta| >= 90 deg) at t = {t:.6g} s"


def nonfinite_text(t: float) -> str:
    return f"{DIVERGENCE}: non-finite values at t = {t:.6g} s"


def row_failure(k: int, row: Sequence[float]) -> str | None:
    """Why telemetry row ``row`` of step ``k`` ends the run (ground contact, flipped), or None."""
    if grounded(k, row[Z_COL]):
        return ground_text(row[0])
    if flipped(row[PHI_COL], row[THETA_COL]):
        return flipped_text(row[0])
    return None


def truncate(rows: list) -> tuple[list, str | None]:
    """The rows of a flight up to and including the first that ends it, and why (None: none
    does)."""
    for k, row in enumerate(rows):
        why = row_failure(k, row)
        if why:
            return rows[: k + 1], why
    return rows, None
