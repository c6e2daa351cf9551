"""Real-time mode: the firmware's fixed-rate loop on the wall clock against a free-running plant,
with overruns and period jitter reported in telemetry and at exit."""

from __future__ import annotations

import re
import time

from tests.stack import flying_stack, stop


def test_realtime_flight_reports_jitter(tmp_path):
    with flying_stack(tmp_path, ("paper", "--realtime"), ("--mode", "realtime")) as fw:
        with fw.client() as c:
            assert c.arm() == 0 and c.start() == 0
            values: dict[str, list[float]] = {}
            t_rows = []
            assert c.set_message_interval(350, 10000) == 0
            end = time.monotonic() + 2.5
            while time.monotonic() < end:
                for m in c.recv(0.05):
                    if m.get_type() == "NAMED_VALUE_FLOAT":
                        values.setdefault(m.name.rstrip("\0"), []).append(m.value)
                    elif m.get_type() == "DEBUG_FLOAT_ARRAY":
                        t_rows.append((time.monotonic(), m.data[0]))
            assert c.disarm() == 0
        assert {"m_hat", "rho", "w_s", "v_s", "jitter_us", "overruns"} <= set(values)
        assert all(v >= 0 for v in values["jitter_us"])
        # maneuver time follows the wall clock (real time, not lockstep speed)
        (w0, t0), (w1, t1) = t_rows[0], t_rows[-1]
        assert 0.8 < (t1 - t0) / (w1 - w0) < 1.2
        stop(fw.proc)
        line = fw.stderr.read_text().strip().splitlines()[-1]
        assert line.startswith("fcu: realtime exit:")
        m = re.search(r"overruns (\d+), period error p50 (\d+) us, p99 (\d+) us, max (\d+) us",
                      line)
        assert m, line
        assert int(m.group(2)) <= int(m.group(3)) <= int(m.group(4))
