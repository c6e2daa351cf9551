"""The plant link's two codecs agree: the lean hot-path codec (fcu.mavlink.plant_messages
encode_*/decode_*,
fcu.mavlink.link pack_payload/lean_payload) gives the very bytes pymavlink packs and the very
values pymavlink's decode gives, over random states and commands; anything it does not
recognise is left to the full parser."""

from __future__ import annotations

import math
import struct

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from fcu.contracts import ActuatorOutputs, Wrench
from fcu.mavlink import plant_messages as wire
from fcu.mavlink.link import UdpLink
from fcu.mavlink.signing import setup

finite = st.floats(-1e6, 1e6, allow_nan=False)
anyfloat = st.floats(allow_nan=True, allow_infinity=True, width=32)
angle = st.floats(-3.2, 3.2, allow_nan=False)
state = st.tuples(*[finite] * 6, angle, st.floats(-1.5, 1.5), angle, *[finite] * 3)
usec = st.integers(0, 2**64 - 1)


def outputs(t: int, u: float, tau: tuple[float, float, float], armed: bool, auto: bool,
            lockstep: bool) -> ActuatorOutputs:
    return ActuatorOutputs(t, Wrench(u, tau), armed, auto, lockstep)


def pair() -> tuple[UdpLink, UdpLink]:
    return UdpLink(sysid=1, compid=51), UdpLink(sysid=1, compid=51)


def close(*links: UdpLink) -> None:
    for link in links:
        link.close()


def same(a: object, b: object) -> bool:
    """Equal, NaN equal to NaN (float32 NaNs from the wire), component-wise for tuples."""
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


@settings(max_examples=300, deadline=None)
@given(t=usec, s=state, reset=st.integers(0, 1000), seq=st.integers(0, 255))
def test_odometry_bytes_and_values_equal_pymavlink(t, s, reset, seq):
    lean, ref = pair()
    try:
        lean.mav.seq = ref.mav.seq = seq
        data = wire.encode_odometry(lean, t, s, reset)
        assert data == ref.pack(wire.odometry_from_state(t, s, reset))
        assert lean.mav.seq == ref.mav.seq == (seq + 1) % 256
        got = wire.decode_odometry(ref, data)
        (msg,) = ref.decode_datagram(data)
        assert got is not None and got[0] == msg.time_usec == t
        assert got[1] == msg.reset_counter == reset & 0xFF
        assert got[2] == wire.measurement_from_odometry(msg)
    finally:
        close(lean, ref)


@settings(max_examples=300, deadline=None)
@given(f=st.lists(anyfloat, min_size=13, max_size=13), q=st.lists(anyfloat, min_size=4,
       max_size=4), frame=st.sampled_from([1, 8, 12, 20]), child=st.sampled_from([1, 8, 12]),
       reset=st.integers(0, 255), quality=st.integers(-1, 100))
def test_any_odometry_pymavlink_packs_decodes_alike(f, q, frame, child, reset, quality):
    """Whatever another simulator sends (other frames, NaN, a zero quaternion, any reset
    counter and quality), the lean decoder reads what pymavlink reads, or declines."""
    lean, ref = pair()
    try:
        msg = mavlink.MAVLink_odometry_message(
            42, frame, child, f[0], f[1], f[2], q, f[3], f[4], f[5], f[6], f[7], f[8],
            [f[9]] * 21, [f[10]] * 21, reset, 0, quality)
        data = ref.pack(msg)
        got = wire.decode_odometry(lean, data)
        (back,) = lean.decode_datagram(data)
        assert got is not None and got[0] == 42 and got[1] == back.reset_counter == reset
        assert got[2] == wire.measurement_from_odometry(back)  # (None when unusable)
    finally:
        close(lean, ref)


@settings(max_examples=300, deadline=None)
@given(t=usec, u=finite, tau=st.tuples(finite, finite, finite), armed=st.booleans(),
       auto=st.booleans(), lockstep=st.booleans())
def test_actuator_bytes_and_values_equal_pymavlink(t, u, tau, armed, auto, lockstep):
    lean, ref = pair()
    try:
        out = outputs(t, u, tau, armed, auto, lockstep)
        data = wire.encode_actuators(lean, out)
        assert data == ref.pack(wire.actuator_message(out))
        got = wire.decode_actuators(ref, data)
        (msg,) = ref.decode_datagram(data)
        assert got == (msg.time_usec, msg.flags, wire.actuator_from_message(msg))
    finally:
        close(lean, ref)


