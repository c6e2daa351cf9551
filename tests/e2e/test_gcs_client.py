"""The ground station against the real firmware process and the real plant bridge: arming, the
maneuver and recording (gcs record: the CSV and the tlog). Every program runs as its own OS
process, as in the field; the gcs commands run as ``python -m groundstation.cli``. Parameters
and arming against a firmware alone: tests/integration/test_gcs_client.py.
"""

from __future__ import annotations

import math
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from groundstation.analysis import telemetry
from tests.harness.stack import ARMED, GCS, ROOT, Fw, env, flying_stack, stop


# -- with the plant -------------------------------------------------------------------------
@pytest.fixture
def flying(tmp_path: Path) -> Iterator[Fw]:
    """A firmware in lockstep with the plant bridge."""
    with flying_stack(tmp_path) as f_w:
        yield f_w


def test_arm_start_record_stop_with_the_plant(flying: Fw, tmp_path: Path) -> None:
    fw = flying
    assert fw.gcs("arm").returncode == 0
    out = tmp_path / "rec"
    rec = subprocess.Popen([*GCS, "record", "--out", str(out), "--duration", "1.5", "--rate",
                            "100", "--connect", f"127.0.0.1:{fw.port}"], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env())
    try:
        line = rec.stderr.readline()  # printed once the stream is set up
        assert line.startswith("gcs: recording at 100 Hz"), line + rec.stderr.read()
        r = fw.gcs("start")
        assert (r.returncode, r.stdout.strip()) == (0, "start: ACCEPTED (maneuver started)"), \
            r.stdout + r.stderr
        stdout, stderr = rec.communicate(timeout=15)
    finally:
        stop(rec)
    assert rec.returncode == 0, stdout + stderr
    assert stdout.startswith("recorded ")

    cols = telemetry.read_csv(out / "telemetry.csv")  # checks the header is COLUMNS
    assert list(cols) == list(telemetry.COLUMNS)
    t = cols["t"]
    assert len(t) >= 10
    assert all(b > a for a, b in zip(t, t[1:]))
    assert len(t) >= 0.8 * 100 * (t[-1] - t[0])  # 100 rows per simulated second
    assert t[0] < 0.05  # recording started before the maneuver did
    assert math.dist((cols["x"][0], cols["y"][0], cols["z"][0]), (0.0, 0.0, 0.5)) < 0.02
    assert all(math.isfinite(cols[c][i]) for c in cols for i in range(len(t)))

    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(out / "flight.tlog"))
    types: dict[str, int] = {}
    while (m := log.recv_match()) is not None:
        types[m.get_type()] = types.get(m.get_type(), 0) + 1
    log.close()
    assert types.get("DEBUG_FLOAT_ARRAY", 0) >= len(t)
    assert types.get("HEARTBEAT", 0) >= 1 and types.get("LOCAL_POSITION_NED", 0) >= 1

    r = fw.gcs("stop")
    assert r.returncode == 0 and r.stdout.startswith("stop: ACCEPTED"), r.stdout + r.stderr
    assert "maneuver stopped" in r.stdout
    assert not fw.heartbeat().base_mode & ARMED


def test_record_without_a_maneuver_writes_the_tlog_and_fails(flying: Fw, tmp_path: Path) -> None:
    out = tmp_path / "idle"
    r = flying.gcs("record", "--out", str(out), "--duration", "0.5")
    assert r.returncode == 1
    assert "gcs: warning: no maneuver telemetry received" in r.stderr
    assert (out / "flight.tlog").stat().st_size > 0 and not (out / "telemetry.csv").exists()
