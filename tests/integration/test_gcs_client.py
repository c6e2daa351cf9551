"""The ground station against the real firmware process, with no plant: parameters (gcs param
list/get/set/save/load, gcs upload, the client API) and arming. Every program runs as its own OS
process, as in the field.

The gcs commands run as ``python -m groundstation.cli``. With the plant bridge (the maneuver,
recording): tests/e2e/test_gcs_client.py.
"""

from __future__ import annotations

import io
import struct
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from fcu.mavlink.params_file import read_params, write_params
from fcu.params import BY_NAME, PARAMS
from groundstation.client.vehicle import (
    ClientError,
    decode_param_value,
    f32,
    format_value,
    wire_value,
)
from tests.harness.stack import ARMED, ROOT, Fw, free_port, run_gcs, start_fw, stop


@pytest.fixture(scope="module")
def fw(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fw]:
    """A firmware with no plant (parameters and arming need none)."""
    f = start_fw(tmp_path_factory.mktemp("fw"))
    try:
        yield f
    finally:
        stop(f.proc)


def listed(out: str) -> dict[str, str]:
    lines = out.splitlines()
    assert lines[0].split() == ["NAME", "VALUE"]
    return dict(line.split() for line in lines[1:])


def get(fw: Fw, name: str) -> str:
    r = fw.gcs("param", "get", name)
    assert r.returncode == 0, r.stderr
    n, v = r.stdout.split()
    assert n == name
    return v


# -- parameters -----------------------------------------------------------------------------
def test_param_list_shows_every_parameter_with_its_default(fw: Fw) -> None:
    r = fw.gcs("param", "list")
    assert r.returncode == 0, r.stderr
    table = listed(r.stdout)
    assert list(table) == [p.name for p in PARAMS]
    for p in PARAMS:
        v = float(table[p.name])
        if p.kind == "i":
            assert table[p.name] == str(int(p.default)), p.name
        else:
            assert f32(v) == f32(p.default), (p.name, table[p.name])

    r = fw.gcs("param", "list", "--pattern", "man_c?")
    assert r.returncode == 0, r.stderr
    assert list(listed(r.stdout)) == ["MAN_C1", "MAN_C2", "MAN_C3", "MAN_C4"]


def test_param_get_set_round_trip_and_refusal(fw: Fw) -> None:
    assert get(fw, "MAN_C1") == "0.25"
    r = fw.gcs("param", "set", "MAN_C1", "0.3")
    assert (r.returncode, r.stdout.strip()) == (0, "MAN_C1 0.3"), r.stderr
    assert get(fw, "MAN_C1") == "0.3"

    r = fw.gcs("param", "set", "MAN_C1", "999")
    assert r.returncode == 1
    assert "gcs: error: MAN_C1 = 999 refused" in r.stderr
    assert "outside" in r.stderr  # the firmware's STATUSTEXT reason
    assert "stays 0.3" in r.stderr
    assert get(fw, "MAN_C1") == "0.3"

    r = fw.gcs("param", "set", "SPD_MODE", "0")  # INT32, bytewise on the wire
    assert (r.returncode, r.stdout.strip()) == (0, "SPD_MODE 0"), r.stderr
    assert get(fw, "SPD_MODE") == "0"

    for name, value in (("MAN_C1", "0.25"), ("SPD_MODE", "1")):
        assert fw.gcs("param", "set", name, value).returncode == 0


def test_param_bad_input_is_exit_2_and_sends_nothing(fw: Fw) -> None:
    for args, text in ((["get", "MAN_CX"], "unknown parameter 'MAN_CX'"),
                       (["set", "NOPE", "1"], "unknown parameter 'NOPE'"),
                       (["set", "MAN_C1", "abc"], "must be a number"),
                       (["set", "MAN_C1", "nan"], "finite"),
                       (["set", "SPD_MODE", "0.5"], "integer")):
        r = fw.gcs("param", *args)
        assert r.returncode == 2, (args, r.stderr)
        assert r.stderr.startswith("gcs: error: ") and text in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


def test_no_vehicle_is_exit_1() -> None:
    r = run_gcs("param", "get", "MAN_C1", "--connect", f"127.0.0.1:{free_port()}", "--timeout",
                "0.6", timeout=20, cwd=ROOT)
    assert r.returncode == 1
    assert r.stderr.startswith("gcs: error: no PARAM_VALUE for MAN_C1"), r.stderr


