"""gcs simulate SCENARIO --batch FILE as a process: every vehicle of FILE flown together,
DIR/batch.csv one row per vehicle, each within 1e-9 relative of gcs simulate flying that
vehicle's scenario alone; a bad FILE is one error naming its line and column, exit 2, nothing
written. The batched loop in process: tests/unit/test_batch.py."""

from __future__ import annotations

import csv
import json

import pytest

from groundstation.campaign.runner import METRICS
from tests.harness.stack import run_gcs

FILE = "vehicle.m,initial.r.2,controller.c1,speed.mode\n2.0,0.5,0.25,speed\n3.7,0.5,0.25,speed\n" \
       "2.4,0.9,0.3,speed\n"


def test_batch_file_rows_are_each_vehicle_alone(tmp_path, paper_toml):
    f = tmp_path / "b.csv"
    f.write_text(FILE)
    out = tmp_path / "out"
    r = run_gcs("simulate", "paper", "--out", str(out), "--duration", "3", "--batch", str(f))
    assert r.returncode == 0, r.stderr
    assert "flew 3 vehicles" in r.stdout and "vehicle 1: ground contact" in r.stdout
    with open(out / "batch.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [x["vehicle"] for x in rows] == ["0", "1", "2"]
    assert [x["ok"] for x in rows] == ["true", "false", "true"]
    # vehicle 2 alone
    alone = tmp_path / "v2.toml"
    alone.write_text(paper_toml.replace("m = 2.0", "m = 2.4").replace(
        "r = [0.0, 0.0, 0.5]", "r = [0.0, 0.0, 0.9]").replace("c1 = 0.25", "c1 = 0.3"))
    sim = tmp_path / "sim"
    r = run_gcs("simulate", str(alone), "--out", str(sim), "--duration", "3")
    assert r.returncode == 0, r.stderr
    s = json.loads((sim / "summary.json").read_text())
    for m in METRICS:
        assert float(rows[2][m]) == pytest.approx(s[m], rel=1e-9), m


@pytest.mark.parametrize(("text", "where"), [
    ("vehicle.mass\n2.0\n", "column 'vehicle.mass'"),
    ("initial.r\n1.0\n", "column 'initial.r'"),
    ("vehicle.m\n2.0\nheavy\n", ":3: column vehicle.m"),
    ("vehicle.m\n-1.0\n", ":2: scenario paper vehicle 0: vehicle.m"),
    ("vehicle.m,controller.c1\n2.0\n", ":2: 1 values for 2 columns"),
    ("vehicle.m\n", "no vehicle"),
])
def test_a_bad_batch_file_is_one_error_and_nothing_is_written(tmp_path, text, where):
    f = tmp_path / "b.csv"
    f.write_text(text)
    out = tmp_path / "out"
    r = run_gcs("simulate", "paper", "--out", str(out), "--batch", str(f))
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and where in lines[0], r.stderr
    assert not out.exists()
