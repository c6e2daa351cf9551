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
