"""How the firmware process asks to be run (fcu.platform.scheduling), fcu on its own: a real-time
fcu takes the SCHED_FIFO priority it asks for (where the OS allows it), and bad scheduling
options exit 2 naming the option. In process: tests/unit/test_scheduling.py; fcu and sim-bridge
pinned together: tests/e2e/test_scheduling.py."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.harness.stack import ROOT, env, fcu_ports, free_ports, run_fcu, stop, wait_for


def _fifo_allowed() -> bool:
    r = subprocess.run([sys.executable, "-c", "import os; os.sched_setscheduler(0, "
                        "os.SCHED_FIFO, os.sched_param(1))"], capture_output=True, timeout=20)
    return r.returncode == 0


@pytest.mark.skipif(not _fifo_allowed(), reason="this machine refuses SCHED_FIFO")
def test_realtime_fcu_takes_the_fifo_priority_it_asks_for(tmp_path):
    plant, gcs, api = free_ports(3)
    p = subprocess.Popen([sys.executable, "-m", "fcu.app", "--mode", "realtime", "--plant",
                          f"127.0.0.1:{plant}", *fcu_ports(gcs, api),
                          "--rt-priority", "7", "--params", str(tmp_path / "p.params")],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, env=env(), cwd=ROOT)
    try:
        assert wait_for(lambda: os.sched_getscheduler(p.pid) == os.SCHED_FIFO, 10.0, 0.05)
        assert os.sched_getparam(p.pid).sched_priority == 7
    finally:
        stop(p)
    assert "SCHED_FIFO 7" in p.stderr.read().decode()


@pytest.mark.parametrize("args", [("--cpu", "4096"), ("--rt-priority", "100"),
                                  ("--rt-priority", "x"), ("--spin-us", "-1")])
def test_bad_scheduling_options_exit_2(args):
    r = run_fcu(*args)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and args[0] in lines[-1], r.stderr
