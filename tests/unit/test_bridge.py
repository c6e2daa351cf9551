"""The plant bridge's Bridge class in process, on a real UDP socket, played by a fake firmware
(tests.harness.bridge.FakeFirmware); the bridge as a process is in
tests/integration/test_bridge.py."""

from __future__ import annotations

import pytest

from fcu.mavlink.link import UdpLink
from sim_bridge.bridge import Bridge
from sim_bridge.plant import PlantParams, make_state
from tests.harness.bridge import INITIAL, Z0, FakeFirmware, G


# -- in process ------------------------------------------------------------------------------
def test_bridge_class_step_by_step() -> None:
    link = UdpLink(bind=("127.0.0.1", 0))
    bridge = Bridge(PlantParams.default(), make_state(r=(0.0, 0.0, Z0)), 500.0, "lockstep", link,
                    resend_timeout=0.01, quiet=True)
    fw = FakeFirmware(link.address[1])
    try:
        assert bridge.dt_us == 2000 and bridge.dt == 0.002 and bridge.time_usec == 0
        assert not bridge.wait_for_firmware(0.02)
        fw.heartbeat()
        assert bridge.wait_for_firmware(1.0)
        m = fw.odometry(1.0)
        assert m is not None and m.time_usec == 0
        assert not bridge.step_lockstep(max_wait=0.05)  # unanswered: resent, still frame 0
        assert bridge.k == 0 and bridge.stats.resends >= 1
        fw.answer(0, u=0.0)
        assert bridge.step_lockstep(max_wait=1.0)
        assert bridge.k == 1 and bridge.time_usec == 2000
        assert bridge.state[2] == pytest.approx(Z0 - 0.5 * G * 0.002**2, abs=1e-15)
        assert bridge.state[5] == pytest.approx(-G * 0.002, abs=1e-15)
    finally:
        fw.close()
        link.close()
    with pytest.raises(ValueError):
        Bridge(PlantParams.default(), INITIAL, 0.0, "lockstep", link)
    with pytest.raises(ValueError):
        Bridge(PlantParams.default(), INITIAL, 500.0, "warp", link)