def test_param_save_load_round_trip(fw: Fw, tmp_path: Path) -> None:
    saved = tmp_path / "vehicle.params"
    r = fw.gcs("param", "save", str(saved))
    assert r.returncode == 0, r.stderr
    text = saved.read_text()
    assert text.startswith("# Onboard parameters for Vehicle 1\n")
    assert "1\t1\tSPD_MODE\t1\t6\n" in text and "1\t1\tMAN_C1\t0.25\t9\n" in text
    values = read_params(saved)
    assert values == {p.name: wire_value(p.name, p.default) for p in PARAMS}

    for name, value in (("MAN_C2", "0.9"), ("SPD_MODE", "0"), ("PTH_X1_A", "1.5")):
        assert fw.gcs("param", "set", name, value).returncode == 0
    r = fw.gcs("param", "load", str(saved))
    assert r.returncode == 0, r.stderr
    assert f"loaded 3 parameters ({len(PARAMS) - 3} unchanged)" in r.stdout
    assert [get(fw, n) for n in ("MAN_C2", "SPD_MODE", "PTH_X1_A")] == ["0.8", "1", "1"]

    bad = dict(values, MAN_C1=999.0, MAN_C3=0.7)
    write_params(tmp_path / "bad.params", bad)
    r = fw.gcs("param", "load", str(tmp_path / "bad.params"))
    assert r.returncode == 1
    assert "refused MAN_C1 = 999" in r.stderr and "outside" in r.stderr
    assert f"loaded 1 parameters ({len(PARAMS) - 2} unchanged, 1 refused)" in r.stdout
    assert get(fw, "MAN_C1") == "0.25" and get(fw, "MAN_C3") == "0.7"
    assert fw.gcs("param", "set", "MAN_C3", "0.6").returncode == 0

    (tmp_path / "broken.params").write_text("1\t1\tMAN_C1\n")
    r = fw.gcs("param", "load", str(tmp_path / "broken.params"))
    assert r.returncode == 2 and "broken.params:1:" in r.stderr


def test_upload_paper(fw: Fw) -> None:
    r = fw.gcs("upload", "paper")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"uploaded 0 parameters ({len(PARAMS)} unchanged)"

    assert fw.gcs("param", "set", "MAN_C1", "0.3").returncode == 0
    r = fw.gcs("upload", "paper")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"uploaded 1 parameters ({len(PARAMS) - 1} unchanged)"
    assert get(fw, "MAN_C1") == "0.25"

    r = fw.gcs("upload", "no-such-scenario")
    assert r.returncode == 2 and "no-such-scenario" in r.stderr


def test_client_api(fw: Fw) -> None:
    tlog = io.BytesIO()
    with fw.client(tlog=tlog) as c:
        values = c.param_list(3.0)
        assert list(values) == [p.name for p in PARAMS]
        assert isinstance(values["SPD_MODE"], int)
        assert c.param_get("LIM_TILT") == f32(BY_NAME["LIM_TILT"].default)
        assert c.param_set("MAN_C4", 0.45) == (True, f32(0.45), None)
        ok, echoed, reason = c.param_set("LIM_KHAT_MIN", 30.0)  # above LIM_KHAT_MAX (20)
        assert not ok and echoed == f32(0.02) and "LIM_KHAT_MIN" in (reason or "")
        assert c.statustexts and "LIM_KHAT_MIN" in c.statustexts[-1]
        assert c.param_set("MAN_C4", 0.4)[0]
        with pytest.raises(ClientError, match="unknown parameter"):
            c.param_set("NOT_A_PARAM", 1.0)
        assert c.set_message_interval(32, 50_000) == 0  # LOCAL_POSITION_NED: ACCEPTED
        assert c.set_message_interval(125, 50_000) != 0  # POWER_STATUS: not streamed
    # .tlog: 8-byte big-endian microseconds, then the raw frame
    data = tlog.getvalue()
    (usec,) = struct.unpack(">Q", data[:8])
    assert abs(usec / 1e6 - time.time()) < 60
    assert data[8] == 0xFD  # MAVLink 2 magic
    assert decode_param_value(struct.unpack("<f", struct.pack("<i", 7))[0], 6) == 7
    assert format_value(f32(20.0)) == "20" and format_value(f32(0.1)) == "0.1"


def test_arm_start_without_plant_stop(fw: Fw) -> None:
    r = fw.gcs("arm")
    assert (r.returncode, r.stdout.strip()) == (0, "arm: ACCEPTED (armed)"), r.stderr
    assert fw.heartbeat().base_mode & ARMED

    r = fw.gcs("start")
    assert r.returncode == 1
    assert "start: TEMPORARILY_REJECTED" in r.stdout and "no state from the plant" in r.stdout

    r = fw.gcs("stop")
    assert r.returncode == 0 and r.stdout.startswith("stop: ACCEPTED"), r.stdout + r.stderr
    assert not fw.heartbeat().base_mode & ARMED
