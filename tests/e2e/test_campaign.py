"""gcs campaign in mode "sitl": every run through its own fcu and sim-bridge processes in
lockstep, on free ports of its own, two at a time; a row is what ``gcs sitl`` gives for that
run's scenario alone, and agrees with the same campaign in mode "simulate" to the float32
precision of the wire. Simulate campaigns, clusters and resumption:
tests/integration/test_campaign.py."""

from __future__ import annotations

import json

import pytest
import tomli_w

from groundstation.campaign.command import tasks
from groundstation.campaign.runner import METRICS, scenario_doc
from groundstation.campaign.spec import load_spec
from tests.harness.campaign import table, write_spec
from tests.harness.stack import free_ports, live_processes, port_args, run_gcs

pytestmark = pytest.mark.usefixtures("no_process_left")

SPEC = """
scenario = "paper"
runs = 3
seed = 3
mode = "{mode}"
[override]
"run.duration" = 2.0
[vary]
"vehicle.m" = {{ uniform = [1.8, 2.6] }}
"controller.c2" = {{ choice = [0.6, 0.8] }}
"""


def test_sitl_campaign_rows_are_gcs_sitl_and_agree_with_simulate(tmp_path):
    spec = write_spec(tmp_path, SPEC.format(mode="sitl"))
    out = tmp_path / "sitl"
    r = run_gcs("campaign", str(spec), "--out", str(out), "--workers", "2", timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = table(out)
    assert [x["ok"] for x in rows] == ["true"] * 3, rows
    assert not [p for p, cmd in live_processes() if "gcs-campaign-" in cmd]

    sim_spec = write_spec(tmp_path, SPEC.format(mode="simulate"), "sim.toml")
    sim = tmp_path / "sim"
    r = run_gcs("campaign", str(sim_spec), "--out", str(sim), "--workers", "2", timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    for a, b in zip(rows, table(sim)):
        for m in ("m_hat_final", "pos_err_rms", "pos_err_max", "thrust_max"):
            assert abs(float(a[m]) - float(b[m])) < 2e-5 * max(1.0, abs(float(b[m]))), m

    # run 1 alone through gcs sitl: the same numbers, to the last digit (lockstep)
    task = tasks(load_spec(str(spec)), [1])[0]
    alone = tmp_path / "alone.toml"
    alone.write_bytes(tomli_w.dumps(scenario_doc(task)).encode())
    one = tmp_path / "one"
    r = run_gcs("sitl", str(alone), "--out", str(one), *port_args(free_ports(3)), timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads((one / "summary.json").read_text())
    for m in METRICS:
        assert float(rows[1][m]) == s[m], m
