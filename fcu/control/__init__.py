"""The paper's control law as pure functions: no I/O, no clocks, no globals.

Layout: kinematics.py (R e3, H, H^-1), outer_loop.py (3.3, 3.5, 3.6, 3.10, 3.11, 4.11),
filters.py (3.15), inner_loop.py (3.14, 3.17, 3.20), controller.py (one fixed-rate step and the
continuous-time right-hand side). What it flies (r_d, v_s, psi_d) is a fcu.contracts.Reference,
built by the references of fcu.reference.
"""

from fcu.control.controller import (
    ControllerConfig,
    ControllerState,
    Evaluation,
    Gains,
    Measurement,
    advance,
    evaluate,
    initial_state,
    state_derivatives,
    step,
)
from fcu.control.outer_loop import Limits

__all__ = [
    "ControllerConfig", "ControllerState", "Evaluation", "Gains", "Limits", "Measurement",
    "advance", "evaluate", "initial_state", "state_derivatives", "step",
]
