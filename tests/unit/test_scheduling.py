"""How the processes ask to be run (fcu.platform.scheduling) and what keeps the real-time loop on
time:
CPU pinning, SCHED_FIFO when the OS allows it, a flood shed past the tick's deadline, and a
start command that does not redo the path checks in the loop."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import common as M

from fcu.mavlink.link import ALWAYS_DECODED, UdpLink
from fcu.modules.core import FirmwareCore
from fcu.modules.navigator import param_path
from fcu.platform.scheduling import set_realtime_priority
from groundstation.launcher import lockstep_cpu
from tests.conftest import ROOT
from tests.stack import env, free_ports, stop


def _fifo_allowed() -> bool:
    r = subprocess.run([sys.executable, "-c", "import os; os.sched_setscheduler(0, "
                        "os.SCHED_FIFO, os.sched_param(1))"], capture_output=True, timeout=20)
    return r.returncode == 0


def _wait_for(pred, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_fcu_and_bridge_run_on_the_cpu_they_are_given(tmp_path):
    cpu = max(os.sched_getaffinity(0))
    plant, gcs, api = free_ports(3)
    procs = [
        subprocess.Popen([sys.executable, "-m", "sim_bridge.bridge", "--port", str(plant),
                          "--cpu", str(cpu), "--quiet"], stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env(), cwd=ROOT),
        subprocess.Popen([sys.executable, "-m", "fcu.app", "--plant", f"127.0.0.1:{plant}",
                          "--gcs-port", str(gcs), "--api-port", str(api), "--cpu", str(cpu),
                          "--params", str(tmp_path / "p.params")], stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env(), cwd=ROOT),
    ]
    try:
        for p in procs:
            assert _wait_for(lambda p=p: os.sched_getaffinity(p.pid) == {cpu})
    finally:
        for p in procs:
            stop(p)
    fcu_err = procs[1].stderr.read().decode()
    assert f"on CPU {cpu}" in fcu_err, fcu_err


@pytest.mark.skipif(not _fifo_allowed(), reason="this machine refuses SCHED_FIFO")
def test_realtime_fcu_takes_the_fifo_priority_it_asks_for(tmp_path):
    plant, gcs, api = free_ports(3)
    p = subprocess.Popen([sys.executable, "-m", "fcu.app", "--mode", "realtime", "--plant",
                          f"127.0.0.1:{plant}", "--gcs-port", str(gcs), "--api-port", str(api),
                          "--rt-priority", "7", "--params", str(tmp_path / "p.params")],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, env=env(), cwd=ROOT)
    try:
        assert _wait_for(lambda: os.sched_getscheduler(p.pid) == os.SCHED_FIFO)
        assert os.sched_getparam(p.pid).sched_priority == 7
    finally:
        stop(p)
    assert "SCHED_FIFO 7" in p.stderr.read().decode()


def test_priority_zero_leaves_the_policy_alone():
    before = os.sched_getscheduler(0)
    assert set_realtime_priority(0) is None
    assert os.sched_getscheduler(0) == before


@pytest.mark.parametrize("args", [("--cpu", "4096"), ("--rt-priority", "100"),
                                  ("--rt-priority", "x"), ("--spin-us", "-1")])
def test_bad_scheduling_options_exit_2(args):
    r = subprocess.run([sys.executable, "-m", "fcu.app", *args], capture_output=True,
                       text=True, timeout=20, cwd=ROOT, env=env())
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and args[0] in lines[-1], r.stderr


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
