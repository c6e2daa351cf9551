"""MAVLink 2 message signing on the ground-station links (fcu/mavlink/signing.py,
fcu/mavlink/link.py).

The key file (format, errors that never echo it, permissions); the link's policy in process
(signed, unsigned, wrongly signed, replayed, several frames per datagram, state across
datagrams); and the real firmware started with ``--signing-key``: unsigned or wrongly signed
parameter writes, commands and mission uploads are refused and counted, replays too, signed ones
work, telemetry stays readable without the key, and the key shows up nowhere the firmware
writes. Then ``gcs ... --signing-key`` and ``gcs sitl --signing-key``.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M

from fcu.mavlink.link import UdpLink
from fcu.mavlink.signing import (
    PROTECTED,
    SigningKey,
    key_file_warning,
    load_key,
    message_ids,
    now_timestamp,
    write_key,
)
from groundstation.client.mission import clear_mission, download_mission, upload_mission
from groundstation.client.vehicle import ClientError, VehicleClient
from sim_bridge.scenario import load_scenario
from tests.conftest import run_gcs
from tests.stack import PY, ROOT, Fw, env, free_port, start_fw, stop

PARAM = "MAN_P"  # a REAL32 parameter in [0, 100] that nothing here depends on
REAL32 = 9


def _param_set(value: float) -> M.MAVLink_message:
    return M.MAVLink_param_set_message(1, 1, PARAM.encode(), value, REAL32)


def _secret_forms(key: bytes) -> list[bytes]:
    """Every way the key could leak into a file: hex (either case) and the raw bytes."""
    h = bytes(key).hex()
    return [h.encode(), h.upper().encode(), bytes(key)]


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


BAD_KEYS = {
    "short": "ab" * 31 + "\n",  # 62 characters
    "long": "cd" * 33,
    "nonhex": "ef" * 31 + "gz",
    "inner-space": "12" * 16 + " " + "34" * 16,
    "zeros": "00" * 32,
    "empty": "  \n",
}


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
    assert fw.decode_datagram(bare.pack(_param_set(1.0))) == []
    assert fw.decode_datagram(wrong.pack(_param_set(1.0))) == []
    signed = good.pack(_param_set(1.0))
    assert [m.get_type() for m in fw.decode_datagram(signed)] == ["PARAM_SET"]
    assert fw.decode_datagram(signed) == []  # the same bytes again, in a later datagram
    later = good.pack(_param_set(2.0))
    assert fw.decode_datagram(later)[0].param_value == 2.0
    s = fw.stats
    assert (s.rejected_unsigned, s.rejected_bad_signature, s.rejected_replay) == (1, 1, 1)
    assert s.rx_dropped == 3 and s.rejected == 3
    assert fw.notices == ["unsigned PARAM_SET refused: signing is required",
                          "PARAM_SET with a bad signature refused: wrong signing key?",
                          "replayed PARAM_SET refused: its signing timestamp is not newer "
                          "than the last"]
    fw.decode_datagram(bare.pack(_param_set(3.0)))  # a notice only the first time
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
    data = (cmd(good, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) + bare.pack(_param_set(5.0))
            + good.pack(_param_set(6.0)))
    got = fw.decode_datagram(data)
    assert [m.get_type() for m in got] == ["COMMAND_LONG", "PARAM_SET"]
    assert got[1].param_value == 6.0
    assert fw.stats.rejected_unsigned == 3


def test_forged_frames_do_not_lock_out_the_real_station(links):
    """A frame with a wrong signature and a far-future timestamp on the real station's stream
    must not move that stream's timestamp (pymavlink's own check_signature would)."""
    fw, good, _wrong, _bare = links
    assert fw.decode_datagram(good.pack(_param_set(1.0)))
    forger = M.MAVLink(None, srcSystem=255, srcComponent=190)
    forger.signing.secret_key = os.urandom(32)
    forger.signing.sign_outgoing = True
    forger.signing.timestamp = now_timestamp() + 10**12
    assert fw.decode_datagram(_param_set(9.0).pack(forger)) == []
    assert fw.stats.rejected_bad_signature == 1
    assert fw.decode_datagram(good.pack(_param_set(2.0)))[0].param_value == 2.0


def test_new_stream_with_an_old_timestamp_is_a_replay(links):
    fw, good, _wrong, _bare = links
    key = good.mav.signing.secret_key
    old = M.MAVLink(None, srcSystem=255, srcComponent=190)
    old.signing.secret_key = key
    old.signing.sign_outgoing = True
    old.signing.link_id = 7
    old.signing.timestamp = now_timestamp() - 120 * 100_000  # two minutes ago
    assert fw.decode_datagram(_param_set(1.0).pack(old)) == []
    assert fw.stats.rejected_replay == 1
    old.signing.timestamp = now_timestamp() - 10 * 100_000  # ten seconds: within the window
    assert len(fw.decode_datagram(_param_set(1.0).pack(old))) == 1


# -- the firmware with a key -------------------------------------------------------------------
@pytest.fixture(scope="module")
def keyed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Fw, Path, SigningKey]]:
    d = tmp_path_factory.mktemp("signed")
    key_file = d / "secret.key"
    key = write_key(key_file)
    f = start_fw(d / "fw", extra=("--signing-key", str(key_file)))
    try:
        yield f, key_file, key
    finally:
        stop(f.proc)


def _get(fw: Fw) -> float:
    with fw.client() as c:  # reading needs no key
        return c.param_get(PARAM, timeout=0.5)


def test_param_set_needs_the_key(keyed):
    fw, _key_file, key = keyed
    before = _get(fw)
    with fw.client() as c:
        with pytest.raises(ClientError, match="no PARAM_VALUE echo"):
            c.param_set(PARAM, before + 1.0, retries=1, timeout=0.4)
        c.recv(0.1)
        assert "unsigned PARAM_SET refused: signing is required" in c.statustexts
    with fw.client(signing_key=os.urandom(32)) as c:
        with pytest.raises(ClientError):
            c.param_set(PARAM, before + 2.0, retries=1, timeout=0.4)
    assert _get(fw) == before
    with fw.client(signing_key=key) as c:
        ok, echoed, _ = c.param_set(PARAM, before + 0.5)
        assert ok and echoed == pytest.approx(before + 0.5)
    assert _get(fw) == pytest.approx(before + 0.5)


def test_arming_needs_the_key_and_read_only_requests_do_not(keyed):
    fw, _key_file, key = keyed
    with fw.client() as c:
        with pytest.raises(ClientError, match="no COMMAND_ACK"):
            c.arm(timeout=0.4, retries=1)
        assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 0.0, timeout=0.5) == M.MAV_RESULT_ACCEPTED
        c.recv(0.1)
        assert not c.last_heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        params = c.param_list(3.0)  # PARAM_REQUEST_LIST: readable without the key
        assert PARAM in params and len(params) > 50
    with fw.client(signing_key=key) as c:
        assert c.arm() == M.MAV_RESULT_ACCEPTED
        c.command(M.MAV_CMD_REQUEST_MESSAGE, 0.0)
        c.recv(0.1)
        assert c.last_heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert c.disarm() == M.MAV_RESULT_ACCEPTED
    with fw.client() as c:  # the refusals are in SYS_STATUS for anyone to read
        assert c.command(M.MAV_CMD_REQUEST_MESSAGE, float(M.MAVLINK_MSG_ID_SYS_STATUS),
                         timeout=0.5) == M.MAV_RESULT_ACCEPTED
        status = [m for m in c.recv(0.2) if m.get_type() == "SYS_STATUS"]
        assert status and status[-1].errors_comm >= 1


def test_mission_upload_needs_the_key_and_download_does_not(keyed):
    fw, _key_file, key = keyed
    items = load_scenario("square").mission_items()
    with fw.client() as c:
        with pytest.raises(ClientError):
            upload_mission(c, items, timeout=0.4, retries=1)
        assert download_mission(c) == []
    with fw.client(signing_key=key) as c:
        upload_mission(c, items)
    with fw.client() as c:
        assert len(download_mission(c)) == len(items)
        with pytest.raises(ClientError):
            clear_mission(c, timeout=0.4, retries=1)
    with fw.client(signing_key=key) as c:
        clear_mission(c)


def _wait_value(fw: Fw, value: float, timeout: float = 2.0) -> float:
    end = time.monotonic() + timeout
    while (got := _get(fw)) != pytest.approx(value) and time.monotonic() < end:
        time.sleep(0.05)
    return got


def test_a_replayed_signed_datagram_is_refused(keyed):
    """An eavesdropper records a signed PARAM_SET and sends it again after the owner changed
    the value: refused (its timestamp is not newer than its stream's last). So is a new stream
    whose timestamps are two minutes old."""
    fw, _key_file, key = keyed
    before = _get(fw)
    sender = UdpLink(sysid=255, compid=190, signing_key=key, link_id=3)
    try:
        captured = sender.pack(_param_set(before + 1.0))
        sender.send_bytes(captured, ("127.0.0.1", fw.port))
        assert _wait_value(fw, before + 1.0) == pytest.approx(before + 1.0)
        sender.send_bytes(sender.pack(_param_set(before + 2.0)), ("127.0.0.1", fw.port))
        assert _wait_value(fw, before + 2.0) == pytest.approx(before + 2.0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # from anywhere
            s.sendto(captured, ("127.0.0.1", fw.port))
        old = M.MAVLink(None, srcSystem=255, srcComponent=190)
        old.signing.secret_key = key
        old.signing.sign_outgoing = True
        old.signing.link_id = 9
        old.signing.timestamp = now_timestamp() - 120 * 100_000
        sender.send_bytes(_param_set(before + 3.0).pack(old), ("127.0.0.1", fw.port))
        time.sleep(0.3)
        assert _get(fw) == pytest.approx(before + 2.0)
    finally:
        sender.close()


def test_gcs_commands_take_the_signing_key(keyed, tmp_path):
    fw, key_file, _key = keyed
    r = fw.gcs("param", "set", PARAM, "0.125", "--signing-key", str(key_file))
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [PARAM, "0.125"]
    r = fw.gcs("param", "set", PARAM, "0.25", "--timeout", "0.9")  # no key: no echo
    assert r.returncode == 1 and "no PARAM_VALUE echo" in r.stderr
    r = fw.gcs("param", "get", PARAM)  # reading needs no key
    assert r.returncode == 0 and r.stdout.split() == [PARAM, "0.125"]
    bad = tmp_path / "bad.key"
    bad.write_text("ab" * 31)
    r = fw.gcs("param", "set", PARAM, "0.5", "--signing-key", str(bad))
    assert r.returncode == 2 and str(bad) in r.stderr and "abab" not in r.stderr
    assert _get(fw) == 0.125


# -- the firmware process: reporting, no leaks, bad key files ----------------------------------
def test_refusals_are_reported_and_the_key_never_leaks(tmp_path):
    key_file = tmp_path / "secret.key"
    key = write_key(key_file)
    port, api, plant = free_port(), free_port(), free_port()
    out, err = tmp_path / "fcu.stdout", tmp_path / "fcu.stderr"
    with open(out, "wb") as fo, open(err, "wb") as fe:
        proc = subprocess.Popen([PY, "-m", "fcu.app", "--gcs-port", str(port), "--api-port",
                                 str(api), "--plant", f"127.0.0.1:{plant}", "--params",
                                 str(tmp_path / "p.params"), "--log-dir", str(tmp_path / "logs"),
                                 "--signing-key", str(key_file)],
                                stdout=fo, stderr=fe, cwd=ROOT, env=env())
    try:
        deadline = time.monotonic() + 10.0
        while b"gcs 127.0.0.1:" not in err.read_bytes():
            assert proc.poll() is None and time.monotonic() < deadline, err.read_text()
            time.sleep(0.02)
        with VehicleClient("127.0.0.1", port) as c:
            with pytest.raises(ClientError):
                c.param_set(PARAM, 1.5, retries=1, timeout=0.3)
        with VehicleClient("127.0.0.1", port, signing_key=os.urandom(32)) as c:
            with pytest.raises(ClientError):
                c.param_set(PARAM, 1.5, retries=1, timeout=0.3)
        with VehicleClient("127.0.0.1", port, signing_key=key) as c:
            assert c.param_set(PARAM, 2.5)[0]  # persisted: the firmware writes p.params
            data = c.link.pack(_param_set(3.5))
            c.link.send_bytes(data)
            c.link.send_bytes(data)  # the replay
            assert c.param_get(PARAM) == 3.5
            assert c.arm() == M.MAV_RESULT_ACCEPTED
            assert c.disarm() == M.MAV_RESULT_ACCEPTED
    finally:
        stop(proc)
    text = err.read_text()
    assert "signing required" in text
    assert "fcu: unsigned PARAM_SET refused: signing is required" in text
    assert "fcu: PARAM_SET with a bad signature refused" in text
    assert "fcu: replayed PARAM_SET refused" in text
    summary = [ln for ln in text.splitlines() if " exit: " in ln]
    assert summary and re.search(r"dropped 3\b", summary[-1]), summary
    assert "signing refused: unsigned 1, bad signature 1, replay 1" in summary[-1]
    written = [p for p in tmp_path.rglob("*") if p.is_file() and p != key_file]
    assert tmp_path / "p.params" in written
    for p in written:
        blob = p.read_bytes()
        for form in _secret_forms(key):
            assert form not in blob, f"the key is in {p.name}"


@pytest.mark.parametrize("name", ["short", "nonhex", "missing"])
def test_fcu_refuses_a_bad_key_file(tmp_path, name):
    path = tmp_path / "bad.key"
    if name != "missing":
        path.write_text(BAD_KEYS[name])
    r = subprocess.run([PY, "-m", "fcu.app", "--gcs-port", str(free_port()), "--api-port",
                        str(free_port()), "--params", str(tmp_path / "p.params"),
                        "--signing-key", str(path)], capture_output=True, text=True,
                       timeout=20, cwd=ROOT, env=env())
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fcu: error: signing key file ")
    assert str(path) in lines[0]
    content = BAD_KEYS.get(name, "").strip()
    if content:
        assert content[:8] not in r.stderr + r.stdout
    assert not (tmp_path / "p.params").exists()


# -- gcs sitl ----------------------------------------------------------------------------------
def test_sitl_flies_signed_and_refuses_a_bad_key(tmp_path):
    key_file = tmp_path / "secret.key"
    key = write_key(key_file)
    ports = [str(free_port()) for _ in range(3)]
    port_args = ["--plant-port", ports[0], "--gcs-port", ports[1], "--api-port", ports[2]]
    out = tmp_path / "out"
    r = run_gcs("sitl", "paper", "--duration", "2", "--out", str(out), "--signing-key",
                str(key_file), *port_args, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    log = (out / "fcu.log").read_text()
    assert "signing required" in log
    assert "signing refused: unsigned 0, bad signature 0, replay 0" in log
    for p in out.rglob("*"):
        if p.is_file():
            blob = p.read_bytes()
            assert not any(form in blob for form in _secret_forms(key)), p.name
    missing = tmp_path / "no-such.key"
    r = run_gcs("sitl", "paper", "--duration", "2", "--out", str(tmp_path / "never"),
                "--signing-key", str(missing), *port_args, timeout=60)
    assert r.returncode == 2 and str(missing) in r.stderr
    assert not (tmp_path / "never").exists()
