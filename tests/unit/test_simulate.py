"""gcs simulate: outputs, and the paper scenario's headline behaviour."""

from __future__ import annotations

import json

import numpy as np
import pytest

from groundstation.analysis.simulate import run_closed_loop
from groundstation.analysis.telemetry import COLUMNS, read_csv, summary
from sim_bridge.scenario import load_scenario
from tests.conftest import run_gcs


def test_simulate_cli_writes_csv_figures_summary(tmp_path):
    out = tmp_path / "run"
    r = run_gcs("simulate", "paper", "--out", str(out), "--duration", "4")
    assert r.returncode == 0, r.stderr
    for name in ("telemetry.csv", "fig3.png", "fig4.png", "fig5.png", "fig6.png", "summary.json"):
        assert (out / name).stat().st_size > 0, name
        assert not list(out.glob(f".{name}.*")), "temporary files left behind"
    assert (out / "fig3.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    header = (out / "telemetry.csv").read_text().splitlines()[0]
    assert header == ",".join(COLUMNS)
    assert header == ("t,x,y,z,x_d,y_d,z_d,phi,theta,psi,phi_d,theta_d,psi_d,rho,rho_dot,v_s,"
                      "m_hat,u,tau_x,tau_y,tau_z")
    cols = read_csv(out / "telemetry.csv")
    t = np.array(cols["t"])
    assert np.all(np.diff(t) > 0)
    assert t[0] == 0.0 and t[-1] == pytest.approx(4.0)
    assert len(t) >= 100 * 4  # at least 100 rows per simulated second
    assert cols["m_hat"][0] == pytest.approx(1.25)  # 1 / k_hat(0)
    assert cols["z"][0] == 0.5 and cols["x_d"][0] == 1.0
    s = json.loads((out / "summary.json").read_text())
    assert s["rate_hz"] == 500.0 and s["rows"] == len(t)
    assert "final m_hat" in r.stdout and "real-time factor" in r.stdout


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
