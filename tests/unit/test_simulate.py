"""gcs simulate's closed loop in process: deterministic, and the paper scenario's headline
behaviour. The command line's outputs: tests/integration/test_simulate.py."""

from __future__ import annotations

import pytest

from groundstation.analysis.simulate import run_closed_loop
from groundstation.analysis.telemetry import COLUMNS, summary
from sim_bridge.scenario import load_scenario


def test_simulate_is_deterministic():
    sc = load_scenario("paper")
    a, _ = run_closed_loop(sc, 1.0, 500.0)
    b, _ = run_closed_loop(sc, 1.0, 500.0)
    assert a == b


@pytest.mark.slow
def test_paper_headline_behaviour():
    """Section 5: m_hat approaches m, the position error becomes small, rho_dot follows v_s,
    and the paper's run touches none of the firmware guards."""
    sc = load_scenario("paper")
    rows, sat = run_closed_loop(sc, 200.0, 500.0)
    assert sat == 0, f"guards active in the paper run: flags {sat}"
    cols = {c: [r[i] for r in rows] for i, c in enumerate(COLUMNS)}
    s = summary(cols, 2.0, 50.0)
    # sigma-modification bias (docs/results.md): m_hat settles near 2.025, |r~| near 0.1 m
    assert abs(s["m_hat_final"] - 2.0) < 0.05
    assert s["pos_err_max"] < 0.11
    assert s["speed_err_max"] < 0.02
    assert s["att_err_max"] < 0.005
    m0 = abs(cols["m_hat"][0] - 2.0)
    assert m0 > 0.7  # it starts far away (k_hat(0) = 0.8, m_hat = 1.25) and earns the mass


def test_a_mission_from_the_ground_takes_off_first_as_in_sitl():
    """A scenario on the ground with a mission: simulate's start knows where the vehicle is (as
    the firmware in SITL does, which has the plant's state before the start), so the mission
    takes off straight up first instead of jumping to its first waypoint."""
    from tests.harness.stack import ROOT
    sc = load_scenario(str(ROOT / "docs" / "robustness" / "rotorpy-quadx-own.toml"))
    rows, _ = run_closed_loop(sc, 6.0, sc.rate)
    col = {c: i for i, c in enumerate(COLUMNS)}
    assert rows[0][col["z_d"]] == pytest.approx(0.0, abs=1e-9)  # r_d starts on the ground
    climb = [r for r in rows if r[col["z_d"]] < 1.3]
    assert all(abs(r[col["x_d"]]) < 1e-9 and abs(r[col["y_d"]]) < 1e-9 for r in climb)
    assert max(r[col["z"]] for r in rows) > 1.2
