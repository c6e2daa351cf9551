"""gcs campaign as a process, on real Dask clusters: a local one (worker processes of the
command), and one this test starts (``dask scheduler`` and two ``dask worker`` processes on
127.0.0.1) that gives the same table, even with a worker killed mid-campaign; a killed campaign
resumed loses nothing and a finished one recomputes nothing; a row is what ``gcs simulate``
gives for that run's scenario alone; bad specs are refused before anything is written. The
spec's checks and a run's row in process: tests/unit/test_campaign.py."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time

import pyarrow.parquet as pq
import pytest
import tomli_w

from groundstation.campaign.command import tasks
from groundstation.campaign.results import cell
from groundstation.campaign.runner import METRICS, scenario_doc
from groundstation.campaign.spec import load_spec
from tests.harness.campaign import dask_cluster, stored_lines, table, write_spec
from tests.harness.stack import GCS, ROOT, env, processes_using, run_gcs, wait_for

pytestmark = pytest.mark.usefixtures("no_process_left")

SMALL = """
scenario = "paper"
runs = 3
seed = 11
batch = false
[override]
"run.duration" = 3.0
[vary]
"vehicle.m" = { uniform = [1.5, 3.5] }
"initial.r" = { normal = [[0.0, 0.0, 0.5], [0.1, 0.1, 0.05]] }
[grid]
"controller.c1" = [0.2, 0.3]
"""

# long enough runs (about a third of a second each, batched by two) that a worker dies with
# runs in flight
LONGER = """
scenario = "paper"
runs = 10
seed = 5
chunk = 2
[override]
"run.duration" = 20.0
[vary]
"vehicle.m" = { uniform = [1.5, 2.5] }
"""


def campaign(spec, out, *extra, timeout=240):
    r = run_gcs("campaign", str(spec), "--out", str(out), *extra, timeout=timeout)
    assert r.returncode == 0, r.stdout + r.stderr
    return r


def test_local_campaign_writes_every_output_and_a_row_is_gcs_simulate(tmp_path):
    spec = write_spec(tmp_path, SMALL)
    out = tmp_path / "out"
    r = campaign(spec, out, "--workers", "2")
    assert "6 runs, 0 stored, 6 to fly" in r.stdout
    for f in ("runs.parquet", "runs.csv", "summary.md", "histograms.png", "metrics_vs_keys.png",
              "success.png", "rows.jsonl", "campaign.json"):
        assert (out / f).stat().st_size > 0, f
    rows = table(out, drop=())
    assert [int(r["run"]) for r in rows] == list(range(6))
    assert list(rows[0])[:7] == ["run", "seed", "vehicle.m", "initial.r.0", "initial.r.1",
                                 "initial.r.2", "controller.c1"]
    assert list(rows[0])[7:] == [*METRICS, "sat_steps", "ok", "reason", "wall_s"]
    pa = pq.read_table(out / "runs.parquet").to_pylist()
    assert [{k: cell(v) for k, v in p.items()} for p in pa] == rows  # the same table
    # the heaviest draws drop the vehicle onto the ground (m_hat(0) = 1.25 kg), the others fly
    lost = [r for r in rows if r["ok"] == "false"]
    assert all(r["reason"].startswith("ground contact") for r in lost)
    assert all(float(r["vehicle.m"]) > 3.0 for r in lost)
    assert "summary.md" in r.stdout
    md = (out / "summary.md").read_text()
    assert "`vehicle.m`" in md and "![success.png](success.png)" in md

    # one run alone (batch = false): its scenario as a file, flown by gcs simulate, gives the
    # row's numbers
    ok = next(r for r in rows if r["ok"] == "true")
    task = tasks(load_spec(str(spec)), [int(ok["run"])])[0]
    alone = tmp_path / "alone.toml"
    alone.write_bytes(tomli_w.dumps(scenario_doc(task)).encode())
    sim = tmp_path / "sim"
    r = run_gcs("simulate", str(alone), "--out", str(sim))
    assert r.returncode == 0, r.stderr
    s = json.loads((sim / "summary.json").read_text())
    for m in METRICS:
        assert float(ok[m]) == s[m], m  # to the last digit


def test_cluster_gives_the_local_table_even_with_a_worker_killed(tmp_path):
    spec = write_spec(tmp_path, LONGER)
    local = tmp_path / "local"
    campaign(spec, local, "--workers", "2")
    out = tmp_path / "cluster"
    with dask_cluster(tmp_path, workers=2) as cl:
        p = subprocess.Popen([*GCS, "campaign", str(spec), "--out", str(out), "--scheduler",
                              cl.address], cwd=ROOT, env=env(), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        try:
            assert wait_for(lambda: stored_lines(out), timeout=120), "no run finished"
            assert len(stored_lines(out)) < 10, "the campaign ended before the kill"
            cl.kill_worker(0)  # mid-campaign: its run in flight is flown again by worker 1
            stdout, stderr = p.communicate(timeout=240)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        assert p.returncode == 0, stdout + stderr
    assert f"on {cl.address}" in stdout
    assert table(out) == table(local)
    assert len(stored_lines(out)) == 10  # each run stored once


def test_killed_campaign_resumes_and_a_finished_one_recomputes_nothing(tmp_path):
    spec = write_spec(tmp_path, LONGER)
    out = tmp_path / "out"
    p = subprocess.Popen([*GCS, "campaign", str(spec), "--out", str(out), "--workers", "2"],
                         cwd=ROOT, env=env(), stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        assert wait_for(lambda: len(stored_lines(out)) >= 2, timeout=120)
    finally:
        os.killpg(p.pid, signal.SIGKILL)  # the command and its local cluster's workers
        p.wait()
    assert wait_for(lambda: not processes_using(tmp_path), timeout=10)
    before = stored_lines(out)
    assert 2 <= len(before) < 10 and not (out / "runs.csv").exists()
    r = campaign(spec, out, "--workers", "2")
    assert f"10 runs, {len(before)} stored, {10 - len(before)} to fly" in r.stdout
    after = stored_lines(out)
    assert after[: len(before)] == before and len(after) == 10
    assert sorted(json.loads(x)["run"] for x in after) == list(range(10))
    first = table(out)
    t0 = time.perf_counter()
    r = campaign(spec, out, "--workers", "2")
    assert "10 runs, 10 stored, 0 to fly" in r.stdout and "0 flown now" in r.stdout
    assert stored_lines(out) == after and table(out) == first
    assert time.perf_counter() - t0 < 60


BAD_SPECS = [
    ("runs = 3", "runs = 0", "runs"),
    ('"vehicle.m" = { uniform', '"vehicle.mass" = { uniform', "vary.vehicle.mass"),
    ("uniform = [1.5, 3.5]", "uniform = [3.5, 1.5]", "vary.vehicle.m"),
    ('"controller.c1" = [0.2, 0.3]', '"controller.c1" = []', "grid.controller.c1"),
    ('"run.duration" = 3.0', '"run.duration" = -3.0', "override.run.duration"),
]


@pytest.mark.parametrize(("old", "new", "field"), BAD_SPECS)
def test_bad_specs_are_refused_and_nothing_is_written(tmp_path, old, new, field):
    spec = write_spec(tmp_path, SMALL.replace(old, new, 1))
    out = tmp_path / "out"
    r = run_gcs("campaign", str(spec), "--out", str(out))
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f": {field}: " in lines[0], r.stderr
    assert not out.exists()


def test_bad_options_and_another_campaigns_folder_are_refused(tmp_path):
    spec = write_spec(tmp_path, SMALL)
    out = tmp_path / "out"
    for args, text in ((["--workers", "0"], "--workers"),
                       (["--scheduler", "localhost:8786"], "--scheduler")):
        r = run_gcs("campaign", str(spec), "--out", str(out), *args)
        assert r.returncode == 2 and text in r.stderr and not out.exists(), r.stderr
    out.mkdir()
    (out / "campaign.json").write_text(json.dumps({"spec": {}, "scenario": {}}))
    r = run_gcs("campaign", str(spec), "--out", str(out))
    assert r.returncode == 2 and "another campaign" in r.stderr, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["campaign.json"]
