"""The flyability check of a parameter-defined path applied by the start command of the real
firmware, flying with the plant bridge: COMMAND_ACK DENIED with the reason, and the flying path
kept (a locked parameter) while the maneuver runs. The check itself, against closed forms, and
the scenario loader's use of it: tests/unit/test_flyability.py."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as M

from tests.harness.stack import flying_stack


def test_fcu_start_denied_with_the_reason_and_the_flying_path_is_kept(tmp_path):
    with flying_stack(tmp_path) as fw, fw.client() as c:
        assert c.param_set("SPD_AMP", 3.0)[0]  # accepted while disarmed: checked at start
        assert c.arm() == 0
        assert c.start() == M.MAV_RESULT_DENIED
        assert any(t.startswith("start refused: the path needs a tilt") for t in c.statustexts)
        assert c.param_set("SPD_AMP", 0.2)[0]
        assert c.start() == 0
        ok, echoed, reason = c.param_set("SPD_AMP", 3.0)  # locked while the maneuver runs
        assert not ok and echoed == pytest.approx(0.2) and "while the maneuver runs" in reason
        end = time.monotonic() + 3.0
        vs = []
        while time.monotonic() < end and len(vs) < 5:
            vs += [m.value for m in c.recv(0.05) if m.get_type() == "NAMED_VALUE_FLOAT"
                   and m.name.rstrip("\0") == "v_s"]
        assert len(vs) == 5 and all(0.0 <= v < 0.5 for v in vs) and vs[-1] > 0.0  # 0.2 m/s
        assert c.disarm() == 0
