"""docs/robustness.md: RotorPy's flight of rotorpy-quadx against the same scenario in this
project's rotor plant.

    gcs sitl rotorpy-quadx --out A          (RotorPy: A/rotorpy_state.csv, RotorPy's own state)
    gcs simulate docs/robustness/rotorpy-quadx-own.toml --out B      (this plant: B/telemetry.csv)
    python docs/robustness/compare_rotorpy.py A B

Prints RotorPy's largest distance to the flown path (the takeoff, then the firmware's mission
spline) and its
horizontal part over the mission (lift-off to lift-off + duration), and the largest distance
between the two simulators' positions, their times aligned at lift-off (z > 5 cm).
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

from fcu.modules.navigator.mission import build_plan
from groundstation.analysis.telemetry import read_csv
from sim_bridge.scenario import load_scenario


def main(rotorpy_dir: str, own_dir: str) -> None:
    sc = load_scenario("rotorpy-quadx")
    with open(Path(rotorpy_dir) / "rotorpy_state.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in rows])
    X = np.array([[float(r[k]) for k in ("x", "y", "z")] for r in rows])
    i0 = int(np.argmax(X[:, 2] > 0.05))
    mission = (t >= t[i0]) & (t <= t[i0] + sc.duration)
    plan = build_plan(sc.mission_items(), sc.params)
    # the flown path: the takeoff's vertical line from the ground, then the mission's spline
    spline = [plan.path.eval(r)[0] for r in np.linspace(0.0, plan.knots[-1], 3000)]
    climb = [(spline[0][0], spline[0][1], h) for h in np.linspace(0.0, spline[0][2], 300)]
    P = np.array(climb + spline)
    d = [np.min(np.linalg.norm(P - p, axis=1)) for p in X[mission]]
    dh = [np.min(np.linalg.norm(P[:, :2] - p[:2], axis=1)) for p in X[mission]]
    print(f"RotorPy: distance to the flown path max {max(d):.3f} m, horizontal max "
          f"{max(dh):.3f} m, over {sc.duration:g} s from lift-off")
    own = read_csv(Path(own_dir) / "telemetry.csv")
    to = np.array(own["t"])
    Y = np.column_stack([own["x"], own["y"], own["z"]])
    j0 = int(np.argmax(Y[:, 2] > 0.05))
    lag = (to[j0]) - (t[i0])
    ours = np.column_stack([np.interp(t[mission] + lag, to, Y[:, k]) for k in range(3)])
    ok = t[mission] + lag <= to[-1]
    gap = np.linalg.norm(ours[ok] - X[mission][ok], axis=1)
    print(f"RotorPy against this plant: position difference max {gap.max():.3f} m, rms "
          f"{np.sqrt(np.mean(gap ** 2)):.3f} m over {ok.sum()} RotorPy steps")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
