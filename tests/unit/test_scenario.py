"""Scenario files: the shipped paper scenario, and bad input refused with one clear error (by
the loader; by gcs simulate's command line: tests/integration/test_scenario.py)."""

from __future__ import annotations

import math

import pytest

from fcu import params as ptable
from fcu.modules.navigator.param_path import path_from_params
from sim_bridge.scenario import ScenarioError, builtin_names, load_scenario
from tests.harness.scenarios import BAD, write_scenario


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


@pytest.mark.parametrize("sub,field", BAD)
def test_bad_scenario_field_is_named(tmp_path, paper_toml, sub, field):
    old, new = sub
    assert old in paper_toml
    text = paper_toml.replace(old, new, 1)
    if field is None:  # the vanishing-tangent case: also flatten z
        text = text.replace('terms = [{ f = "atan", a = 2.0, b = 0.2, c = 0.0 }]', "terms = []")
        field = "path"
    with pytest.raises(ScenarioError) as ei:
        load_scenario(str(write_scenario(tmp_path, text)))
    assert ei.value.field == field


def test_vanishing_tangent_reason(tmp_path, paper_toml):
    text = paper_toml.replace('terms = [{ f = "sin", a = 2.0, b = 0.1, c = 0.0 }]', "terms = []")
    text = text.replace('terms = [{ f = "atan", a = 2.0, b = 0.2, c = 0.0 }]', "terms = []")
    with pytest.raises(ScenarioError, match=r"r_d\^rho.*divides"):
        load_scenario(str(write_scenario(tmp_path, text)))
    # the same path is fine when v_s is a rate of rho (nothing divides by |r_d^rho|)
    sc = load_scenario(str(write_scenario(tmp_path, text.replace('mode = "speed"',
                                                                 'mode = "rate"'))))
    assert sc.params["SPD_MODE"] == 0


def test_docs_parameter_table_is_current():
    from sim_bridge.plant import VEHICLE
    from sim_bridge.wind import WIND
    from tests.harness.stack import ROOT

    text = (ROOT / "docs" / "parameters.md").read_text()
    assert ptable.markdown_table() in text, "regenerate docs/parameters.md: gcs params --markdown"
    assert ptable.markdown_table(VEHICLE + WIND) in text, \
        "regenerate docs/parameters.md: gcs params --markdown --plant"


def test_a_rotors_vehicle_sets_motor_output_and_refuses_the_wrench(tmp_path, paper_toml):
    rotors = paper_toml.replace("m = 2.0", 'm = 2.0\nmodel = "rotors"\nc_d = [0.01, 0.01, 0.02]',
                                1)
    sc = load_scenario(str(write_scenario(tmp_path, rotors)))
    assert sc.vehicle.motors and sc.params["CA_OUT_MODE"] == ptable.OUTPUT_MODES["motors"]
    assert sc.vehicle.drag == (0.01, 0.01, 0.02)
    wrench = rotors.replace("[run]", '[allocation]\noutput = "wrench"\n\n[run]')
    with pytest.raises(ScenarioError) as ei:
        load_scenario(str(write_scenario(tmp_path, wrench)))
    assert ei.value.field == "allocation.output"
    windy = rotors.replace("[run]", "[wind]\nmean = [3.0, 0.0, 0.0]\nw20 = 3.0\nseed = 7\n\n"
                                    "[run]")
    sc = load_scenario(str(write_scenario(tmp_path, windy)))
    assert (sc.wind.mean, sc.wind.w20, sc.wind.seed) == ((3.0, 0.0, 0.0), 3.0, 7)


def test_allocation_rotors_set_the_ca_table(tmp_path, paper_toml):
    hexa = [(0.2, 0.1, 0.05), (-0.2, -0.1, 0.05), (0.0, -0.25, -0.05), (0.0, 0.25, -0.05),
            (-0.2, 0.1, 0.05), (0.2, -0.1, -0.05)]
    rows = ", ".join(f"{{ px = {x}, py = {y}, km = {k}, ct = 8.0 }}" for x, y, k in hexa)
    text = paper_toml.replace("[run]", f"[allocation]\nthr_mdl_fac = 0.3\nrotors = [{rows}]"
                                       "\n\n[run]")
    sc = load_scenario(str(write_scenario(tmp_path, text)))
    p = sc.params
    assert p["CA_ROTOR_COUNT"] == 6 and p["THR_MDL_FAC"] == 0.3 and p["CA_OUT_MODE"] == 0
    assert (p["CA_ROTOR5_PX"], p["CA_ROTOR5_PY"], p["CA_ROTOR5_KM"], p["CA_ROTOR5_CT"]) == (
        0.2, -0.1, -0.05, 8.0)
