"""CPU pinning of a lockstep pair (--cpu on fcu and sim-bridge; gcs sitl pins by default):
the process runs where it was told, a CPU it may not use is one clear error."""

from __future__ import annotations

import os
import subprocess
import sys
import time

from groundstation.sitl import lockstep_cpu
from tests.conftest import ROOT
from tests.stack import env, free_ports, stop


def _affinity_of(proc: subprocess.Popen, timeout: float = 10.0) -> set[int]:
    """The affinity of ``proc`` once it has applied --cpu (it pins itself after parsing)."""
    deadline = time.monotonic() + timeout
    first = os.sched_getaffinity(proc.pid)
    while time.monotonic() < deadline and proc.poll() is None:
        now = os.sched_getaffinity(proc.pid)
        if now != first or len(now) == 1:
            return now
        time.sleep(0.05)
    return os.sched_getaffinity(proc.pid)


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
            assert _affinity_of(p) == {cpu}
    finally:
        for p in procs:
            stop(p)
    fcu_err = procs[1].stderr.read().decode()
    assert f"on CPU {cpu}" in fcu_err, fcu_err


def test_fcu_refuses_a_cpu_it_may_not_use():
    r = subprocess.run([sys.executable, "-m", "fcu.app", "--cpu", "4096"], capture_output=True,
                       text=True, timeout=20, cwd=ROOT, env=env())
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and "--cpu" in lines[-1] and "4096" in lines[-1], r.stderr


def test_lockstep_vehicles_take_the_cpus_in_turn():
    cpus = sorted(os.sched_getaffinity(0))
    got = [lockstep_cpu(i) for i in range(2 * len(cpus))]
    assert got == cpus + cpus
