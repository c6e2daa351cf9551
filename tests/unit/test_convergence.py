"""The discrete firmware loop converges to the continuous-time reference as the rate rises.

u and tau are held between samples (zero-order hold), so the loop is first order in dt: the
measured order of convergence must be close to 1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.analysis.reference import reference_trajectory
from groundstation.analysis.simulate import run_closed_loop
from sim_bridge.scenario import load_scenario


def _max_err(sc, ref, rate, duration, every_s):
    rows, _ = run_closed_loop(sc, duration, rate)
    a = np.array(rows)[:: int(round(rate * every_s))]
    pos = np.max(np.linalg.norm(a[:, 1:4] - ref[:, 0:3], axis=1))
    att = np.max(np.abs(a[:, 7:10] - ref[:, 6:9]))
    mhat = np.max(np.abs(a[:, 16] - 1.0 / ref[:, 12]))
    rho = np.max(np.abs(a[:, 13] - ref[:, 13]))
    return np.array([pos, att, mhat, rho])


def test_first_order_convergence_to_reference():
    sc = load_scenario("paper")
    T, every = 10.0, 0.1
    t = np.linspace(0.0, T, int(round(T / every)) + 1)
    ref = reference_trajectory(sc, t)
    errs = [_max_err(sc, ref, rate, T, every) for rate in (100.0, 200.0, 400.0, 800.0)]
    for coarse, fine in zip(errs, errs[1:]):
        order = np.log2(coarse / fine)
        assert np.all(order > 0.85) and np.all(order < 1.4), order  # first, not second
    assert errs[-1][0] < 5e-3  # 800 Hz: within 5 mm of the continuous loop over the transient


@pytest.mark.slow
def test_paper_run_agrees_with_reference_to_millimetres():
    """The full 200 s paper run at the default 500 Hz against solve_ivp at rtol 1e-10."""
    sc = load_scenario("paper")
    T = 200.0
    t = np.linspace(0.0, T, int(T * 10) + 1)
    ref = reference_trajectory(sc, t)
    rows, _ = run_closed_loop(sc, T, sc.rate)
    a = np.array(rows)[:: int(sc.rate / 10)]
    e = np.linalg.norm(a[:, 1:4] - ref[:, 0:3], axis=1)
    assert e.max() < 8e-3  # worst case, in the first seconds of the transient
    assert e[t >= 20.0].max() < 1e-3  # after it: sub-millimetre
    assert math.isclose(a[-1, 16], 1.0 / ref[-1, 12], rel_tol=1e-4)
