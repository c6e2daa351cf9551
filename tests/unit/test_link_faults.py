"""Hardening against link faults (docs/faults.md), in process: the bridge's fault injector
(deterministic per seed and direction), the non-finite output failsafe of FirmwareCore, the
frame clock (new, duplicate, late, missed and reset frames), the failsafe freezing the maneuver
clock and the controller, a plant reset. Through processes: tests/integration and tests/e2e
test_link_faults.py.
"""

from __future__ import annotations

import pytest

from fcu.contracts import ZERO_WRENCH
from fcu.control import Measurement
from fcu.modules.core import FirmwareCore
from fcu.modules.plant_link import LATE_WINDOW_US, Frame, FrameClock
from sim_bridge.bridge import FaultInjector, FaultSpec, FaultStats


def hover_meas(z: float = 0.5) -> Measurement:
    return Measurement((0.0, 0.0, z), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


# -- the fault injector ------------------------------------------------------------------------
def test_fault_pattern_is_deterministic_per_seed_and_direction():
    def pattern(seed: int, direction: str, n: int = 2000) -> list[list[int]]:
        inj = FaultInjector(FaultSpec(0.1, 0.05, 0.05, 0.0, seed), FaultStats())
        return [inj.route(direction, i) for i in range(n)]

    a = pattern(3, "tx")
    assert a == pattern(3, "tx")
    assert a != pattern(4, "tx") and a != pattern(3, "rx")
    # what goes out: every datagram not lost, exactly once more if duplicated, none invented
    out = [x for group in a for x in group]
    lost = sum(1 for g in a if not g)
    assert set(out) <= set(range(2000)) and 0.05 < (2000 - len(set(out))) / 2000 < 0.15, lost
    # reorder = hold one and deliver it after the next
    inj = FaultInjector(FaultSpec(reorder=1.0), FaultStats())
    assert [inj.route("tx", i) for i in range(4)] == [[], [1, 0], [], [3, 2]]
    st = FaultStats()
    inj = FaultInjector(FaultSpec(loss=1.0, dup=1.0), st)
    assert all(inj.route("rx", i) == [] for i in range(10)) and st.lost_rx == 10
    inj = FaultInjector(FaultSpec(dup=1.0), st)
    assert inj.route("tx", 1) == [1, 1] and st.dup_tx == 1
    with pytest.raises(ValueError, match="loss"):
        FaultSpec(loss=1.5)


# -- the core and the frame clock: non-finite output, late frames, failsafe, resets ---------
def test_non_finite_measurement_zeroes_outputs_and_stops_the_maneuver():
    texts, rows = [], []
    core = FirmwareCore(notify=texts.append, log_row=rows.append)
    assert core.arm() is None and core.start() is None
    w = core.step(0, hover_meas())
    assert w.u > 0 and core.running
    nan = float("nan")
    out = core.step(2000, Measurement((nan, 0.0, 0.5), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                      (0.0, 0.0, 0.0)))
    assert out == ZERO_WRENCH and not core.running and core.controller.c.nonfinite == 1
    assert texts == ["non-finite controller output: maneuver stopped, outputs zeroed"]
    assert len(rows) == 1  # the bad step is not logged
    assert core.step(4000, hover_meas()) == ZERO_WRENCH  # stays stopped


def test_frame_clock_tells_new_duplicate_late_missed_and_reset_frames():
    clock = FrameClock(2000)
    t0 = 1_000_000
    assert [clock.classify(t0 + k * 2000) for k in range(5)] == [Frame.NEW] * 5
    assert clock.classify(t0 + 8000) is Frame.DUPLICATE  # a resend of the newest
    assert clock.classify(t0 + 6000) is Frame.LATE  # a reordered datagram: the newer is in use
    assert clock.classify(t0 + 14000) is Frame.NEW and clock.c.missed == 2
    assert clock.classify(t0 + 14000 - LATE_WINDOW_US) is Frame.LATE  # at the window's edge
    restart = t0 + 14000 - LATE_WINDOW_US - 2000
    assert clock.classify(restart) is Frame.RESET  # beyond it
    assert clock.classify(restart + 2000) is Frame.NEW  # the new clock goes on
    c = clock.c
    assert (c.frames, c.duplicates, c.late, c.resets, c.missed) == (11, 1, 2, 1, 2)
    # a changed reset counter is a restarted plant whatever its time says
    clock = FrameClock(2000)
    assert clock.classify(0, 3) is Frame.NEW and clock.classify(2000, 3) is Frame.NEW
    assert clock.classify(4000, 4) is Frame.RESET and clock.c.resets == 1


def test_failsafe_freezes_the_maneuver_clock_and_the_controller():
    core = FirmwareCore()
    assert core.arm() is None and core.start() is None
    for k in range(5):
        core.step(k * 2000, hover_meas())
    # failsafe: hover thrust of the estimated mass, no torque, nothing advances
    w = core.failsafe_hold()
    assert w.u == pytest.approx(9.8 / core.st.k_hat) and w.tau == (0.0, 0.0, 0.0)
    assert core.failsafes == 1 and core.failsafe_hold() == w and core.failsafes == 1
    assert core.status().failsafe
    t_frozen = core.t
    core.failsafe_clear()
    assert not core.status().failsafe
    core.step(8000 + 2_000_000, hover_meas())  # 2 s later
    assert core.t == pytest.approx(t_frozen + 0.002)
    core.step(8000 + 2_002_000, hover_meas())
    assert core.t == pytest.approx(t_frozen + 0.004)


def test_a_plant_reset_stops_the_maneuver():
    texts = []
    core = FirmwareCore(notify=texts.append)
    assert core.arm() is None and core.start() is None
    for k in range(100):
        core.step(1_000_000 + k * 2000, hover_meas())
    core.plant_reset()
    assert core.step(0, hover_meas()) == ZERO_WRENCH and not core.running and core.armed
    assert texts == ["plant reset detected (time went backwards): maneuver stopped"]
