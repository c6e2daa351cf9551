"""Campaigns in process: the spec's checks (one error naming the field), the per-run draws
(a function of the seed and the run alone), the scenario keys, the failure rules, the row store
and a run's row. The command line, the local and external Dask clusters, a killed worker and
resumption: tests/integration/test_campaign.py; SITL runs: tests/e2e/test_campaign.py."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.analysis import failures as F
from groundstation.analysis import telemetry
from groundstation.analysis.simulate import fly, run_closed_loop
from groundstation.campaign import keys as K
from groundstation.campaign import store
from groundstation.campaign.command import tasks
from groundstation.campaign.runner import METRICS, run_task, scenario_of
from groundstation.campaign.spec import SpecError, parse_spec
from groundstation.errors import UsageError

BASE = """
scenario = "paper"
runs = 4
seed = 7
[override]
"run.duration" = 1.0
[vary]
"vehicle.m" = { uniform = [1.5, 2.5] }
"initial.r" = { normal = [[0.0, 0.0, 0.5], [0.1, 0.1, 0.05]] }
"controller.c1" = { choice = [0.2, 0.25, 0.3] }
[grid]
"controller.p" = [0.01, 0.05]
"""


def spec_of(text: str, tmp_path: Path = Path(".")):
    return parse_spec(tomllib.loads(text), "t.toml", tmp_path)


def test_a_good_spec_and_its_runs():
    s = spec_of(BASE)
    assert s.total == 8 and s.grid_points == 2 and s.runs == 4
    assert s.varied == ["vehicle.m", "initial.r", "controller.c1", "controller.p"]
    plans = [s.plan(r) for r in range(s.total)]
    # crossed: every grid point gets the same draws (draw r mod runs)
    for r in range(4):
        a, b = plans[r], plans[r + 4]
        assert a.seed == b.seed
        assert {k: a.values[k] for k in s.varied[:3]} == {k: b.values[k] for k in s.varied[:3]}
        assert (a.values["controller.p"], b.values["controller.p"]) == (0.01, 0.05)
    assert len({p.seed for p in plans[:4]}) == 4
    for p in plans:
        assert 1.5 <= p.values["vehicle.m"] <= 2.5
        assert p.values["controller.c1"] in (0.2, 0.25, 0.3)
        assert len(p.values["initial.r"]) == 3


def test_dotted_and_quoted_keys_are_the_same_spec():
    quoted = spec_of('scenario = "paper"\n[vary]\n"vehicle.m" = { uniform = [1.0, 2.0] }\n')
    dotted = spec_of('scenario = "paper"\n[vary]\nvehicle.m = { uniform = [1.0, 2.0] }\n')
    assert quoted.plan(0) == dotted.plan(0)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), run=st.integers(0, 10_000), lo=st.floats(0.5, 5.0),
       width=st.floats(0.0, 5.0))
def test_draws_depend_on_seed_and_run_alone(seed, run, lo, width):
    text = (f'scenario = "paper"\nruns = 10001\nseed = {seed}\n[vary]\n'
            f'"vehicle.m" = {{ uniform = [{lo!r}, {lo + width!r}] }}\n'
            '"controller.c2" = { loguniform = [0.1, 10.0] }\n')
    a, b = spec_of(text), spec_of(text)
    pa = a.plan(run)
    assert pa == b.plan(run)  # another process, another worker: the same draw
    assert lo <= pa.values["vehicle.m"] <= lo + width
    assert 0.1 <= pa.values["controller.c2"] <= 10.0


BAD = [
    ("runs = 4", "runs = 0", "runs"),
    ("seed = 7", "seed = -1", "seed"),
    ("runs = 4", "runs = 4\nmode = \"warp\"", "mode"),
    ("runs = 4", "runs = 4\nspeed = 3", "speed"),
    ("runs = 4", "runs = 4\ntransient = -1.0", "transient"),
    ('"vehicle.m" = { uniform = [1.5, 2.5] }', '"vehicle.mass" = { uniform = [1.5, 2.5] }',
     "vary.vehicle.mass"),
    ('"vehicle.m" = { uniform = [1.5, 2.5] }', '"vehicle.m" = { uniform = [2.5, 1.5] }',
     "vary.vehicle.m"),
    ('"vehicle.m" = { uniform = [1.5, 2.5] }', '"vehicle.m" = { uniform = [0.0, 2.5] }',
     "vary.vehicle.m"),  # outside the plant table's range
    ('"vehicle.m" = { uniform = [1.5, 2.5] }', '"vehicle.m" = { gauss = [1.5, 2.5] }',
     "vary.vehicle.m"),
    ('"vehicle.m" = { uniform = [1.5, 2.5] }', '"vehicle.m" = { uniform = [1.5] }',
     "vary.vehicle.m"),
    ('[[0.0, 0.0, 0.5], [0.1, 0.1, 0.05]]', '[[0.0, 0.0, 0.5], [0.1, -0.1, 0.05]]',
     "vary.initial.r"),
    ('[[0.0, 0.0, 0.5], [0.1, 0.1, 0.05]]', '[0.0, 0.1]', "vary.initial.r"),
    ("choice = [0.2, 0.25, 0.3]", "choice = []", "vary.controller.c1"),
    ("choice = [0.2, 0.25, 0.3]", "choice = [0.2, \"a\"]", "vary.controller.c1"),
    ('"controller.p" = [0.01, 0.05]', '"controller.p" = []', "grid.controller.p"),
    ('"controller.p" = [0.01, 0.05]', '"controller.p" = [0.01, -5.0]', "grid.controller.p"),
    ('"controller.p" = [0.01, 0.05]', '"vehicle.m" = [1.0, 2.0]', "grid.vehicle.m"),
    ('"controller.p" = [0.01, 0.05]', '"initial.r.2" = [1.0, 2.0]', "grid.initial.r.2"),
    ('"controller.p" = [0.01, 0.05]', '"path.x.terms.3.a" = [1.0, 2.0]', "grid.path.x.terms.3.a"),
    ('"run.duration" = 1.0', '"run.duration" = 0.0', "override.run.duration"),
    ('"run.duration" = 1.0', '"limits.thrust_max" = 5.0', "override"),  # the path's demand
    ('"run.duration" = 1.0', '"run.duration" = 1.0\n"initial.eta" = [0.0, 1.6, 0.0]',
     "override.initial.eta"),
    ('scenario = "paper"', 'scenario = "nope"', "scenario"),
]


@pytest.mark.parametrize(("old", "new", "field"), BAD)
def test_bad_specs_name_the_field(old, new, field):
    assert old in BASE
    with pytest.raises(SpecError) as e:
        spec_of(BASE.replace(old, new, 1))
    assert e.value.field == field, str(e.value)
    assert isinstance(e.value, UsageError)  # the CLI's exit 2


def test_a_relative_scenario_file_is_found_beside_the_spec(tmp_path, paper_toml):
    (tmp_path / "mine.toml").write_text(paper_toml.replace("m = 2.0", "m = 2.25"))
    s = spec_of('scenario = "mine.toml"\n', tmp_path)
    assert scenario_of(tasks(s, [0])[0]).plant.m == 2.25


def test_set_key_tables_lists_and_what_is_missing():
    doc = {"initial": {"r": [0.0, 0.0, 0.5]}, "path": {"x": {"terms": [{"f": "cos"}]}}}
    K.set_key(doc, "initial.r.2", 1.5)
    K.set_key(doc, "landing.speed", 0.3)
    K.set_key(doc, "path.x.terms.0.a", 2.0)
    assert doc["initial"]["r"] == [0.0, 0.0, 1.5] and doc["landing"] == {"speed": 0.3}
    assert doc["path"]["x"]["terms"][0] == {"f": "cos", "a": 2.0}
    with pytest.raises(ValueError, match="initial.v"):
        K.set_key(doc, "initial.v.1", 1.0)
    with pytest.raises(ValueError, match="path.x.terms.1"):
        K.set_key(doc, "path.x.terms.1.a", 1.0)
    assert K.columns("initial.r", [1.0, 2.0, 3.0]) == {"initial.r.0": 1.0, "initial.r.1": 2.0,
                                                       "initial.r.2": 3.0}
    for key in ("vehicle.m", "vehicle.J", "vehicle.J.1", "controller.J", "path.z.terms.0.f",
                "speed.mode", "initial.omega.2", "run.rate", "limits.tilt_max"):
        assert K.key_info(key) is not None, key
    assert K.key_info("vehicle.mass") is None


def test_failure_rules_on_rows():
    row = [0.0] * len(telemetry.COLUMNS)
    air = list(row)
    air[3] = 0.5
    ground = list(row)
    ground[0] = 0.2
    assert F.row_failure(0, ground) is None  # a flight may start on the ground
    assert F.row_failure(3, ground).startswith(F.GROUND)
    flip = list(air)
    flip[8] = -math.pi / 2
    assert F.row_failure(3, flip).startswith(F.DIVERGENCE)
    rows, why = F.truncate([air, air, ground, air])
    assert len(rows) == 3 and why.startswith(F.GROUND)
    assert F.truncate([air, air]) == ([air, air], None)


def test_fly_ends_at_ground_contact_and_keeps_the_rows_flown():
    """3.5 kg with the paper's m_hat(0) = 1.25 kg: the thrust cannot hold it, it drops from
    0.5 m onto the ground; the rows until then are run_closed_loop's."""
    s = spec_of('scenario = "paper"\n[override]\n"vehicle.m" = 3.5\n"run.duration" = 2.0\n')
    sc = scenario_of(tasks(s, [0])[0])
    f = fly(sc, sc.duration, sc.rate)
    full, _ = run_closed_loop(sc, sc.duration, sc.rate)
    assert f.failure.startswith(F.GROUND)
    assert f.rows[-1][3] == 0.0 and all(r[3] > 0.0 for r in f.rows[:-1])
    assert f.rows == full[: len(f.rows)] and len(f.rows) < len(full)


