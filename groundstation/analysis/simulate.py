"""The closed loop in one process: the firmware core against the plant, no network.

This is what ``gcs simulate`` runs. It drives fcu.modules.core.FirmwareCore exactly as the fcu
process does in lockstep (with its control allocation when the vehicle takes motor commands),
against the scenario's true vehicle (sim_bridge.model: rigid or rotors, drag, wind), frame by
frame, with the plant's clock in integer microseconds: frame k has time_usec = k * dt_us,
dt_us = round(1e6 / rate). The controller evaluates at each frame and its outputs are held
while the plant advances to the next one. The only difference from a lockstep SITL flight is
the wire: here the firmware sees the plant's float64 state, over MAVLink it sees float32
fields.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from fcu.modules.control_allocator import motor_output
from fcu.modules.core import FirmwareCore
from fcu.modules.navigator.mission import build_plan
from groundstation.analysis import failures as F
from sim_bridge.model import PlantModel
from sim_bridge.scenario import Scenario

Row = tuple[float, ...]
#: what a step raises on non-finite values (math.cos(inf), a division by 0.0)
ARITHMETIC = (ValueError, ZeroDivisionError, OverflowError)


@dataclass
class Flown:
    """A flight of ``fly``: its telemetry rows (groundstation.analysis.telemetry.COLUMNS), the OR
    of every step's saturation flags, the rows (steps) on which any guard saturated, and why it
    was lost (groundstation.analysis.failures; None: it flew the whole duration)."""

    rows: list[Row]
    sat_all: int
    sat_steps: int
    failure: str | None = None
    saturations: dict[str, int] = field(default_factory=dict)  # steps saturated, by guard


def run_closed_loop(sc: Scenario, duration: float, rate: float, substeps: int = 1,
                    progress: Callable[[int, int], None] | None = None,
                    saturations: dict[str, int] | None = None) -> tuple[list[Row], int]:
    """Fly the scenario for ``duration`` [s] at ``rate`` [Hz]; return (telemetry rows, the OR
    of every step's saturation flags). Rows follow groundstation.analysis.telemetry.COLUMNS, one
    per step including t = duration. ``saturations``, if given, receives the steps on which
    each guard of the law and each axis of the control allocation saturated (the firmware's
    sat_count, by name)."""
    f = _loop(sc, duration, rate, substeps, progress, watch=False)
    if saturations is not None:
        saturations.update(f.saturations)
    return f.rows, f.sat_all


def fly(sc: Scenario, duration: float, rate: float, substeps: int = 1) -> Flown:
    """``run_closed_loop``'s flight, ended at the first step that loses it (the rules of
    groundstation.analysis.failures): the rows up to there are the same."""
    return _loop(sc, duration, rate, substeps, None, watch=True)


def _core(sc: Scenario, rate: float, rows: list[Row]) -> FirmwareCore:
    core = FirmwareCore(sc.params, rate, log_row=rows.append)
    core.locate(sc.initial.measurement())  # as in SITL: where it is before the start
    if sc.waypoints:
        plan = build_plan(sc.mission_items(), sc.params)
        if isinstance(plan, str):  # load_scenario checked it already
            raise ValueError(plan)
        core.set_mission(plan)
    core.arm()
    core.start()
    return core


def _loop(sc: Scenario, duration: float, rate: float, substeps: int,
          progress: Callable[[int, int], None] | None, watch: bool) -> Flown:
    rows: list[Row] = []
    sat_all = sat_steps = 0
    core = _core(sc, rate, rows)
    dt_us = int(round(1e6 / rate))
    dt = dt_us / 1e6
    n = int(round(duration * 1e6 / dt_us))
    plant = PlantModel(sc.vehicle, sc.initial, sc.wind, dt)
    motors = motor_output(core.values)
    every = max(1, n // 200)
    failure = None
    try:
        for k in range(n + 1):
            w = core.step(k * dt_us, plant.state.measurement())
            sat_all |= core.ev.sat
            if not core.running:  # the failsafe stopped the maneuver (non-finite output)
                failure = F.nonfinite_text(k * dt_us / 1e6)
                break
            sat_steps += core.ev.sat != 0
            if watch and (failure := F.row_failure(k, rows[-1])):
                break
            if k == n:
                break
            plant.step(core.outputs(k * dt_us, w, True, motors), dt, substeps)
            if progress is not None and k % every == 0:
                progress(k, n)
    except ARITHMETIC:
        if not watch:
            raise
        failure = F.nonfinite_text(len(rows) * dt_us / 1e6)  # the first step without its row
    if progress is not None:
        progress(n, n)
    return Flown(rows, sat_all, sat_steps, failure, core.saturations())
