"""Many vehicles flown together: the closed loop of ``gcs simulate`` stepped over a batch, every
state, gain, limit, path term and profile value a numpy array over the vehicles.

The law is fcu.control's own (``evaluate``, ``advance`` with the ARRAY namespace, fcu.xp), the
reference the navigator's parametric path (``param_reference``, its coefficients stacked), the
plant sim_bridge.plant's RK4 and ground; this module only stacks the vehicles' records into
records of arrays (``stack``), steps them as FirmwareCore and groundstation.analysis.simulate
step one vehicle (reset at the first frame, advance by the held evaluation, evaluate, RK4 with
the wrench held, the ground), and reduces each vehicle's telemetry as it goes to the numbers of
groundstation.analysis.telemetry.summary (nothing per step is kept: memory grows with the
vehicles, not with the flight).

A vehicle is lost by groundstation.analysis.failures' rules, as ``simulate.fly`` ends a flight;
it is frozen there (its numbers are those of the rows it flew) and taken out of the arrays, the
others go on.

What batches: scenarios of the rigid body without drag or wind (the plant this module integrates)
and without a waypoint mission (a spline flies alone), at the same rate and
duration, whose path terms use the same functions slot by slot and the same speed mode
(``batch_key``); every other value may differ from vehicle to vehicle. A batched vehicle's
numbers agree with the same vehicle flown alone to rounding (fcu.xp: numpy's tan, arcsin, arctan,
arctan2 and exp differ from the C library's in the last bit for some arguments).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from fcu import params as ptable
from fcu.contracts import Measurement, VehicleState
from fcu.control import advance, evaluate, initial_state
from fcu.modules.controller import config_from_params
from fcu.modules.navigator.param_path import param_reference
from fcu.xp import ARRAY
from groundstation.analysis import failures as F
from groundstation.analysis.telemetry import att_err_sq, pos_err_sq, tilt_cos, tilt_of_cos
from sim_bridge.plant import landed, rk4_step, touches_ground
from sim_bridge.scenario import Scenario

#: vehicles per batch a campaign flies together (docs/performance.md: batch_speedup)
CHUNK = 1000
#: fewer vehicles than this fly faster one by one (a batch's step has a fixed cost: gcs bench's
#: batch_speedup measured 0.86x at 10 vehicles, 8x at 100)
MIN_BATCH = 16


def batchable(sc: Scenario) -> bool:
    """True if the scenario can fly in a batch: no waypoint mission, and the plant the batch
    integrates (sim_bridge.plant's rigid body (2.1)): no rotor model, no body drag, no wind.
    The others fly one by one (groundstation.analysis.simulate, sim_bridge.model)."""
    return (not sc.waypoints and sc.vehicle.model == "rigid" and not sc.vehicle.dragged
            and sc.wind is None)


def batch_key(sc: Scenario, duration: float, rate: float) -> tuple:
    """Scenarios with equal keys fly in one batch: rate, duration, speed mode and the path's
    function per term slot."""
    v = sc.params
    codes = tuple(int(v[f"PTH_{a.upper()}{i}_F"]) for a in ptable.AXES
                  for i in range(1, ptable.MAX_TERMS + 1))
    return (float(rate), float(duration), int(v["SPD_MODE"]), codes)


# -- records of arrays -----------------------------------------------------------------------
def stack(items: Sequence[Any], arrays: bool = False) -> Any:
    """One record of the items' fields: a float field every item shares stays that float (the
    batch computes it once, as one vehicle would), a float that differs becomes an array over
    the items (always an array with ``arrays``); strings, modules and None must be shared."""
    first = items[0]
    if isinstance(first, float | int) and not isinstance(first, bool):
        vals = [float(x) for x in items]
        if not arrays and all(x == vals[0] for x in vals):
            return vals[0]
        return np.array(vals)
    if dataclasses.is_dataclass(first):
        return type(first)(**{f.name: stack([getattr(x, f.name) for x in items], arrays)
                              for f in dataclasses.fields(first)})
    if isinstance(first, tuple):
        parts = [stack([x[i] for x in items], arrays) for i in range(len(first))]
        return type(first)._make(parts) if hasattr(first, "_make") else tuple(parts)
    if any(x is not first and x != first for x in items):
        raise ValueError(f"the batch's vehicles differ in {first!r}: fly them apart")
    return first


def take(x: Any, keep: np.ndarray) -> Any:
    """The record ``x`` of arrays over the batch, on the vehicles ``keep`` (indices) only."""
    if isinstance(x, np.ndarray):
        return x[keep]
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return type(x)(**{f.name: take(getattr(x, f.name), keep) for f in dataclasses.fields(x)})
    if isinstance(x, tuple):
        parts = [take(p, keep) for p in x]
        return type(x)._make(parts) if hasattr(x, "_make") else tuple(parts)
    return x


# -- the numbers of telemetry.summary, reduced step by step ----------------------------------
@dataclasses.dataclass
class Tally:
    """telemetry.summary's numbers of every vehicle, reduced as its rows come: sums and maxima
    of the rows with t >= transient, and the last row's (summary falls back to the last row
    when no row reaches the transient); the tilt and thrust over every row; saturated steps."""

    transient: Any
    n: np.ndarray
    r2_sum: np.ndarray
    r2_max: np.ndarray
    e2_sum: np.ndarray
    e2_max: np.ndarray
    sp_max: np.ndarray
    r2_last: np.ndarray
    e2_last: np.ndarray
    sp_last: np.ndarray
    m_hat_last: np.ndarray
    t_last: np.ndarray
    rows: np.ndarray
    tilt_cos_min: np.ndarray
    u_max: np.ndarray
    sat_steps: np.ndarray

    @classmethod
    def new(cls, transient: Any, n: int) -> Tally:
        def z() -> np.ndarray:
            return np.zeros(n)

        ninf = np.full(n, -math.inf)
        return cls(transient, np.zeros(n, dtype=np.int64), z(), ninf.copy(), z(), ninf.copy(),
                   ninf.copy(), z(), z(), z(), z(), z(), np.zeros(n, dtype=np.int64),
                   np.full(n, math.inf), ninf.copy(), np.zeros(n, dtype=np.int64))

    def add(self, row: np.ndarray, t: float, r2: Any, e2: Any, sp: Any, m_hat: Any, u: Any,
            tc: Any) -> None:
        """One step's rows of the vehicles where ``row`` is true."""
        if type(self.transient) is float and row.all():
            self._add_all(t >= self.transient, t, r2, e2, sp, m_hat, u, tc)
            return
        sel = row & (t >= self.transient)
        self.n = self.n + sel
        self.r2_sum = np.where(sel, self.r2_sum + r2, self.r2_sum)
        self.e2_sum = np.where(sel, self.e2_sum + e2, self.e2_sum)
        self.r2_max = np.where(sel, np.maximum(self.r2_max, r2), self.r2_max)
        self.e2_max = np.where(sel, np.maximum(self.e2_max, e2), self.e2_max)
        self.sp_max = np.where(sel, np.maximum(self.sp_max, sp), self.sp_max)
        self.r2_last = np.where(row, r2, self.r2_last)
        self.e2_last = np.where(row, e2, self.e2_last)
        self.sp_last = np.where(row, sp, self.sp_last)
        self.m_hat_last = np.where(row, m_hat, self.m_hat_last)
        self.t_last = np.where(row, t, self.t_last)
        self.rows = self.rows + row
        self.tilt_cos_min = np.where(row, np.minimum(self.tilt_cos_min, tc), self.tilt_cos_min)
        self.u_max = np.where(row, np.maximum(self.u_max, u), self.u_max)

    def _add_all(self, sel: bool, t: float, r2: Any, e2: Any, sp: Any, m_hat: Any, u: Any,
                 tc: Any) -> None:
        """``add`` when every vehicle logs a row and shares the transient (the usual step): the
        same sums and maxima, in place."""
        if sel:
            self.n += 1
            self.r2_sum += r2
            self.e2_sum += e2
            np.maximum(self.r2_max, r2, out=self.r2_max)
            np.maximum(self.e2_max, e2, out=self.e2_max)
            np.maximum(self.sp_max, sp, out=self.sp_max)
        self.r2_last, self.e2_last, self.sp_last = r2, e2, sp
        self.m_hat_last, self.t_last = m_hat, np.full(len(self.rows), t)
        self.rows += 1
        np.minimum(self.tilt_cos_min, tc, out=self.tilt_cos_min)
        np.maximum(self.u_max, u, out=self.u_max)

    def numbers(self, i: int) -> dict[str, float]:
        """Vehicle i's summary numbers (telemetry.summary's names; NaN for a vehicle of no
        rows)."""
        if self.rows[i] == 0:
            return dict.fromkeys(SUMMARY, math.nan)
        n = int(self.n[i])
        if n:
            r2s, r2m, e2s, e2m, spm = (float(self.r2_sum[i]), float(self.r2_max[i]),
                                       float(self.e2_sum[i]), float(self.e2_max[i]),
                                       float(self.sp_max[i]))
        else:  # no row reached the transient: the last row alone
            n = 1
            r2s = r2m = float(self.r2_last[i])
            e2s = e2m = float(self.e2_last[i])
            spm = float(self.sp_last[i])
        return {"t_end": float(self.t_last[i]), "m_hat_final": float(self.m_hat_last[i]),
                "pos_err_rms": math.sqrt(r2s / n), "pos_err_max": math.sqrt(r2m),
                "pos_err_sq_final": float(self.r2_last[i]), "att_err_rms": math.sqrt(e2s / n),
                "att_err_max": math.sqrt(e2m), "speed_err_max": spm,
                "tilt_max": tilt_of_cos(float(self.tilt_cos_min[i])),
                "thrust_max": float(self.u_max[i])}


