"""gcs sitl: the stack as separate processes in lockstep over UDP, end to end.

Lockstep determinism (byte-identical CSV), agreement with gcs simulate to float32 precision,
and clean shutdown: on success, on Ctrl-C and when a process of the stack dies. Bad scenarios
and options, refused before anything starts: tests/integration/test_sitl.py.
"""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from groundstation.analysis.telemetry import COLUMNS, read_csv
from tests.harness.stack import (
    assert_ports_free,
    counters,
    env,
    free_ports,
    kill,
    last_line,
    port_args,
    run_gcs,
    stack_pids,
)

# sha256 of telemetry.csv of `gcs sitl paper --duration 6` (and `square`), recorded at commit
# 48ea56a before the lockstep hot path was rewritten; any change to a result changes them.
PAPER_6S_SHA256 = "b56aff8a5e790bdefd17db3887096602c1eef23b5ffdc3f42157167056cea327"
SQUARE_6S_SHA256 = "e7a5c975b827c184703b49a96fd537dd3fbf85cadd924cac6028ca635a79be5e"


def test_sitl_lockstep_deterministic_and_matches_simulate(tmp_path):
    ports = free_ports(3)
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        r = run_gcs("sitl", "paper", "--out", str(out), "--duration", "6", *port_args(ports),
                    timeout=120)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "real-time factor" in r.stdout
        for f in ("telemetry.csv", "fig3.png", "fig4.png", "fig5.png", "fig6.png",
                  "summary.json", "flight.tlog"):
            assert (out / f).stat().st_size > 0, f
        runs.append(out)
        assert "on CPU" in (out / "fcu.log").read_text()  # the lockstep pair is pinned
        assert stack_pids(ports) == []
        assert_ports_free(ports)
    a = (runs[0] / "telemetry.csv").read_bytes()
    assert a == (runs[1] / "telemetry.csv").read_bytes(), "lockstep runs differ"
    # ... and identical to the run before any performance work (issue 6): speed changes nothing
    assert hashlib.sha256(a).hexdigest() == PAPER_6S_SHA256, "lockstep results changed"

    sim = tmp_path / "sim"
    r = run_gcs("simulate", "paper", "--out", str(sim), "--duration", "6")
    assert r.returncode == 0, r.stderr
    s_cols = read_csv(sim / "telemetry.csv")
    l_cols = read_csv(runs[0] / "telemetry.csv")
    assert l_cols["t"] == s_cols["t"]  # same frames, same clock
    for c in COLUMNS:
        d = np.max(np.abs(np.array(l_cols[c]) - np.array(s_cols[c])))
        # float32 wire fields (positions to ~1e-7 relative) and float32 parameters
        assert d < 2e-5, f"{c}: sitl and simulate differ by {d}"

    # the tlog is readable by pymavlink (what mavlogdump uses)
    from pymavlink import mavutil

    mlog = mavutil.mavlink_connection(str(runs[0] / "flight.tlog"))
    types = set()
    while True:
        m = mlog.recv_match()
        if m is None:
            break
        types.add(m.get_type())
    assert {"HEARTBEAT", "PARAM_VALUE", "COMMAND_ACK", "LOCAL_POSITION_NED"} <= types

    # gcs plot redraws the figures from the tlog's streamed rows and from the CSV
    for log, where in ((runs[0] / "flight.tlog", tmp_path / "p_tlog"),
                       (runs[0] / "telemetry.csv", tmp_path / "p_csv")):
        r = run_gcs("plot", str(log), "--out", str(where), "--mass", "2")
        assert r.returncode == 0, r.stderr
        assert all((where / f"fig{i}.png").stat().st_size > 0 for i in (3, 4, 5, 6))
    r = run_gcs("plot", str(tmp_path / "missing.csv"))
    assert r.returncode == 2 and "no such file" in r.stderr


def test_sitl_mission_results_unchanged(tmp_path):
    """A waypoint mission (spline path, mission server) flown in lockstep: the same bytes as
    before the performance work."""
    ports = free_ports(3)
    out = tmp_path / "sq"
    r = run_gcs("sitl", "square", "--out", str(out), "--duration", "6", *port_args(ports),
                timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    data = (out / "telemetry.csv").read_bytes()
    assert hashlib.sha256(data).hexdigest() == SQUARE_6S_SHA256, "lockstep results changed"


def _start_sitl(tmp_path, ports, duration="60"):
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "groundstation.cli", "sitl", "paper", "--out",
                          str(out), "--duration", duration, *port_args(ports)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env())
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        log = out / "fcu.log"
        if log.exists() and "maneuver started" in log.read_text():
            return p, out
        if p.poll() is not None:
            pytest.fail(f"gcs sitl ended early: {p.communicate()}")
        time.sleep(0.1)
    kill(p)
    pytest.fail("the maneuver never started")