@settings(max_examples=200, deadline=None)
@given(c=st.lists(anyfloat, min_size=4, max_size=4), mode=st.integers(0, 255))
def test_unusable_commands_decode_alike(c, mode):
    """Non-finite controls (and NaN thrust) give None on both paths; the rest agree."""
    lean, ref = pair()
    try:
        msg = mavlink.MAVLink_hil_actuator_controls_message(7, c + [0.0] * 12, mode, 1)
        data = ref.pack(msg)
        got = wire.decode_actuators(lean, data)
        (back,) = lean.decode_datagram(data)
        assert got is not None
        assert same(got[2], wire.actuator_from_message(back))
    finally:
        close(lean, ref)


def test_lean_decoder_leaves_everything_else_to_the_full_parser():
    link, ref = pair()
    try:
        odo = wire.encode_odometry(ref, 5, (0.0,) * 12)
        act = wire.encode_actuators(ref, outputs(5, 1.0, (0.0, 0.0, 0.0), True, True, True))
        hb = ref.pack(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
        bad_crc = odo[:-1] + bytes([odo[-1] ^ 0xFF])
        for data in (act, hb, bad_crc, odo[:-3], odo + odo, b"", b"\xfd" * 40, odo[:1] + b"\x00"):
            assert wire.decode_odometry(link, data) is None, data[:12]
        for data in (odo, hb, act[:-1], act + hb):
            assert wire.decode_actuators(link, data) is None, data[:12]
        # a payload longer than the message's (a newer dialect's extensions) is not lean
        long = bytearray(act[:10]) + act[10:-2] + bytes(5)
        long[1] = len(long) - 10
        body = bytes(long)
        from fcu.mavlink.link import frame_crc

        long_frame = body + struct.pack("<H", frame_crc(body[1:], wire._ACT_CRC))
        assert wire.decode_actuators(link, long_frame) is None
    finally:
        close(link, ref)


def test_trailing_zero_truncation_round_trips():
    """MAVLink 2 drops trailing zero payload bytes: a disarmed, zero command is a short frame
    (mode 0 and zero controls at the end) and decodes to the same zeros."""
    link, ref = pair()
    try:
        zero = (0.0, -0.0, -0.0)  # FLU; +0.0 in FRD (a -0.0 has its sign bit set)
        out = outputs(0, 0.0, zero, False, False, False)
        data = wire.encode_actuators(link, out)
        assert len(data) == 12 + 1  # one payload byte kept, as pymavlink does
        assert data == ref.pack(wire.actuator_message(out))
        assert wire.decode_actuators(link, data) == (0, 0, out)
    finally:
        close(link, ref)


def test_signing_links_take_the_full_path():
    """On a signing link the lean encoder signs through pymavlink and the lean decoder declines
    (signature checks live in the full parser)."""
    key = bytes(range(32))
    a, b = pair()
    try:
        setup(a.mav, a._rx, key, 0)
        a.signing = True
        data = wire.encode_actuators(a, outputs(9, 2.0, (0.0, 0.0, 0.0), True, True, True))
        assert data[2] & 0x01  # MAVLINK_IFLAG_SIGNED: 13 signature bytes follow the CRC
        assert wire.decode_actuators(b, data) is None
        (msg,) = b.decode_datagram(data)
        assert msg.time_usec == 9 and msg.controls[0] == 2.0
    finally:
        close(a, b)


@settings(max_examples=200, deadline=None)
@given(t=usec, motors=st.lists(st.floats(0.0, 1.0, width=32), min_size=1, max_size=16),
       armed=st.booleans(), auto=st.booleans(), lockstep=st.booleans())
def test_motor_commands_bytes_and_values_equal_pymavlink(t, motors, armed, auto, lockstep):
    """Motor commands travel as PX4 sends them: controls[0..n-1], the rest 0, and
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in mode; a wrench never sets that bit."""
    lean, ref = pair()
    try:
        out = ActuatorOutputs(t, Wrench(0.0, (0.0, 0.0, 0.0)), armed, auto, lockstep,
                              tuple(motors))
        data = wire.encode_actuators(lean, out)
        msg = wire.actuator_message(out)
        assert data == ref.pack(msg)
        assert msg.mode & wire.MOTORS and list(msg.controls[len(motors):]) == [0.0] * (
            16 - len(motors))
        time_usec, flags, got = wire.decode_actuators(ref, data)
        assert got == wire.actuator_from_message(ref.decode_datagram(data)[0])
        assert got.motors[:len(motors)] == tuple(motors) and (got.armed, got.auto) == (
            armed, auto)
        assert got.wrench == Wrench(0.0, (0.0, 0.0, 0.0))
        wrench = wire.actuator_message(outputs(t, 5.0, (0.1, 0.2, 0.3), armed, auto, lockstep))
        assert not wrench.mode & wire.MOTORS
        bad = list(msg.controls)
        bad[-1] = float("nan")
        nan = mavlink.MAVLink_hil_actuator_controls_message(t, bad, msg.mode, msg.flags)
        assert wire.actuator_from_message(nan) is None  # a non-finite command: unusable
    finally:
        close(lean, ref)
