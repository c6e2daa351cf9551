"""The paper's controller on motors, drag and wind in this project's plant, through the whole
stack in lockstep (gcs sitl: fcu sending motor commands from its control allocation on the
native link, sim-bridge integrating four lagged rotors, body drag and a seeded Dryden wind).

Bounds, measured with the commands of docs/robustness.md (``gcs sitl paper-rotors --duration
60``, ``gcs sitl hover-wind --duration 60``):

* paper-rotors: position error after 15 s at most 0.101 m (rms 0.098 m), nearly all of it the
  sigma-modification offset g / (c1 g^2 m^2 + 1 + c1 c2) = 0.101 m of the paper's vehicle;
  the test allows 0.12 m, attitude error 0.005 rad, m_hat within 3 % of 2 kg;
* hover-wind: position error at most 0.139 m; the 3 m/s wind pushes the vehicle 0.063 m
  downwind on average (it has no integral action); the test allows 0.17 m and asks the drift
  to be there, between 0.03 and 0.10 m.
"""

from __future__ import annotations

import json

import numpy as np

from groundstation.analysis.telemetry import read_csv
from tests.harness.stack import counters, free_ports, last_line, port_args, run_gcs


def sitl(tmp_path, scenario: str, duration: str) -> tuple[dict, dict, str, str]:
    ports = free_ports(3)
    out = tmp_path / scenario
    r = run_gcs("sitl", scenario, "--out", str(out), "--duration", duration, *port_args(ports),
                timeout=200)
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((out / "summary.json").read_text())
    return (summary, read_csv(out / "telemetry.csv"), last_line(out / "sim-bridge.log"),
            last_line(out / "fcu.log"))


def test_the_papers_path_on_lagged_rotors_with_drag_and_wind(tmp_path):
    s, cols, bridge, fcu = sitl(tmp_path, "paper-rotors", "60")
    assert s["pos_err_max"] < 0.12 and s["att_err_max"] < 0.005, s
    assert abs(s["m_hat_final"] - 2.0) < 0.06, s
    assert counters(bridge)["wrong_outputs"] == 0  # the firmware sent motor commands throughout
    assert "saturations: none" in fcu, fcu
    u = np.array(cols["u"])
    assert np.all(u < 60.0)  # inside the four rotors' 4 x 15 N


def test_a_hover_in_a_3_m_s_wind(tmp_path):
    s, cols, bridge, _ = sitl(tmp_path, "hover-wind", "40")
    assert s["pos_err_max"] < 0.17, s
    t = np.array(cols["t"])
    drift = (np.array(cols["x"]) - np.array(cols["x_d"]))[t >= s["transient"]]
    assert 0.03 < drift.mean() < 0.10, drift.mean()  # downwind: the air moves east (+x)
    assert drift.std() > 0.002  # the turbulence moves it about
    assert counters(bridge)["wrong_outputs"] == 0
