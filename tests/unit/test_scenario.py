"""Scenario files: the shipped paper scenario, and bad input refused with one clear error."""

from __future__ import annotations

import math
import re

import pytest

from fcu import params as ptable
from fcu.modules.navigator.param_path import path_from_params
from sim_bridge.scenario import ScenarioError, builtin_names, load_scenario
from tests.conftest import run_gcs


def test_paper_scenario_matches_section5():
    sc = load_scenario("paper")
    p = sc.params
    assert "paper" in builtin_names()
    assert (sc.plant.m, sc.plant.g, sc.plant.J) == (2.0, 9.8, (0.005, 0.005, 0.005))
    assert sc.initial == (0.0, 0.0, 0.5) + (0.0,) * 9
    assert (p["MAN_C1"], p["MAN_C2"], p["MAN_C3"], p["MAN_C4"], p["MAN_D1"]) == (
        0.25, 0.8, 0.6, 0.4, 5.0)
    assert (p["MAN_LAMBDA"], p["MAN_GAMMA"], p["MAN_P"]) == (0.5, 0.4, 0.05)
    assert (p["MAN_KAPPA2"], p["MAN_KAPPA3"], p["MAN_KHAT0"], p["MAN_RHO0"]) == (
        20.0, 20.0, 0.8, 0.0)
    assert (p["SPD_MODE"], p["SPD_AMP"], p["SPD_OMEGA"]) == (1, 0.2, 0.05)
    assert (p["YAW_AMP"], p["YAW_OMEGA"], p["YAW_BIAS"]) == (0.1, 0.1, 0.0)
    path = path_from_params(p)
    from fcu.reference.path import path_eval

    for rho in (-7.0, 0.0, 3.3, 40.0):
        rd, _, _ = path_eval(path, rho)
        assert rd == pytest.approx((math.cos(0.1 * rho), 2 * math.sin(0.1 * rho),
                                    1 + 2 * math.atan(0.2 * rho)), abs=1e-15)


def test_param_table_is_sound():
    for p in ptable.PARAMS:
        assert len(p.name) <= 16
        assert p.lo <= p.default <= p.hi, p.name
        assert p.check(p.default) is None
    assert ptable.validate(ptable.defaults()) == []
    md = ptable.markdown_table()
    assert md.count("\n") == len(ptable.PARAMS) + 2


def _write(tmp_path, text):
    f = tmp_path / "s.toml"
    f.write_text(text)
    return f


BAD = [
    # (substitution in paper.toml, field named in the error)
    (("c1 = 0.25", "c1 = 0.25\nc9 = 1.0"), "controller.c9"),
    (("[run]", "[rnu]"), "rnu"),
    (("m = 2.0", "m = nan"), "vehicle.m"),
    (("m = 2.0", "m = -2.0"), "vehicle.m"),
    (("J = [0.005, 0.005, 0.005]\n\n[initial]", "J = [0.005, -0.005, 0.005]\n\n[initial]"),
     "vehicle.J[1]"),
    (("c2 = 0.8", "c2 = -0.8"), "controller.c2"),
    (("kappa2 = 20.0", "kappa2 = inf"), "controller.kappa2"),
    (("p = 0.05", "p = \"fast\""), "controller.p"),
    (("mode = \"speed\"", "mode = \"warp\""), "speed.mode"),
    (("f = \"atan\"", "f = \"sqrt\""), "path.z.terms[0].f"),
    (("k_hat0 = 0.8", "k_hat0 = 0.0"), "controller.k_hat0"),
    # r_d^rho vanishes: x = cos(rho) alone has zero tangent at rho = 0 (y, z constant)
    (("terms = [{ f = \"sin\", a = 2.0, b = 0.1, c = 0.0 }]", "terms = []"), None),
]


@pytest.mark.parametrize("sub,field", BAD)
def test_bad_scenario_field_is_named(tmp_path, paper_toml, sub, field):
    old, new = sub
    assert old in paper_toml
    text = paper_toml.replace(old, new, 1)
    if field is None:  # the vanishing-tangent case: also flatten z
        text = text.replace('terms = [{ f = "atan", a = 2.0, b = 0.2, c = 0.0 }]', "terms = []")
        field = "path"
    with pytest.raises(ScenarioError) as ei:
        load_scenario(str(_write(tmp_path, text)))
    assert ei.value.field == field


def test_vanishing_tangent_reason(tmp_path, paper_toml):
    text = paper_toml.replace('terms = [{ f = "sin", a = 2.0, b = 0.1, c = 0.0 }]', "terms = []")
    text = text.replace('terms = [{ f = "atan", a = 2.0, b = 0.2, c = 0.0 }]', "terms = []")
    with pytest.raises(ScenarioError, match=r"r_d\^rho.*divides"):
        load_scenario(str(_write(tmp_path, text)))
    # the same path is fine when v_s is a rate of rho (nothing divides by |r_d^rho|)
    sc = load_scenario(str(_write(tmp_path, text.replace('mode = "speed"', 'mode = "rate"'))))
    assert sc.params["SPD_MODE"] == 0


@pytest.mark.parametrize("sub,field", [BAD[0], BAD[3], BAD[5], BAD[-1]])
def test_cli_bad_scenario_exit2_one_line_no_output(tmp_path, paper_toml, sub, field):
    old, new = sub
    text = paper_toml.replace(old, new, 1)
    if field is None:
        text = text.replace('terms = [{ f = "atan", a = 2.0, b = 0.2, c = 0.0 }]', "terms = []")
        field = "path"
    f = _write(tmp_path, text)
    out = tmp_path / "out"
    r = run_gcs("simulate", str(f), "--out", str(out), "--duration", "1")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert re.search(rf"\b{re.escape(field)}\b", lines[0]), lines[0]
    assert not out.exists()
    assert r.stdout == ""


def test_cli_unknown_scenario_and_bad_options(tmp_path):
    out = tmp_path / "out"
    r = run_gcs("simulate", "no-such-scenario", "--out", str(out))
    assert r.returncode == 2 and "no-such-scenario" in r.stderr and not out.exists()
    r = run_gcs("simulate", "paper", "--out", str(out), "--rate", "-5")
    assert r.returncode == 2 and "--rate" in r.stderr and not out.exists()
    r = run_gcs("simulate", "paper", "--out", str(out), "--duration", "nan")
    assert r.returncode == 2 and "--duration" in r.stderr and not out.exists()
    r = run_gcs("simulate", "paper", "--out", str(out), "--duration", "0.001", "--rate", "100")
    assert r.returncode == 2 and "less than one step" in r.stderr and not out.exists()
    bad = tmp_path / "broken.toml"
    bad.write_text("[vehicle\nm = 2")
    r = run_gcs("simulate", str(bad), "--out", str(out))
    assert r.returncode == 2 and "TOML" in r.stderr and not out.exists()


def test_docs_parameter_table_is_current():
    from tests.conftest import ROOT

    text = (ROOT / "docs" / "parameters.md").read_text()
    assert ptable.markdown_table() in text, "regenerate docs/parameters.md: gcs params --markdown"
