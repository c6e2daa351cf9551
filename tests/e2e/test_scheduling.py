"""How the processes ask to be run (fcu.platform.scheduling), through the stack's processes: the
firmware and the plant bridge pinned to the CPU they are given. SCHED_FIFO and bad options of
fcu alone: tests/integration/test_scheduling.py; in process: tests/unit/test_scheduling.py."""

from __future__ import annotations

import os
import subprocess
import sys

from tests.harness.stack import ROOT, env, fcu_ports, free_ports, stop, wait_for


def test_fcu_and_bridge_run_on_the_cpu_they_are_given(tmp_path):
    cpu = max(os.sched_getaffinity(0))
    plant, gcs, api = free_ports(3)
    procs = [
        subprocess.Popen([sys.executable, "-m", "sim_bridge.bridge", "--port", str(plant),
                          "--cpu", str(cpu), "--quiet"], stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env(), cwd=ROOT),
        subprocess.Popen([sys.executable, "-m", "fcu.app", "--plant", f"127.0.0.1:{plant}",
                          *fcu_ports(gcs, api), "--cpu", str(cpu),
                          "--params", str(tmp_path / "p.params")], stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env(), cwd=ROOT),
    ]
    try:
        for p in procs:
            assert wait_for(lambda p=p: os.sched_getaffinity(p.pid) == {cpu}, 10.0, 0.05)
    finally:
        for p in procs:
            stop(p)
    fcu_err = procs[1].stderr.read().decode()
    assert f"on CPU {cpu}" in fcu_err, fcu_err
