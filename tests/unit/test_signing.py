"""MAVLink 2 message signing on the ground-station links (fcu/mavlink/signing.py,
fcu/mavlink/link.py), in process.

The key file (format, errors that never echo it, permissions) and the link's policy (signed,
unsigned, wrongly signed, replayed, several frames per datagram, state across datagrams). The
real firmware started with ``--signing-key``: tests/integration/test_signing.py; ``gcs sitl
--signing-key``: tests/e2e/test_signing.py.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as M

from fcu.mavlink.link import UdpLink
from fcu.mavlink.signing import (
    PROTECTED,
    key_file_warning,
    load_key,
    message_ids,
    now_timestamp,
    write_key,
)
from tests.harness.signing import BAD_KEYS, param_set


# -- the key file ----------------------------------------------------------------------------
def test_key_file_round_trip_and_permissions(tmp_path):
    path = tmp_path / "key"
    key = write_key(path)
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert key_file_warning(path) is None
    assert load_key(path) == key and len(key) == 32
    with pytest.raises(FileExistsError):
        write_key(path)
    # whitespace and a newline around the 64 characters are fine, upper case too
    loose = tmp_path / "loose"
    loose.write_text("\n  " + bytes(key).hex().upper() + " \r\n\n")
    os.chmod(loose, 0o644)
    assert load_key(loose) == key
    warning = key_file_warning(loose)
    assert warning is not None and str(loose) in warning and "0644" in warning
    # the secret never renders
    for text in (repr(key), str(key), f"{key}", f"{key!r}", f"{[key]}"):
        assert bytes(key).hex() not in text and "signing key" in text
    with pytest.raises(TypeError):
        key.hex()


@pytest.mark.parametrize("name", [*BAD_KEYS, "missing", "directory"])
def test_bad_key_files_name_the_file_never_the_content(tmp_path, name):
    path = tmp_path / f"key-{name}"
    if name == "directory":
        path.mkdir()
    elif name != "missing":
        path.write_text(BAD_KEYS[name])
    with pytest.raises(ValueError) as e:
        load_key(path)
    msg = str(e.value)
    assert str(path) in msg
    content = BAD_KEYS.get(name, "").strip()
    if content:
        assert content[:8] not in msg and content[-8:] not in msg


# -- the link policy, in process ---------------------------------------------------------------
@pytest.fixture
def links() -> Iterator[tuple[UdpLink, UdpLink, UdpLink, UdpLink]]:
    key, other = os.urandom(32), os.urandom(32)
    made = [UdpLink(sysid=1, signing_key=key),  # the vehicle
            UdpLink(sysid=255, compid=190, signing_key=key),  # a keyed ground station
            UdpLink(sysid=255, compid=190, signing_key=other),  # the wrong key
            UdpLink(sysid=255, compid=190)]  # no key
    yield tuple(made)
    for link in made:
        link.close()


def test_protected_set_is_in_the_dialect_and_spares_read_only_requests():
    ids = message_ids(PROTECTED)
    assert len(ids) == len(PROTECTED)
    for name in ("PARAM_SET", "COMMAND_LONG", "COMMAND_INT", "MISSION_COUNT", "MISSION_ITEM",
                 "MISSION_ITEM_INT", "MISSION_CLEAR_ALL", "MISSION_WRITE_PARTIAL_LIST",
                 "MISSION_SET_CURRENT", "SETUP_SIGNING", "SET_MODE"):
        assert name in PROTECTED
    for name in ("HEARTBEAT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "MISSION_REQUEST_LIST",
                 "MISSION_REQUEST_INT", "MISSION_ACK", "REQUEST_DATA_STREAM"):
        assert name not in PROTECTED


def test_link_refuses_unsigned_wrong_key_and_replays(links):
    fw, good, wrong, bare = links
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
    for sender in (good, wrong, bare):  # telemetry and heartbeats: whoever sends them
        assert [m.get_type() for m in fw.decode_datagram(sender.pack(hb))] == ["HEARTBEAT"]
    assert fw.decode_datagram(bare.pack(param_set(1.0))) == []
    assert fw.decode_datagram(wrong.pack(param_set(1.0))) == []
    signed = good.pack(param_set(1.0))
    assert [m.get_type() for m in fw.decode_datagram(signed)] == ["PARAM_SET"]
    assert fw.decode_datagram(signed) == []  # the same bytes again, in a later datagram
    later = good.pack(param_set(2.0))
    assert fw.decode_datagram(later)[0].param_value == 2.0
    s = fw.stats
    assert (s.rejected_unsigned, s.rejected_bad_signature, s.rejected_replay) == (1, 1, 1)
    assert s.rx_dropped == 3 and s.rejected == 3
    assert fw.notices == ["unsigned PARAM_SET refused: signing is required",
                          "PARAM_SET with a bad signature refused: wrong signing key?",
                          "replayed PARAM_SET refused: its signing timestamp is not newer "
                          "than the last"]
    fw.decode_datagram(bare.pack(param_set(3.0)))  # a notice only the first time
    assert len(fw.notices) == 3 and fw.stats.rejected_unsigned == 2
    assert "signing on" in repr(fw) and "<signing key>" in repr(vars(fw.mav.signing))


def test_link_commands_and_datagrams_of_several_frames(links):
    fw, good, _wrong, bare = links

    def cmd(link: UdpLink, command: int, p1: float = 0.0) -> bytes:
        return link.pack(M.MAVLink_command_long_message(1, 1, command, 0, p1, 0, 0, 0, 0, 0, 0))

    # read-only requests pass unsigned; arming and stream rates (shared by the link) do not
    assert len(fw.decode_datagram(cmd(bare, M.MAV_CMD_REQUEST_MESSAGE, 1))) == 1
    assert len(fw.decode_datagram(cmd(bare, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES))) == 1
    assert fw.decode_datagram(cmd(bare, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)) == []
    assert fw.decode_datagram(cmd(bare, M.MAV_CMD_SET_MESSAGE_INTERVAL, 30)) == []
    # one datagram: signed, unsigned, signed: each frame judged on its own
    data = (cmd(good, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) + bare.pack(param_set(5.0))
            + good.pack(param_set(6.0)))
    got = fw.decode_datagram(data)
    assert [m.get_type() for m in got] == ["COMMAND_LONG", "PARAM_SET"]
    assert got[1].param_value == 6.0
    assert fw.stats.rejected_unsigned == 3


def test_forged_frames_do_not_lock_out_the_real_station(links):
    """A frame with a wrong signature and a far-future timestamp on the real station's stream
    must not move that stream's timestamp (pymavlink's own check_signature would)."""
    fw, good, _wrong, _bare = links
    assert fw.decode_datagram(good.pack(param_set(1.0)))
    forger = M.MAVLink(None, srcSystem=255, srcComponent=190)
    forger.signing.secret_key = os.urandom(32)
    forger.signing.sign_outgoing = True
    forger.signing.timestamp = now_timestamp() + 10**12
    assert fw.decode_datagram(param_set(9.0).pack(forger)) == []
    assert fw.stats.rejected_bad_signature == 1
    assert fw.decode_datagram(good.pack(param_set(2.0)))[0].param_value == 2.0


def test_new_stream_with_an_old_timestamp_is_a_replay(links):
    fw, good, _wrong, _bare = links
    key = good.mav.signing.secret_key
    old = M.MAVLink(None, srcSystem=255, srcComponent=190)
    old.signing.secret_key = key
    old.signing.sign_outgoing = True
    old.signing.link_id = 7
    old.signing.timestamp = now_timestamp() - 120 * 100_000  # two minutes ago
    assert fw.decode_datagram(param_set(1.0).pack(old)) == []
    assert fw.stats.rejected_replay == 1
    old.signing.timestamp = now_timestamp() - 10 * 100_000  # ten seconds: within the window
    assert len(fw.decode_datagram(param_set(1.0).pack(old))) == 1
