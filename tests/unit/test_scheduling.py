"""How the processes ask to be run (fcu.platform.scheduling) and what keeps the real-time loop on
time, in process: priority 0 leaves the policy alone, lockstep vehicles take the CPUs in turn,
a flood shed past the tick's deadline, and a start command that does not redo the path checks
in the loop. Through processes: tests/integration and tests/e2e test_scheduling.py."""

from __future__ import annotations

import os
import time

from pymavlink.dialects.v20 import common as M

from fcu.mavlink.link import ALWAYS_DECODED, UdpLink
from fcu.modules.core import FirmwareCore
from fcu.modules.navigator import param_path
from fcu.platform.scheduling import set_realtime_priority
from groundstation.launcher import lockstep_cpu


def test_priority_zero_leaves_the_policy_alone():
    before = os.sched_getscheduler(0)
    assert set_realtime_priority(0) is None
    assert os.sched_getscheduler(0) == before


def test_lockstep_vehicles_take_the_cpus_in_turn():
    cpus = sorted(os.sched_getaffinity(0))
    assert [lockstep_cpu(i) for i in range(2 * len(cpus))] == cpus + cpus


def test_a_flood_past_the_deadline_is_shed_not_decoded():
    """Past its deadline a ground-station read decodes ALWAYS_DECODED datagrams and sheds the
    rest (counted); before it, everything is decoded."""
    rx, tx = UdpLink(), UdpLink()
    try:
        hb = tx.pack(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        for _ in range(20):
            tx.send_bytes(hb, rx.address)
        time.sleep(0.05)
        got = rx.recv(0.0, 64, deadline=time.monotonic() - 1.0)
        assert len(got) == ALWAYS_DECODED
        assert rx.stats.by_reason.get("shed") == 20 - ALWAYS_DECODED
        for _ in range(20):
            tx.send_bytes(hb, rx.address)
        time.sleep(0.05)
        assert len(rx.recv(0.0, 64, deadline=time.monotonic() + 10.0)) == 20
    finally:
        rx.close()
        tx.close()


def test_start_reuses_the_path_verdict_of_its_parameters(monkeypatch):
    """The dense path checks run at boot and again only when a parameter changed, so a start
    command does not stall the real-time loop with them."""
    calls = []
    real = param_path.path_flyability
    monkeypatch.setattr(param_path, "path_flyability", lambda v: calls.append(1) or real(v))
    core = FirmwareCore()
    assert len(calls) == 1  # at boot
    core.arm()
    assert core.start() is None and len(calls) == 1
    core.stop()
    values = dict(core.values)
    values["SPD_AMP"] = values["SPD_AMP"] * 0.5
    core.set_params(values)
    assert core.start() is None and len(calls) == 2  # new parameters: checked again
