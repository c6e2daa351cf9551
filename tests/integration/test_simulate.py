"""gcs simulate as a process: the CSV, the figures and the summary it writes. The closed loop in
process (determinism, the paper scenario's headline behaviour): tests/unit/test_simulate.py."""

from __future__ import annotations

import json

import numpy as np
import pytest

from groundstation.analysis.telemetry import COLUMNS, read_csv
from tests.harness.stack import run_gcs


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
