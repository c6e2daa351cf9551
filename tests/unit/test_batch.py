"""Batched flights: the same law on floats and on arrays (fcu.xp), the batched closed loop against
the same vehicles flown one by one (every metric within 1e-9 relative, the same failures and
saturated steps, over random batches), the campaign's rows batched and alone, and the fallback
of what cannot be batched (a waypoint mission)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fcu.contracts import Measurement
from fcu.control import evaluate, initial_state
from fcu.modules.controller import config_from_params
from fcu.modules.navigator.param_path import param_reference
from fcu.xp import ARRAY, SCALAR
from groundstation.analysis import batch as B
from groundstation.analysis.simulate import fly
from groundstation.campaign.command import tasks
from groundstation.campaign.runner import METRICS, metrics, run_task, run_tasks, scenario_of
from groundstation.campaign.spec import parse_spec
from sim_bridge.plant import GROUND_Z, VehicleState, ground_contact, landed, touches_ground
from sim_bridge.scenario import load_scenario

REL = 1e-9


def same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def close(a: float, b: float) -> bool:
    if a == b or (math.isnan(a) and math.isnan(b)):
        return True
    return abs(a - b) <= REL * max(abs(a), abs(b))


def spec_for(seed: int, n: int, duration: float):
    doc = {"scenario": "paper", "runs": n, "seed": seed,
           "override": {"run.duration": duration},
           "vary": {"vehicle.m": {"uniform": [1.0, 3.8]},
                    "initial.r": {"normal": [[0.0, 0.0, 0.5], [0.3, 0.3, 0.2]]},
                    "initial.eta": {"normal": [[0.0, 0.0, 0.0], [0.05, 0.05, 0.3]]},
                    "controller.c1": {"uniform": [0.15, 0.4]},
                    "controller.c3": {"uniform": [0.4, 1.0]},
                    "controller.kappa2": {"choice": [10.0, 20.0]},
                    "controller.k_hat0": {"uniform": [0.4, 1.0]},
                    "limits.tilt_max": {"uniform": [0.2, 1.0]},
                    "limits.thrust_max": {"uniform": [30.0, 80.0]},
                    "path.z.terms.0.a": {"uniform": [1.0, 3.0]},
                    "speed.amp": {"uniform": [0.1, 0.4]},
                    "yaw.amp": {"uniform": [0.0, 0.5]}}}
    return parse_spec(doc, "t.toml", Path("."))


@settings(max_examples=3, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_a_random_batch_flies_as_its_vehicles_alone(seed):
    duration = 2.0
    scs = []
    for t in tasks(spec_for(seed, 10, duration), list(range(10))):
        try:
            scs.append(scenario_of(t))
        except ValueError:
            continue  # a draw the schema refuses (a refusal row in a campaign)
    assert len(scs) >= 5
    out = B.fly_batch(scs, duration, 500.0, [0.5] * len(scs))
    for sc, got in zip(scs, out):
        f = fly(sc, duration, 500.0)
        want = metrics(f.rows, sc, 0.5)
        assert got["failure"] == f.failure
        assert got["sat_steps"] == f.sat_steps
        for m in METRICS:
            assert close(got[m], want[m]), (m, got[m], want[m])


def test_campaign_rows_batched_equal_rows_alone_and_a_mission_falls_back():
    spec = spec_for(17, 8, 1.5)
    ts = tasks(spec, list(range(8)))
    batched = run_tasks(ts, min_batch=2)  # batched, though 8 would fly faster alone
    for t, row in zip(ts, batched):
        alone = run_task(t)
        assert alone["ok"] == row["ok"] and alone["reason"] == row["reason"]
        assert alone["sat_steps"] == row["sat_steps"]
        assert {k for k in alone} == {k for k in row}
        for k, v in alone.items():
            if isinstance(v, float) and k != "wall_s":
                assert close(row[k], v), (k, row[k], v)
    assert any(not r["ok"] for r in batched) and any(r["ok"] for r in batched)
    # a waypoint mission cannot be batched: flown alone, the same row
    sq = parse_spec({"scenario": "square", "runs": 2, "override": {"run.duration": 0.5},
                     "vary": {"vehicle.m": {"uniform": [1.8, 2.2]}}}, "sq.toml", Path("."))
    sts = tasks(sq, [0, 1])
    for t, row in zip(sts, run_tasks(sts, min_batch=2)):
        alone = run_task(t)
        assert {k: v for k, v in row.items() if k != "wall_s"} == \
            {k: v for k, v in alone.items() if k != "wall_s"}


def test_only_the_rigid_body_without_drag_or_wind_and_without_a_mission_batches():
    """The batch integrates sim_bridge.plant's rigid body alone: a rotor plant, drag or wind
    fly one by one (before, a campaign of paper-rotors or hover-wind flew the rigid body)."""
    assert B.batchable(load_scenario("paper"))
    for name in ("paper-rotors", "hover-wind", "square", "rotorpy-quadx"):
        assert not B.batchable(load_scenario(name)), name
    sc = load_scenario("hover-wind")
    spec = parse_spec({"scenario": "hover-wind", "runs": 2, "override": {"run.duration": 0.5},
                       "vary": {"vehicle.m": {"uniform": [1.9, 2.1]}}}, "w.toml", Path("."))
    ts = tasks(spec, [0, 1])
    assert sc.wind is not None
    for t, row in zip(ts, run_tasks(ts, min_batch=2)):  # flown alone: the same rows
        alone = run_task(t)
        assert {k: v for k, v in row.items() if k != "wall_s"} == \
            {k: v for k, v in alone.items() if k != "wall_s"}


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_the_law_on_arrays_is_the_law_on_each_float(data):
    """evaluate() over a batch of random states equals evaluate() of each vehicle alone
    (the same source; numpy's last bits apart)."""
    n = 5
    f = st.floats(-1.0, 1.0)
    state = [[data.draw(f) for _ in range(12)] for _ in range(n)]
    for s in state:
        s[2] += 1.5
    sc = load_scenario("paper")
    cfg = config_from_params(sc.params)
    ref = param_reference(sc.params)
    rho = [data.draw(st.floats(-20.0, 20.0)) for _ in range(n)]
    k_hat = [data.draw(st.floats(0.3, 1.5)) for _ in range(n)]
    t = data.draw(st.floats(0.0, 200.0))
    alone = []
    for s, r, k in zip(state, rho, k_hat):
        m = Measurement(tuple(s[0:3]), tuple(s[3:6]), tuple(s[6:9]), tuple(s[9:12]))
        alone.append(evaluate(cfg, ref, initial_state(k, r), m, t))
    cols = [np.array(c) for c in zip(*state)]
    m = Measurement(tuple(cols[0:3]), tuple(cols[3:6]), tuple(cols[6:9]), tuple(cols[9:12]))
    st_b = B.stack([initial_state(k, r) for k, r in zip(k_hat, rho)], arrays=True)
    import dataclasses

    ev = evaluate(cfg, dataclasses.replace(ref, xp=ARRAY), st_b, m, t, ARRAY)
    for i, a in enumerate(alone):
        assert ev.sat[i] == a.sat
        for got, want in ((ev.u, a.u), (ev.phi_d, a.phi_d), (ev.theta_d, a.theta_d),
                          (ev.k_drive, a.k_drive), (ev.grad, a.grad)):
            assert got[i] == pytest.approx(want, rel=1e-12, abs=1e-12)
        for j in range(3):
            assert ev.tau[j][i] == pytest.approx(a.tau[j], rel=1e-12, abs=1e-15)


@given(x=st.floats(allow_nan=True), lo=st.floats(-10, 0), hi=st.floats(0, 10))
def test_guard_clips_as_the_old_branches_on_floats_and_arrays(x, lo, hi):
    want = lo if x < lo else (hi if x > hi else x)
    want_flag = 8 if (x < lo or x > hi) else 0
    v, flag = SCALAR.guard(x, lo, hi, 8)
    assert same(v, want) and flag == want_flag
    va, fa = ARRAY.guard(np.array([x, x]), lo, hi, 8)
    assert list(fa) == [want_flag] * 2 and all(same(a, want) for a in va)
    assert SCALAR.maximum(x, lo) == max(x, lo) or math.isnan(x)
    assert SCALAR.minimum(x, hi) == min(x, hi) or math.isnan(x)


def test_the_ground_is_one_rule_for_floats_and_arrays():
    air = VehicleState.of((1.0, 2.0, 0.3), (0.0, 0.0, -1.0), (0.1, 0.2, 0.3))
    below = VehicleState.of((1.0, 2.0, -0.01), (0.0, 0.0, -1.0), (0.1, 0.2, 0.3))
    assert ground_contact(air) is air
    assert ground_contact(below) == landed(below) and landed(below)[2] == GROUND_Z
    z = np.array([0.3, -0.01, 0.0, 0.0])
    vz = np.array([-1.0, -1.0, 0.5, -0.5])
    assert list(touches_ground(z, vz, xp=ARRAY)) == [bool(touches_ground(a, b))
                                                     for a, b in zip(z, vz)] \
        == [False, True, False, True]


def test_stack_shares_what_is_shared_and_take_keeps_vehicles():
    st_ = B.stack([initial_state(0.5, 0.0), initial_state(0.8, 0.0)])
    assert isinstance(st_.k_hat, np.ndarray) and st_.rho == 0.0  # shared: one float
    kept = B.take(st_, np.array([1]))
    assert list(kept.k_hat) == [0.8] and kept.rho == 0.0
    with pytest.raises(ValueError, match="differ"):
        B.stack(["rate", "speed"])
