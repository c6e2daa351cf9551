"""The firmware core flown against the plant in one process (as ``gcs simulate`` and a lockstep
flight do it), with commands in between: the flight modes' unit tests.

``Flight(scenario)`` arms nothing and starts nothing; ``fly(seconds)`` steps it (the plant
integrates while armed and, on a test stand, flying; the ground plane holds it), ``until(cond,
timeout)`` steps until a condition holds; ``rows`` are the onboard telemetry rows (t, x, y, z,
x_d, y_d, z_d, ...), ``refs`` (t_fw, r_d) of every step that flew, ``texts`` what the firmware
said.
"""

from __future__ import annotations

from collections.abc import Callable

from fcu.modules.core import FirmwareCore
from sim_bridge.plant import ground_contact, rk4_step
from sim_bridge.scenario import load_scenario


class Flight:
    def __init__(self, scenario: str = "ground", rate: float | None = None,
                 **params: float) -> None:
        self.sc = load_scenario(scenario)
        self.rate = rate or self.sc.rate
        self.rows: list[tuple[float, ...]] = []
        self.texts: list[str] = []
        self.said: list[tuple[float, str]] = []  # (firmware time [s], text)
        self.core = FirmwareCore(dict(self.sc.params, **params), self.rate,
                                 log_row=self.rows.append, notify=self._notify)
        self.dt_us = int(round(1e6 / self.rate))
        self.k = 0
        self.s = self.sc.initial
        self.refs: list[tuple[float, tuple[float, float, float]]] = []
        self.step()  # the first fix: home

    def _notify(self, text: str, severity: object = None) -> None:
        self.texts.append(text)
        self.said.append((self.t, text))

    @property
    def t(self) -> float:
        """Firmware time [s]."""
        return self.k * self.dt_us / 1e6

    def step(self) -> None:
        core = self.core
        w = core.step(self.k * self.dt_us, self.s.measurement())
        if core.running and core.ev is not None and self.rows and \
                self.rows[-1][0] == core.t:
            self.refs.append((self.t, self.rows[-1][4:7]))
        if core.armed and (core.running or not self.sc.stand):
            self.s = ground_contact(rk4_step(self.s, w.u, w.tau, self.sc.plant,
                                             self.dt_us / 1e6))
        self.k += 1

    def fly(self, seconds: float) -> None:
        for _ in range(int(round(seconds * self.rate))):
            self.step()

    def until(self, cond: Callable[[], bool], timeout: float) -> bool:
        end = self.k + int(round(timeout * self.rate))
        while self.k < end:
            if cond():
                return True
            self.step()
        return cond()

    @property
    def r(self) -> tuple[float, float, float]:
        return (self.s[0], self.s[1], self.s[2])
