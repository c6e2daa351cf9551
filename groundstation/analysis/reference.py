"""The continuous-time reference: the whole closed loop integrated by scipy's solve_ivp.

Plant (2.1), controller laws, both double dynamic filters (3.15), the adaptive law (3.11) and
the filter-gradient update (4.11) form one 27-dimensional ODE, integrated at tight tolerance
with no sampling and no hold. It shares every law with the firmware (fcu.control), so it checks
the discretization, not a second transcription of the paper; tests compare it with the discrete
loop and measure the order of convergence.

State layout: plant (x, y, z, vx, vy, vz, phi, theta, psi, p, q, r), then
k_hat, rho, w_s, zeta21 (3), zeta22 (3), zeta31 (3), zeta32 (3).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from fcu.control import ControllerState, Measurement, evaluate, state_derivatives
from fcu.modules.controller import config_from_params
from fcu.modules.navigator.param_path import param_reference
from sim_bridge.plant import derivatives as plant_derivatives
from sim_bridge.scenario import Scenario


def _unpack(y) -> tuple[tuple[float, ...], ControllerState]:
    y = [float(e) for e in y]
    s = tuple(y[0:12])
    c = ControllerState(y[12], y[13], y[14], tuple(y[15:18]), tuple(y[18:21]),
                        tuple(y[21:24]), tuple(y[24:27]))
    return s, c


def reference_trajectory(sc: Scenario, t_eval: np.ndarray, rtol: float = 1e-10,
                         atol: float = 1e-12, method: str = "DOP853") -> np.ndarray:
    """Integrate the continuous closed loop; return the 27 states at ``t_eval`` (rows)."""
    cfg = config_from_params(sc.params)
    ref = param_reference(sc.params)
    p = sc.plant

    def rhs(t: float, y: np.ndarray) -> list[float]:
        s, c = _unpack(y)
        ev = evaluate(cfg, ref, c, Measurement(s[0:3], s[3:6], s[6:9], s[9:12]), t)
        ds = plant_derivatives(s, ev.u, ev.tau, p)
        dk, drho, dw, d21, d22, d31, d32 = state_derivatives(cfg, c, ev)
        return [*ds, dk, drho, dw, *d21, *d22, *d31, *d32]

    y0 = [*sc.initial, sc.params["MAN_KHAT0"], sc.params["MAN_RHO0"], 0.0] + [0.0] * 12
    sol = solve_ivp(rhs, (float(t_eval[0]), float(t_eval[-1])), y0, method=method,
                    t_eval=t_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    return sol.y.T
