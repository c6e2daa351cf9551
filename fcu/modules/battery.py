"""The simulated battery, as PX4 SITL's battery_simulator: the charge the motors draw, the
voltage that falls with it, what BATTERY_STATUS and SYS_STATUS report. No I/O.

Model (SI units, on the firmware clock):

    I = SIM_BAT_I_IDLE + SIM_BAT_A_PER_N * u          while armed (u: collective thrust [N]),
        0                                              disarmed
    used [mAh] += I dt / 3.6
    remaining = max(SIM_BAT_MIN_PCT / 100, 1 - used / BAT1_CAPACITY)
    V = BAT1_N_CELLS (V_empty + (V_charged - V_empty) remaining) - BAT1_R_INTERNAL I

A linear open-circuit curve and an ohmic sag: enough for a ground station to show a draining,
sagging pack, not a cell chemistry model.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

LOW = 0.15  # below this remaining fraction the battery is low (SYS_STATUS health, charge state)
CRITICAL = 0.07


@dataclass(frozen=True, slots=True)
class BatteryState:
    """What the battery reports: voltage [V], current [A], charge used [mAh], remaining
    [0, 1]."""

    voltage: float
    current: float
    used_mah: float
    remaining: float

    @property
    def healthy(self) -> bool:
        return self.remaining > LOW


class Battery:
    """The pack, stepped with the thrust the controller commands."""

    def __init__(self, values: Mapping[str, float]) -> None:
        self.used_mah = 0.0
        self.current = 0.0
        self.configure(values)

    def configure(self, values: Mapping[str, float]) -> None:
        self.capacity = values["BAT1_CAPACITY"]
        self.cells = values["BAT1_N_CELLS"]
        self.v_charged = values["BAT1_V_CHARGED"]
        self.v_empty = values["BAT1_V_EMPTY"]
        self.r = values["BAT1_R_INTERNAL"]
        self.a_per_n = values["SIM_BAT_A_PER_N"]
        self.i_idle = values["SIM_BAT_I_IDLE"]
        self.floor = values["SIM_BAT_MIN_PCT"] / 100.0

    def step(self, dt: float, u: float, armed: bool) -> None:
        """Draw the current of thrust ``u`` [N] for ``dt`` [s]."""
        self.current = self.i_idle + self.a_per_n * max(0.0, u) if armed else 0.0
        self.used_mah += self.current * dt / 3.6

    @property
    def state(self) -> BatteryState:
        remaining = max(self.floor, 1.0 - self.used_mah / self.capacity)
        cell = self.v_empty + (self.v_charged - self.v_empty) * remaining
        return BatteryState(self.cells * cell - self.r * self.current, self.current,
                            self.used_mah, remaining)
