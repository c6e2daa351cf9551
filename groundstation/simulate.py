"""The closed loop in one process: the firmware's control step against the plant, no network.

This is what ``gcs simulate`` runs. Time is simulated: step k happens at t_k = k / rate; the
controller evaluates at t_k, its (u, tau) are held while the plant advances to t_(k+1).
"""

from __future__ import annotations

from collections.abc import Callable

from fcu.control import Measurement, advance, evaluate, initial_state
from fcu.params import controller_config
from groundstation.scenario import Scenario
from sim_bridge.plant import rk4_step

Row = tuple[float, ...]


def run_closed_loop(sc: Scenario, duration: float, rate: float, substeps: int = 1,
                    progress: Callable[[int, int], None] | None = None) -> tuple[list[Row], int]:
    """Fly the scenario for ``duration`` [s] at ``rate`` [Hz]; return (telemetry rows, the OR
    of every step's saturation flags). Rows follow groundstation.telemetry.COLUMNS, one per
    step including t = duration."""
    cfg = controller_config(sc.params)
    st = initial_state(sc.params["MAN_KHAT0"], sc.params["MAN_RHO0"])
    s = sc.initial
    n = int(round(duration * rate))
    dt = 1.0 / rate
    rows: list[Row] = []
    sat_all = 0
    every = max(1, n // 200)
    for k in range(n + 1):
        t = k / rate
        ev = evaluate(cfg, st, Measurement(s[0:3], s[3:6], s[6:9], s[9:12]), t)
        sat_all |= ev.sat
        rd, tau = ev.r_d, ev.tau
        rows.append((t, s[0], s[1], s[2], rd[0], rd[1], rd[2], s[6], s[7], s[8], ev.phi_d,
                     ev.theta_d, ev.psi_d, st.rho, ev.rho_dot, ev.v_s, 1.0 / st.k_hat, ev.u,
                     tau[0], tau[1], tau[2]))
        if k == n:
            break
        st = advance(cfg, st, ev, dt)
        s = rk4_step(s, ev.u, tau, sc.plant, dt, substeps)
        if progress is not None and k % every == 0:
            progress(k, n)
    if progress is not None:
        progress(n, n)
    return rows, sat_all
