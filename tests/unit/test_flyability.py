"""The flyability check of a parameter-defined path (fcu.reference.flyability, fcu.params
.path_flyability): feed-forward tilt, thrust and f_z demand against the limits, checked against
closed forms; applied by the start command (FirmwareCore: the reason) and by the scenario loader.
The paper scenario and the square are accepted. The start command of the firmware process
(COMMAND_ACK DENIED with the reason): tests/e2e/test_flyability.py."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fcu.modules.core import FirmwareCore
from fcu.modules.navigator.param_path import (
    path_flyability,
    path_from_params,
    speed_from_params,
)
from fcu.reference.flyability import flyability_problem, worst_demand
from fcu.reference.path import Axis, Path, Term
from fcu.reference.profiles import SpeedProfile
from sim_bridge.scenario import ScenarioError, load_scenario

G = 9.8


def circle(R: float, z: float = 1.0) -> Path:
    """A horizontal circle of radius R [m], rho in radians of arc (|r_d^rho| = R)."""
    return Path(Axis(0.0, (Term("cos", R, 1.0),)), Axis(0.0, (Term("sin", R, 1.0),)),
                Axis(z))


@settings(max_examples=60, deadline=None)
@given(R=st.floats(0.2, 50.0), s=st.floats(0.05, 8.0), m=st.floats(0.2, 10.0))
def test_circle_at_constant_speed_matches_the_closed_form(R, s, m):
    """Speed mode, constant s: a = s^2 / R towards the centre, so tilt = atan(s^2 / (R g)) and
    u = m sqrt(g^2 + (s^2 / R)^2)."""
    d = worst_demand(circle(R), SpeedProfile("speed", bias=s), -10.0, 10.0, G, m)
    a = s * s / R
    assert d.tilt == pytest.approx(math.atan2(a, G), rel=1e-9)
    assert d.thrust == pytest.approx(m * math.hypot(G, a), rel=1e-9)
    assert d.fz_min == pytest.approx(G, abs=1e-9)
    tilt_max = math.atan2(a, G)
    assert flyability_problem(circle(R), SpeedProfile("speed", bias=s), -10.0, 10.0, G, m,
                              tilt_max * 1.001, 1e6, 0.5) is None
    why = flyability_problem(circle(R), SpeedProfile("speed", bias=s), -10.0, 10.0, G, m,
                             tilt_max * 0.999, 1e6, 0.5)
    assert why is not None and "LIM_TILT" in why


@settings(max_examples=40, deadline=None)
@given(k=st.floats(0.1, 5.0), amp=st.floats(0.01, 3.0), omega=st.floats(0.01, 3.0))
def test_climb_with_a_sinusoidal_rate_matches_the_closed_form(k, amp, omega):
    """Rate mode, a vertical line z = k rho, v_s = amp sin(omega t): a_z = k amp omega
    cos(omega t), so f_z ranges over g -+ k amp omega (sampled over one period)."""
    path = Path(Axis(0.0), Axis(0.0), Axis(1.0, (Term("lin", k, 1.0),)))
    d = worst_demand(path, SpeedProfile("rate", amp=amp, omega=omega), -5.0, 5.0, G, 2.0)
    peak = k * amp * omega
    assert d.fz_min == pytest.approx(G - peak, rel=1e-9)  # t = 0 is one of the samples
    assert d.thrust == pytest.approx(2.0 * (G + peak), rel=1e-9)
    assert d.tilt == pytest.approx(0.0 if G - peak > 0 else math.pi, abs=1e-9)


def test_the_reason_names_the_limit_the_demand_and_where():
    path = Path(Axis(0.0), Axis(0.0), Axis(1.0, (Term("lin", 1.0, 1.0),)))
    fall = flyability_problem(path, SpeedProfile("rate", amp=10.0, omega=1.0), -5, 5, G, 2.0,
                              math.radians(60), 1e6, 0.5)
    assert fall is not None and "LIM_FZ_MIN" in fall and "rho =" in fall and "t =" in fall
    heavy = flyability_problem(circle(1.0), SpeedProfile("speed", bias=1.0), -5, 5, G, 2.0,
                               math.radians(60), 15.0, 0.5)
    assert heavy is not None and "LIM_THR_MAX = 15 N" in heavy and "2 kg" in heavy


def test_paper_and_square_are_accepted_and_the_paper_demand_is_small():
    paper = load_scenario("paper").params
    assert path_flyability(paper) is None
    d = worst_demand(path_from_params(paper), speed_from_params(paper), -200.0, 200.0,
                     paper["MAN_G"],
                     1.0 / paper["MAN_KHAT0"])
    assert math.degrees(d.tilt) < 1.0 and d.thrust < 12.3 and d.fz_min > 9.7
    square = load_scenario("square")  # a mission: its PTH_ path is not flown, but is fine too
    assert square.waypoints and path_flyability(square.params) is None


def test_start_refuses_an_unflyable_parameter_path():
    texts: list[str] = []
    core = FirmwareCore({"SPD_AMP": 3.0}, notify=texts.append)
    assert core.arm() is None
    reason = core.start()
    assert reason and reason.startswith("start refused: the path needs a tilt of")
    assert "LIM_TILT" in reason and not core.running
    core.set_params({**core.values, "SPD_AMP": 0.2})
    assert core.start() is None and core.running


def test_scenario_with_an_unflyable_path_is_refused(tmp_path, paper_toml):
    f = tmp_path / "fast.toml"
    f.write_text(paper_toml.replace("amp = 0.2", "amp = 3.0", 1))
    with pytest.raises(ScenarioError) as ei:
        load_scenario(str(f))
    assert ei.value.field == "path" and "LIM_TILT" in str(ei.value)
