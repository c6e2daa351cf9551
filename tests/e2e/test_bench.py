"""gcs bench: the figures have the issue's exact JSON shape, measured on the real stack with
tiny run lengths; the scaling report's tables and plot are written from measured points. The
command line's bad option: tests/integration/test_bench.py; the CPU time reading:
tests/unit/test_bench.py."""

from __future__ import annotations

import json
import math

import pytest

from groundstation import bench, scaling


def test_bench_json_has_exactly_the_issue_keys(tmp_path):
    tiny = bench.Plan(simulate_s=1.0, repeats=1, pingpong_s=0.3, flight_s=2.0, realtime_s=1.5,
                      campaign_runs=2, campaign_s=1.0, batch_s=0.2, batch_sizes=(1, 10))
    doc, detail = bench.run(tiny)
    assert set(doc) == {"control_step_us", "simulate_rtf", "udp_pingpong_steps_per_s",
                        "lockstep_steps_per_s", "lockstep_vs_pingpong", "sitl_rtf",
                        "realtime_jitter_us", "campaign", "batch_speedup"}
    assert set(doc["control_step_us"]) == {"median", "p99"}
    assert set(doc["realtime_jitter_us"]) == {"250", "500", "1000"}
    for rate, j in doc["realtime_jitter_us"].items():
        assert set(j) == {"p50", "p99", "max", "overruns"}
        assert all(isinstance(v, (int, float)) and math.isfinite(v) for v in j.values())
        # the JSON holds the figures of that rate's run (which ran control steps), each in its
        # place: the exit line's p50 <= p99 <= max are of one sorted list
        rt = detail[f"rt{rate}"]
        assert j == {k: rt[k] for k in j} and rt["steps"] > 0, (j, rt)
        assert j["p50"] <= j["p99"] <= j["max"], j
        # the median tick comes within one period of the one before: only a loop that does not
        # keep its rate is further off
        assert j["p50"] < 1e6 / int(rate), (rate, j)
    assert 0 < doc["lockstep_vs_pingpong"] < 1  # the stack cannot beat a bare round trip
    assert doc["sitl_rtf"] > 0 and doc["lockstep_steps_per_s"] > 0
    assert abs(doc["lockstep_steps_per_s"] / 500.0 - doc["sitl_rtf"]) < 1e-6 * doc["sitl_rtf"]
    assert 0.0 < detail["rt500"]["cpu"] < 2.0  # the firmware's share of a CPU while flying
    c = doc["campaign"]
    assert c["runs"] == 2 and c["pool"]["workers"] >= 1
    b = doc["batch_speedup"]
    assert set(b["sizes"]) == {"1", "10"} and b["scalar"] > 0
    for f in b["sizes"].values():
        assert f["speedup"] == pytest.approx(f["steps_per_s"] / b["scalar"])
        assert 0 < f["bytes_per_vehicle"] < 1e6
    for k in ("one_by_one", "pool", "batched"):  # flights/s, simulated s/s of one wall time
        assert c[k]["flights_per_s"] * c[k]["wall_s"] == pytest.approx(2)
        assert c[k]["sim_s_per_s"] == pytest.approx(c[k]["flights_per_s"] * 1.0)
    json.dumps(doc)  # plain numbers only


def test_scaling_report_from_measured_points(tmp_path):
    """One real lockstep point and one real vehicle point, written as the report writes them."""
    plan = scaling.ScalingPlan(lockstep_steps=500, realtime_s=1.0, vehicle_s=1.0)
    rates = scaling.rate_sweep(plan, rates=(250,))
    vehicles = scaling.vehicle_sweep(plan, counts=(2,))
    assert rates[0]["lockstep_steps_per_s"] > 0 and rates[0]["realtime"]["steps"] > 0
    assert vehicles[0]["vehicles"] == 2 and len(vehicles[0]["rtf_each"]) == 2
    plan = scaling.ScalingPlan(lockstep_steps=500, realtime_s=1.0, vehicle_s=1.0,
                               campaign_runs=2, campaign_s=1.0)
    campaign = scaling.worker_sweep(plan, counts=(1,))
    assert campaign["pools"][0]["workers"] == 1 and campaign["pools"][0]["wall_s"] > 0
    md = scaling._markdown(rates, vehicles, plan, "gcs bench --scaling --out X", 1.0, campaign)
    assert "| 250 |" in md and "| 2 |" in md and "gcs bench --scaling --out X" in md
    assert "## Campaign workers" in md and "| one by one |" in md
    scaling._plot(rates, vehicles, tmp_path / "s.png")
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