SUMMARY = ("t_end", "m_hat_final", "pos_err_rms", "pos_err_max", "pos_err_sq_final",
           "att_err_rms", "att_err_max", "speed_err_max", "tilt_max", "thrust_max")


# -- the loop --------------------------------------------------------------------------------
@dataclasses.dataclass
class _Batch:
    """What is stepped: the vehicles still flying (``ids``: their places in the batch)."""

    ids: np.ndarray
    cfg: Any
    ref: Any
    plant: Any
    st: Any
    s: VehicleState
    tally: Tally
    ev: Any = None

    def keep(self, keep: np.ndarray) -> None:
        for name in ("ids", "cfg", "ref", "plant", "st", "s", "tally", "ev"):
            setattr(self, name, take(getattr(self, name), keep))


def _build(scs: Sequence[Scenario], transients: Sequence[float]) -> _Batch:
    refs = [param_reference(sc.params) for sc in scs]
    ref = dataclasses.replace(stack(refs), xp=ARRAY)
    cfg = stack([config_from_params(sc.params) for sc in scs])
    st = stack([initial_state(sc.params["MAN_KHAT0"], sc.params["MAN_RHO0"]) for sc in scs],
               arrays=True)
    s = stack([sc.initial for sc in scs], arrays=True)
    return _Batch(np.arange(len(scs)), cfg, ref, stack([sc.plant for sc in scs]), st, s,
                  Tally.new(stack(list(transients)), len(scs)))


