"""Real-time mode: the firmware's fixed-rate loop on the wall clock against a free-running plant,
with overruns and period jitter reported in telemetry and at exit."""

from __future__ import annotations

import math
import re
import time

from tests.harness.stack import flying_stack, last_line, stop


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
        # jitter_us: the largest |period error| [us] of each report's window; overruns: the
        # count so far. Finite; a loop on a real clock is never exactly on time for a whole
        # window; a count never goes back
        jitter, overruns = values["jitter_us"], values["overruns"]
        assert all(math.isfinite(v) for v in jitter + overruns)
        assert max(jitter) > 0.0, jitter
        assert overruns == sorted(overruns), overruns
        # maneuver time follows the wall clock (real time, not lockstep speed)
        (w0, t0), (w1, t1) = t_rows[0], t_rows[-1]
        assert 0.8 < (t1 - t0) / (w1 - w0) < 1.2
        stop(fw.proc)
        line = last_line(fw.stderr)
        assert line.startswith("fcu: realtime exit:")
        m = re.search(r"overruns (\d+), period error p50 (\d+) us, p99 (\d+) us, max (\d+) us",
                      line)
        assert m, line
        n_over, p50, _p99, p_max = (int(g) for g in m.groups())
        # the exit line counts every tick since the start: its max (printed to the microsecond)
        # bounds the largest error of every window streamed, its overruns the last count
        assert max(jitter) <= p_max + 1, (max(jitter), line)
        assert overruns[-1] <= n_over, (overruns[-1], line)
        # the median tick comes within one period (2000 us at 500 Hz) of the one before: only
        # a loop that does not keep its rate is further off
        assert p50 < 1e6 / 500, line