@pytest.mark.parametrize("victim", ["sim_bridge.bridge", "fcu.app"])
def test_sitl_reports_a_dead_process_and_cleans_up(tmp_path, victim):
    ports = free_ports(3)
    p, _ = _start_sitl(tmp_path, ports)
    try:
        pids = [pid for pid in stack_pids(ports)
                if victim in open(f"/proc/{pid}/cmdline").read().replace("\0", " ")]
        assert pids
        os.kill(pids[0], signal.SIGKILL)
        out, err = p.communicate(timeout=30)
    finally:
        kill(p)
    assert p.returncode == 1, err
    name = "sim-bridge" if victim.startswith("sim") else "fcu"
    assert f"{name} exited" in err
    time.sleep(0.2)
    assert stack_pids(ports) == []
    assert_ports_free(ports)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_sitl_ctrl_c_stops_everything(tmp_path, sig):
    """Ctrl-C, and kill's SIGTERM and a closed terminal's SIGHUP as well (before, those two
    ended gcs at once and left its fcu and sim-bridge running)."""
    ports = free_ports(3)
    p, _ = _start_sitl(tmp_path, ports)
    try:
        p.send_signal(sig)
        out, err = p.communicate(timeout=30)
    finally:
        kill(p)
    assert p.returncode == 130, err
    assert "interrupted" in err
    time.sleep(0.2)
    assert stack_pids(ports) == []
    assert_ports_free(ports)


def test_two_vehicles_at_once_do_not_cross_talk(tmp_path):
    ports = free_ports(3)
    base = min(ports)
    if base > 65000:
        base = 40000
    args = ["--plant-port", str(base), "--gcs-local-port", str(base + 20), "--api-local-port",
            str(base + 10), "--gcs-port", str(base + 30), "--api-port", str(base + 40)]
    out = tmp_path / "two"
    r = run_gcs("sitl", "paper", "--out", str(out), "--duration", "3", "--vehicles", "2",
                *args, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    single = tmp_path / "one"
    r1 = run_gcs("sitl", "paper", "--out", str(single), "--duration", "3", *args, timeout=120)
    assert r1.returncode == 0, r1.stderr
    ref = (single / "telemetry.csv").read_bytes()
    from pymavlink import mavutil

    for sysid in (1, 2):
        v = out / f"vehicle{sysid}"
        assert (v / "telemetry.csv").read_bytes() == ref, f"vehicle {sysid} differs"
        log = (v / "fcu.log").read_text()
        assert f"sysid {sysid}," in log and ", resets 0," in log, log
        mlog = mavutil.mavlink_connection(str(v / "flight.tlog"))
        seen = set()
        while (m := mlog.recv_match(type="HEARTBEAT")) is not None:
            if m.get_srcSystem() != 255:  # our own heartbeats are in the tlog too
                seen.add(m.get_srcSystem())
        assert seen == {sysid}


def test_sitl_passes_link_faults_and_failsafes_and_lockstep_rows_stay_identical(tmp_path):
    """gcs sitl hands the bridge's fault options and the firmware's failsafe options to the
    processes: the bridge injects and counts the faults, the firmware reports the ground-station
    loss (--gcs-timeout 0.2 s simulated is far below the 1 Hz wall heartbeat of the ground
    station at lockstep speed), and the lockstep telemetry is byte-identical to the loss-free
    flight (the pinned hash)."""
    ports = free_ports(3)
    out = tmp_path / "faulty"
    r = run_gcs("sitl", "paper", "--out", str(out), "--duration", "6", *port_args(ports),
                "--loss", "0.1", "--dup", "0.05", "--reorder", "0.05", "--delay", "0.1",
                "--fault-seed", "3", "--resend-timeout", "0.003", "--plant-timeout", "2",
                "--gcs-timeout", "0.2", "--gcs-loss-action", "continue", timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    data = (out / "telemetry.csv").read_bytes()
    assert hashlib.sha256(data).hexdigest() == PAPER_6S_SHA256, "faults changed the rows"
    bridge_line = last_line(out / "sim-bridge.log")
    n = counters(bridge_line)
    assert n["lost_tx"] > 100 and n["lost_rx"] > 100 and n["dup_tx"] > 20, bridge_line
    assert n["reordered_tx"] > 20 and n["delayed"] > 3000 and n["resends"] > 200, bridge_line
    assert f"sitl: {bridge_line}" in r.stdout  # gcs sitl reports what was injected
    fcu_log = (out / "fcu.log").read_text()
    assert "resets 0, missed 0," in fcu_log and "ground station link lost: continuing" in fcu_log
    assert stack_pids(ports) == []
