"""gcs sitl refuses bad input before it starts any process of the stack: an unknown scenario,
bad fault and failsafe options (exit 2, one line naming the option, no output directory). The
stack flown by gcs sitl: tests/e2e/test_sitl.py.
"""

from __future__ import annotations

import subprocess
import sys

from tests.harness.stack import env, free_ports, port_args, run_gcs, stack_pids


def test_sitl_bad_scenario_starts_nothing(tmp_path):
    ports = free_ports(3)
    out = tmp_path / "out"
    r = run_gcs("sitl", "no-such", "--out", str(out), *port_args(ports))
    assert r.returncode == 2 and "no-such" in r.stderr
    assert not out.exists()
    assert stack_pids(ports) == []


def test_sitl_bad_fault_and_failsafe_options_start_nothing(tmp_path):
    cases = [("--loss", "1.5"), ("--dup", "nan"), ("--reorder", "-0.1"), ("--delay", "20000"),
             ("--fault-seed", "x"), ("--resend-timeout", "0"), ("--plant-timeout", "0"),
             ("--gcs-timeout", "-1"), ("--gcs-loss-action", "rtl")]
    procs = [(subprocess.Popen([sys.executable, "-m", "groundstation.cli", "sitl", "paper",
                                "--out", str(tmp_path / opt), opt, val],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=env()), opt) for opt, val in cases]
    for p, opt in procs:
        out, err = p.communicate(timeout=60)
        lines = err.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and opt in lines[0], (opt, err)
        assert not (tmp_path / opt).exists()
