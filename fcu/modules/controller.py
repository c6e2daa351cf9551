"""The controller driver: the paper's control law (fcu.control) run once per new frame, its
state kept between frames, its guards counted. No I/O.

PX4 runs its position and attitude controllers as modules around pure libraries; this is the
same split. The driver owns the controller's dynamic state (k_hat, rho, w_s, the four filter
vectors) and its configuration built from the parameter table (``config_from_params``, the one
place parameter names become gains, guards and the vehicle model). What it flies is the
Reference the navigator hands it each step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from fcu import params as ptable
from fcu.contracts import Measurement, Reference
from fcu.control import (
    ControllerConfig,
    ControllerState,
    Evaluation,
    Gains,
    Limits,
    advance,
    evaluate,
    initial_state,
)
from fcu.control.outer_loop import SAT_ASIN, SAT_FZ, SAT_KHAT, SAT_THETA, SAT_THRUST, SAT_TILT

SAT_NAMES = {SAT_FZ: "fz", SAT_TILT: "tilt", SAT_THRUST: "thrust", SAT_KHAT: "k_hat",
             SAT_THETA: "theta", SAT_ASIN: "asin"}


def config_from_params(values: Mapping[str, float]) -> ControllerConfig:
    """The controller's gains, guards and vehicle model from ``{name: value}`` (MAN_*, LIM_*);
    missing names take their table defaults."""
    v = ptable.defaults()
    v.update(values)
    return ControllerConfig(
        gains=Gains(c1=v["MAN_C1"], c2=v["MAN_C2"], c3=v["MAN_C3"], c4=v["MAN_C4"],
                    d1=v["MAN_D1"], lam=v["MAN_LAMBDA"], gamma=v["MAN_GAMMA"], p=v["MAN_P"],
                    kappa2=v["MAN_KAPPA2"], kappa3=v["MAN_KAPPA3"]),
        limits=Limits(k_hat_min=v["LIM_KHAT_MIN"], k_hat_max=v["LIM_KHAT_MAX"],
                      thrust_min=v["LIM_THR_MIN"], thrust_max=v["LIM_THR_MAX"],
                      tilt_max=v["LIM_TILT"], theta_max=v["LIM_THETA"], fz_min=v["LIM_FZ_MIN"]),
        J=(v["MAN_JXX"], v["MAN_JYY"], v["MAN_JZZ"]),
        g=v["MAN_G"],
    )


@dataclass
class ControllerCounters:
    """Steps run, non-finite outputs, steps on which any guard saturated, and steps on which
    each guard saturated."""

    steps: int = 0
    nonfinite: int = 0
    saturated: int = 0
    saturations: dict[str, int] = field(default_factory=lambda: {n: 0 for n in SAT_NAMES.values()})


class Controller:
    """The control law with its state between frames."""

    def __init__(self, values: Mapping[str, float]) -> None:
        self.cfg: ControllerConfig = config_from_params(values)
        self.st: ControllerState = initial_state(values["MAN_KHAT0"], values["MAN_RHO0"])
        self.ev: Evaluation | None = None
        self.c = ControllerCounters()

    def configure(self, values: Mapping[str, float]) -> None:
        """Take a new parameter set; applies from the next step."""
        self.cfg = config_from_params(values)

    def reset(self, k_hat0: float, rho0: float) -> None:
        """The paper's initial controller state (the start of a maneuver)."""
        self.st = initial_state(k_hat0, rho0)

    def advance(self, dt: float) -> None:
        """Move the state on by dt [s] with the last evaluation's signals held."""
        self.st = advance(self.cfg, self.st, self.ev, dt)

    def evaluate(self, ref: Reference, m: Measurement, t: float) -> Evaluation | None:
        """Evaluate the laws at maneuver time t [s]; None (counted) if the output is not finite."""
        ev = evaluate(self.cfg, ref, self.st, m, t)
        self.ev = ev
        c = self.c
        c.steps += 1
        if ev.sat:
            c.saturated += 1
            for bit, name in SAT_NAMES.items():
                if ev.sat & bit:
                    c.saturations[name] += 1
        u, tau = ev.u, ev.tau
        if not (math.isfinite(u) and math.isfinite(tau[0]) and math.isfinite(tau[1])
                and math.isfinite(tau[2])):
            c.nonfinite += 1
            return None
        return ev

    def hover_thrust(self) -> float:
        """MAN_G / k_hat: the thrust that holds the estimated mass, within the thrust limits."""
        lim = self.cfg.limits
        u = self.cfg.g / self.st.k_hat
        return min(max(u, lim.thrust_min), lim.thrust_max) if math.isfinite(u) else 0.0
