"""The plant bridge's Bridge class in process, on a real UDP socket, played by a fake firmware
(tests.harness.bridge.FakeFirmware); the bridge as a process is in
tests/integration/test_bridge.py."""

from __future__ import annotations

import pytest

from fcu.mavlink.link import UdpLink
from sim_bridge.bridge import Bridge
from sim_bridge.plant import PlantParams, make_state
from tests.harness.bridge import HOVER, INITIAL, Z0, FakeFirmware, G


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


def test_bridge_flies_motor_commands_on_a_rotors_vehicle_and_counts_the_wrong_kind() -> None:
    """A rotor vehicle takes HIL_ACTUATOR_CONTROLS with motor commands (MOTORS in mode); armed
    frames that carry a wrench instead are counted and said once (the rotors get no command)."""
    from fcu.contracts import ZERO_WRENCH, ActuatorOutputs
    from fcu.mavlink import plant_messages as wire
    from sim_bridge.model import VehicleSpec

    link = UdpLink(bind=("127.0.0.1", 0))
    spec = VehicleSpec(model="rotors")
    lines = []

    class Log:
        def write(self, s: str) -> None:
            lines.append(s)

        def flush(self) -> None:
            pass

    bridge = Bridge(PlantParams.default(), make_state(r=(0.0, 0.0, Z0)), 500.0, "lockstep",
                    link, resend_timeout=0.01, log=Log(), vehicle=spec)
    fw = FakeFirmware(link.address[1])
    try:
        fw.heartbeat()
        assert bridge.wait_for_firmware(1.0)
        c = spec.rotors.hover_speed(2.0, G) / spec.rotors.w_max
        for k in range(3):
            fw.link.send(wire.actuator_message(ActuatorOutputs(
                k * 2000, ZERO_WRENCH, True, True, True, (c, c, c, 1.0))))
            assert bridge.step_lockstep(max_wait=1.0)
        assert bridge.stats.wrong_outputs == 0
        assert bridge.model.rotor_speeds[3] > bridge.model.rotor_speeds[0]  # rotor 3 spins up
        assert bridge.state.r > 0.0  # rotor 3 (rear right, clockwise) yaws it left
        fw.answer(3 * 2000, u=HOVER)  # a wrench, armed: wrong for rotors
        assert bridge.step_lockstep(max_wait=1.0)
        fw.answer(4 * 2000, u=HOVER)
        assert bridge.step_lockstep(max_wait=1.0)
        assert bridge.stats.wrong_outputs == 2
        assert sum("the firmware sends thrust and torque" in s for s in lines) == 1
        assert "wrong_outputs=2" in bridge.summary()
    finally:
        fw.close()
        link.close()