def test_a_run_row_is_the_flights_summary():
    s = spec_of(BASE)
    task = tasks(s, [5])[0]
    row = run_task(task)
    sc = scenario_of(task)
    rows, _ = run_closed_loop(sc, sc.duration, sc.rate)
    cols = {c: [r[i] for r in rows] for i, c in enumerate(telemetry.COLUMNS)}
    summ = telemetry.summary(cols, sc.plant.m, min(50.0, sc.duration / 4))
    assert row["ok"] and row["reason"] == ""
    assert {m: row[m] for m in METRICS} == {m: summ[m] for m in METRICS}
    assert row["vehicle.m"] == task.values["vehicle.m"] == sc.plant.m
    assert [row[f"initial.r.{i}"] for i in range(3)] == list(sc.initial[0:3])


def test_a_draw_the_schema_refuses_is_a_refusal_row():
    s = spec_of('scenario = "paper"\nruns = 3\n[vary]\n"initial.r" = { normal = '
                '[[0.0, 0.0, -5.0], [0.1, 0.1, 0.1]] }\n')
    row = run_task(tasks(s, [0])[0])
    assert not row["ok"] and row["reason"].startswith(F.REFUSAL)
    assert "initial.r[2]" in row["reason"] and math.isnan(row["pos_err_rms"])


def test_store_keeps_rows_drops_a_torn_line_and_refuses_another_campaign(tmp_path):
    ident = {"spec": {"runs": 2}, "scenario": {}}
    st_ = store.RowStore(tmp_path, ident)
    st_.append([{"run": 0, "x": 0.1 + 0.2, "y": float("nan")}])
    with open(tmp_path / store.ROWS, "ab") as f:
        f.write(b'{"run": 1, "x": 0.')  # killed while writing
    again = store.RowStore(tmp_path, ident)
    assert list(again.rows) == [0] and again.rows[0]["x"] == 0.1 + 0.2
    assert math.isnan(again.rows[0]["y"])
    assert (tmp_path / store.ROWS).read_bytes().endswith(b"}\n")
    store.check(tmp_path, ident)
    with pytest.raises(UsageError, match="another campaign"):
        store.check(tmp_path, {"spec": {"runs": 3}, "scenario": {}})
