"""Whatever arrives over the wire, the firmware keeps running: random bytes, truncated frames,
bad CRCs, MAVLink 1 frames, unknown message ids, and well-formed messages with hostile field
values (NaN, inf, out-of-range ids and counts), on every UDP port of a live fcu, while it flies.
Bounded in count and time; the firmware must still answer and the flight still advance."""

from __future__ import annotations

import math
import random
import socket
import time

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as M

from tests.harness.garbage import garbage
from tests.harness.stack import flying_stack

HOSTILE = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                    st.sampled_from([0.0, 1.0, -1.0, 2.0**31, -(2.0**31), 65535.0, 1e38]))
CMDS = st.sampled_from([400, 300, 193, 246, 511, 512, 520, 176, 12345])


def hostile_messages(draw) -> list[M.MAVLink_message]:
    f = [draw(HOSTILE) for _ in range(7)]
    name = draw(st.sampled_from([b"MAN_C1", b"SPD_MODE", b"NOPE", b"", b"X" * 16,
                                 b"PTH_X1_F", b"LIM_KHAT_MIN"]))
    n = draw(st.integers(0, 65535))
    return [
        M.MAVLink_command_long_message(1, 1, draw(CMDS), 0, *f),
        M.MAVLink_param_set_message(1, 1, name, f[0], draw(st.sampled_from([6, 9, 0, 255]))),
        M.MAVLink_param_request_read_message(1, 1, name, draw(st.integers(-32768, 32767))),
        M.MAVLink_mission_count_message(1, 1, n, 0),
        M.MAVLink_mission_request_int_message(1, 1, n, 0),
        M.MAVLink_mission_item_int_message(1, 1, draw(st.integers(0, 3)), draw(
            st.sampled_from([0, 1, 3, 4, 12, 255])), draw(st.sampled_from([16, 178, 21, 999])),
            0, 1, f[1], f[2], f[3], f[4], draw(st.integers(-2**31, 2**31 - 1)),
            draw(st.integers(-2**31, 2**31 - 1)), f[5], 0),
        M.MAVLink_odometry_message(draw(st.integers(0, 2**63)), 1, 1, f[0], f[1], f[2],
                                   [f[3], f[4], f[5], f[6]], *f[:6], [f[0]] * 21, [f[1]] * 21,
                                   0, 0, 0),
    ]


def test_firmware_survives_hostile_input_on_every_port(tmp_path):
    with flying_stack(tmp_path) as fw, fw.client() as c:
        assert c.arm() == 0 and c.start() == 0
        mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        plant_side = fw.plant_side_port()
        ports = [fw.port, fw.api_port, plant_side]  # the plant link takes it from a stranger
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rng = random.Random(1)
        sent = 0

        @settings(max_examples=150, deadline=None, derandomize=True,
                  suppress_health_check=list(HealthCheck))
        @given(st.data())
        def blast(data):
            nonlocal sent
            for msg in hostile_messages(data.draw):
                try:
                    buf = msg.pack(mav)
                except Exception:  # noqa: BLE001 - some hostile values cannot even be packed
                    continue
                for port in ports:
                    sock.sendto(buf, ("127.0.0.1", port))
                    for g in garbage(rng, buf):
                        sock.sendto(g, ("127.0.0.1", port))
                        sent += 1

        t0 = time.monotonic()
        blast()
        assert time.monotonic() - t0 < 60
        assert fw.proc.poll() is None, fw.stderr.read_text()[-2000:]
        # still answering, still able to fly (the hostile commands include valid ones: a
        # disarm, a reboot, parameter sets), and counting what it dropped
        assert math.isfinite(c.param_get("MAN_C1"))
        c.disarm()
        assert c.arm() == 0 and c.start() == 0, c.statustexts[-3:]
        rows = []
        end = time.monotonic() + 5
        c.set_message_interval(M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY, 20000)
        while time.monotonic() < end and len(rows) < 20:
            rows += [m.data[0] for m in c.recv(0.05) if m.get_type() == "DEBUG_FLOAT_ARRAY"]
        assert len(rows) >= 20 and rows[-1] > rows[0]
        # the hostile SET_MESSAGE_INTERVALs may have switched SYS_STATUS off: back to default
        assert c.set_message_interval(M.MAVLINK_MSG_ID_SYS_STATUS, 0) == 0
        status = None
        end = time.monotonic() + 10
        while status is None and time.monotonic() < end:
            status = next((m for m in c.recv(0.1) if m.get_type() == "SYS_STATUS"), None)
        assert status is not None and status.errors_comm > 0
    assert sent > 1000
