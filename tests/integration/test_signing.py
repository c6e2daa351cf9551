"""MAVLink 2 message signing on the ground-station links (fcu/mavlink/signing.py,
fcu/mavlink/link.py), against the real firmware started with ``--signing-key``: unsigned or
wrongly signed parameter writes, commands and mission uploads are refused and counted, replays
too, signed ones work, telemetry stays readable without the key, and the key shows up nowhere
the firmware writes. Then ``gcs ... --signing-key``, and bad key files refused by fcu. The key
file and the link's policy in process: tests/unit/test_signing.py; ``gcs sitl --signing-key``:
tests/e2e/test_signing.py.
"""

from __future__ import annotations

import os
import re
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M

from fcu.mavlink.link import UdpLink
from fcu.mavlink.signing import (
    SigningKey,
    now_timestamp,
    write_key,
)
from groundstation.client.mission import clear_mission, download_mission, upload_mission
from groundstation.client.vehicle import ClientError, VehicleClient
from sim_bridge.scenario import load_scenario
from tests.harness.signing import BAD_KEYS, PARAM, param_set, secret_forms
from tests.harness.stack import Fw, fcu_ports, free_port, run_fcu, start_fw, stop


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
        captured = sender.pack(param_set(before + 1.0))
        sender.send_bytes(captured, ("127.0.0.1", fw.port))
        assert _wait_value(fw, before + 1.0) == pytest.approx(before + 1.0)
        sender.send_bytes(sender.pack(param_set(before + 2.0)), ("127.0.0.1", fw.port))
        assert _wait_value(fw, before + 2.0) == pytest.approx(before + 2.0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # from anywhere
            s.sendto(captured, ("127.0.0.1", fw.port))
        old = M.MAVLink(None, srcSystem=255, srcComponent=190)
        old.signing.secret_key = key
        old.signing.sign_outgoing = True
        old.signing.link_id = 9
        old.signing.timestamp = now_timestamp() - 120 * 100_000
        sender.send_bytes(param_set(before + 3.0).pack(old), ("127.0.0.1", fw.port))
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
    # stdout and stderr (fcu.stderr), the store (p.params) and the logs all in tmp_path
    fw = start_fw(tmp_path, extra=("--signing-key", str(key_file)),
                  stdout=tmp_path / "fcu.stdout")
    port = fw.port
    try:
        with VehicleClient("127.0.0.1", port) as c:
            with pytest.raises(ClientError):
                c.param_set(PARAM, 1.5, retries=1, timeout=0.3)
        with VehicleClient("127.0.0.1", port, signing_key=os.urandom(32)) as c:
            with pytest.raises(ClientError):
                c.param_set(PARAM, 1.5, retries=1, timeout=0.3)
        with VehicleClient("127.0.0.1", port, signing_key=key) as c:
            assert c.param_set(PARAM, 2.5)[0]  # persisted: the firmware writes p.params
            data = c.link.pack(param_set(3.5))
            c.link.send_bytes(data)
            c.link.send_bytes(data)  # the replay
            assert c.param_get(PARAM) == 3.5
            assert c.arm() == M.MAV_RESULT_ACCEPTED
            assert c.disarm() == M.MAV_RESULT_ACCEPTED
    finally:
        stop(fw.proc)
    text = fw.stderr.read_text()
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
        for form in secret_forms(key):
            assert form not in blob, f"the key is in {p.name}"


@pytest.mark.parametrize("name", ["short", "nonhex", "missing"])
def test_fcu_refuses_a_bad_key_file(tmp_path, name):
    path = tmp_path / "bad.key"
    if name != "missing":
        path.write_text(BAD_KEYS[name])
    r = run_fcu(*fcu_ports(free_port(), free_port()), "--params",
                str(tmp_path / "p.params"), "--signing-key", str(path))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fcu: error: signing key file ")
    assert str(path) in lines[0]
    content = BAD_KEYS.get(name, "").strip()
    if content:
        assert content[:8] not in r.stderr + r.stdout
    assert not (tmp_path / "p.params").exists()
