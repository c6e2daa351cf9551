"""The firmware under a flood (issue 5): a real-time fcu (with a real-time sim-bridge) flying
the paper while another process floods its gcs, api and plant ports with garbage and valid but
unsolicited MAVLink (tests/harness/flood.py). The loop must keep its control rate (steps
counted in the onboard log against the maneuver clock, which is wall time in real time), the
firmware must not crash, and the drops must show in telemetry (SYS_STATUS errors_comm /
drop_rate_comm) and in the exit line. The figures are printed (pytest -s) and recorded in
docs/faults.md."""

from __future__ import annotations

import os
import re
import subprocess
import time

from tests.harness.stack import DFA, PY, ROOT, env, flying_stack, last_line, onboard_rows, stop

RATE_HZ = 500.0
# datagrams/s over the three ports; past each tick's deadline a flood is shed (docs/faults.md)
FLOOD_RATE = float(os.environ.get("FCU_FLOOD_RATE", "20000"))
FLOOD_S = 3.0


def _window(c, seconds: float) -> tuple[float, float, list, list[float]]:
    """Pump the client for ``seconds``; (first t, last t, SYS_STATUS messages, NAMED_VALUE_FLOAT
    "dropped" values) seen."""
    ts, status, dropped = [], [], []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for m in c.recv(0.02):
            if m.get_type() == "DEBUG_FLOAT_ARRAY":
                ts.append(float(m.data[0]))
            elif m.get_type() == "SYS_STATUS":
                status.append(m)
            elif m.get_type() == "NAMED_VALUE_FLOAT" and m.name.rstrip("\0") == "dropped":
                dropped.append(m.value)
    return ts[0], ts[-1], status, dropped


def test_realtime_loop_keeps_its_rate_under_a_flood(tmp_path):
    with flying_stack(tmp_path, ("paper", "--realtime"), ("--mode", "realtime")) as fw, \
            fw.client() as c:
        plant_side = fw.plant_side_port()
        assert c.set_message_interval(DFA, 20000) == 0
        assert c.arm() == 0 and c.start() == 0
        q0, q1, _, d_quiet = _window(c, 1.5)  # quiet: the baseline on this machine
        flood = subprocess.Popen([PY, "-m", "tests.harness.flood", f"{FLOOD_RATE:g}",
                                  f"{FLOOD_S:g}", str(fw.port), str(fw.api_port),
                                  str(plant_side)],
                                 stdout=subprocess.PIPE, text=True, cwd=ROOT, env=env())
        try:
            f0, f1, status, d_flood = _window(c, FLOOD_S)
            out, _ = flood.communicate(timeout=30)
        finally:
            stop(flood)
        sent = int(re.search(r"sent (\d+)", out)[1])
        _, _, after, d_after = _window(c, 1.2)  # a SYS_STATUS after the flood
        assert fw.proc.poll() is None, fw.stderr.read_text()[-2000:]
        assert c.disarm() == 0
        stop(fw.proc)
    rows = [r[0] for r in onboard_rows(fw)]

    def ratio(a: float, b: float) -> float:
        return sum(1 for t in rows if a < t <= b) / ((b - a) * RATE_HZ)

    quiet, flooded = ratio(q0, q1), ratio(f0 + 0.1, f1)
    line = last_line(fw.stderr)
    dropped = int(re.search(r"dropped (\d+)", line)[1])
    errs = max(m.errors_comm for m in status + after)
    print(f"\nflood {sent} datagrams in {FLOOD_S:g} s ({sent / FLOOD_S:.0f}/s) on 3 ports: "
          f"control steps {flooded:.1%} of nominal {RATE_HZ:g} Hz (quiet baseline "
          f"{quiet:.1%}); dropped {dropped} (exit line), SYS_STATUS errors_comm {errs}, "
          f"drop_rate_comm {max(m.drop_rate_comm for m in status + after)}, NAMED_VALUE_FLOAT "
          f"dropped {d_after[-1]:.0f}\n{line}")
    assert sent > 0.8 * FLOOD_RATE * FLOOD_S
    assert flooded >= 0.8, f"{flooded:.1%} of the nominal control rate under the flood"
    assert "non-finite 0" in line and "failsafes 0" in line, line
    # the drops are counted and reported: in the exit line, SYS_STATUS and NAMED_VALUE_FLOAT
    assert dropped > sent / 4 and errs == min(65535, dropped)
    assert d_quiet[-1] == 0.0 and d_flood[-1] > d_flood[0] and d_after[-1] == dropped