def fly_batch(scs: Sequence[Scenario], duration: float, rate: float,
              transients: Sequence[float]) -> list[dict[str, Any]]:
    """Fly the scenarios together for ``duration`` [s] at ``rate`` [Hz] (batchable, of one
    ``batch_key``); per vehicle, telemetry.summary's numbers over t >= its transient [s], the
    steps on which any guard saturated (``sat_steps``) and why it was lost (``failure``, None
    when it flew the whole duration)."""
    b = _build(scs, transients)
    out: list[dict[str, Any] | None] = [None] * len(scs)
    dt_us = int(round(1e6 / rate))
    dt = dt_us / 1e6
    n = int(round(duration * 1e6 / dt_us))
    with np.errstate(all="ignore"):  # a diverging vehicle's NaN is a failure, not a warning
        for k in range(n + 1):
            failures = _step(b, k, dt_us, dt, k == n)
            for i, why in failures.items():
                out[int(b.ids[i])] = {**b.tally.numbers(i), "sat_steps": int(b.tally.sat_steps[i]),
                                      "failure": why}
            if failures:
                flying = np.ones(len(b.ids), dtype=bool)
                flying[list(failures)] = False
                b.keep(np.flatnonzero(flying))
            if len(b.ids) == 0:
                break
    return out  # type: ignore[return-value]


def _step(b: _Batch, k: int, dt_us: int, dt: float, last: bool) -> dict[int, str | None]:
    """Step k of every vehicle of ``b`` (FirmwareCore.step, then the plant); returns the
    vehicles that end here (their place in ``b``: why, None when the flight is over)."""
    t = k * dt_us / 1e6
    s = b.s
    if k > 0:
        b.st = advance(b.cfg, b.st, b.ev, dt, ARRAY)
    ev = b.ev = evaluate(b.cfg, b.ref, b.st, Measurement(s[0:3], s[3:6], s[6:9], s[9:12]), t,
                         ARRAY)
    tally = b.tally
    u, tau = ev.u, ev.tau
    out_ok = np.isfinite(u) & np.isfinite(tau[0]) & np.isfinite(tau[1]) & np.isfinite(tau[2])
    tally.sat_steps = tally.sat_steps + ((ev.sat != 0) & out_ok)
    rd = ev.r_d
    tally.add(out_ok, t, pos_err_sq(s[0], s[1], s[2], rd[0], rd[1], rd[2]),
              att_err_sq(s[6], s[7], s[8], ev.phi_d, ev.theta_d, ev.psi_d),
              abs(ev.rho_dot - ev.v_s), 1.0 / b.st.k_hat, u, tilt_cos(s[6], s[7], ARRAY))
    ends: dict[int, str | None] = {}
    if not out_ok.all():
        ends.update((int(i), F.nonfinite_text(t)) for i in np.flatnonzero(~out_ok))
    ground = F.grounded(k, s[2]) & out_ok
    flip = F.flipped(s[6], s[7]) & out_ok & ~ground
    if ground.any() or flip.any():
        ends.update((int(i), F.ground_text(t)) for i in np.flatnonzero(ground))
        ends.update((int(i), F.flipped_text(t)) for i in np.flatnonzero(flip))
    if last:
        return {i: ends.get(i) for i in range(len(b.ids))}
    nxt = rk4_step(s, u, tau, b.plant, dt, 1, ARRAY)
    down = touches_ground(nxt[2], nxt[5], xp=ARRAY)
    if down.any():
        nxt = VehicleState._make(np.where(down, a, x) for a, x in zip(landed(nxt), nxt))
    b.s = nxt  # a non-finite state makes the next step's output non-finite: lost there
    return ends
