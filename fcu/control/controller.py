"""The cascaded controller as one fixed-rate step, plus its continuous-time right-hand side.

``evaluate`` computes, from the reference (fcu.contracts.Reference), the measured state and the
controller state at time t, everything the paper's laws define at that instant: thrust u and
torque tau (held by the firmware until the next step), the logged signals, and the inputs that
drive the controller's own states. ``advance`` then moves every controller state (k_hat, rho,
w_s and the four filter vectors) on by dt; ``state_derivatives`` gives the same dynamics in
continuous time for the reference integration (groundstation.analysis.reference), so the
discrete and continuous loops share one implementation of every law.

Discretization (``advance``): each controller state equation is linear in its own state once the
sampled signals are held over the step (zero-order hold), so it is advanced exactly:
  - filters (3.15): exact solution of the double lag (fcu.control.filters.filter_step);
  - k_hat (3.11): exponential approach to the held drive v~' u R e3, then projection;
  - w_s (4.11) and rho (rho' = v_s - w_s): exact solution with grad and v_s held.
This is unconditionally stable for any kappa dt (the filters are the stiffest part), costs one
exp per equation, and is exact when the inputs really are constant. The closed loop is first
order in dt against the continuous reference anyway, because u and tau are held between samples;
tests/unit/test_convergence.py measures that order.

Floats or arrays: every function takes the array namespace ``xp`` (fcu.xp, default SCALAR:
Python floats, the firmware's path); with ARRAY the same source steps a batch of vehicles whose
states, gains and limits are numpy arrays over the batch (groundstation.analysis.batch).

Frames: world ENU, body FLU, SI units, radians.
"""

from __future__ import annotations

from dataclasses import dataclass

from fcu.contracts import ZERO3, Measurement, Reference, Vec3, Wrench
from fcu.control.filters import filter_derivatives, filter_output_rate, filter_step
from fcu.control.inner_loop import attitude_error, torque, virtual_rate
from fcu.control.kinematics import thrust_axis
from fcu.control.outer_loop import (
    SAT_KHAT,
    SAT_THETA,
    Limits,
    attitude_planner,
    k_hat_rate_projected,
    k_hat_step,
    outer_terms,
    path_step,
    w_s_rate,
)
from fcu.xp import SCALAR, Namespace

__all__ = ["ControllerConfig", "ControllerState", "Evaluation", "Gains", "Measurement",
           "advance", "evaluate", "initial_state", "state_derivatives", "step"]


@dataclass(frozen=True, slots=True)
class Gains:
    """Design constants of Sections 3-4 (from the parameter table: MAN_C1 ... MAN_KAPPA3)."""

    c1: float
    c2: float
    c3: float
    c4: float
    d1: float
    lam: float
    gamma: float
    p: float
    kappa2: float
    kappa3: float


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """The controller's constants: gains, guards, and its model of the vehicle (J [kg m^2]
    diagonal, g [m/s^2]); the mass is not in it, it is estimated as 1/k_hat. Built from the
    parameter table by fcu.modules.controller.config_from_params. What to fly is not in it
    either: that is the Reference each call is given."""

    gains: Gains
    limits: Limits
    J: Vec3
    g: float


@dataclass(frozen=True, slots=True)
class ControllerState:
    """The controller's dynamic states: k_hat [1/kg], rho [-], w_s [1/s] and the filters."""

    k_hat: float
    rho: float = 0.0
    w_s: float = 0.0
    zeta21: Vec3 = ZERO3
    zeta22: Vec3 = ZERO3
    zeta31: Vec3 = ZERO3
    zeta32: Vec3 = ZERO3


@dataclass(frozen=True, slots=True)
class Evaluation:
    """The controller's outputs and internal signals at one instant."""

    u: float  # thrust [N]
    tau: Vec3  # body torque [N m], FLU
    r_d: Vec3  # r_d(rho) [m], ENU
    phi_d: float  # planner output (3.3) [rad]
    theta_d: float  # planner output (3.3) [rad]
    psi_d: float  # yaw reference [rad]
    v_s: float  # speed assignment v_s(rho, t) [1/s]
    rho_dot: float  # v_s - w_s [1/s]
    k_drive: float  # v~' u R e3, drives k_hat in (3.11)
    grad: float  # gradient term of (4.11)
    alpha2: Vec3  # (phi_d, theta_d, psi_d), input of filter 2
    alpha3: Vec3  # virtual body rate (3.17), input of filter 3
    r_err: Vec3  # r~ (3.5)
    eta_err: Vec3  # eta - alpha_2d (3.14)
    sat: int  # saturation flags (fcu.control.outer_loop.SAT_*)

    @property
    def wrench(self) -> Wrench:
        """The output (u, tau) as the contract the plant link takes."""
        return Wrench(self.u, self.tau)


def initial_state(k_hat0: float, rho0: float = 0.0) -> ControllerState:
    """The paper's initial controller state: given k_hat and rho, w_s = 0 and all zeta = 0."""
    return ControllerState(k_hat=k_hat0, rho=rho0)


def evaluate(cfg: ControllerConfig, ref: Reference, st: ControllerState, m: Measurement,
             t: float, xp: Namespace = SCALAR) -> Evaluation:
    """Evaluate every law at time t [s] (the maneuver started at t = 0) for the reference."""
    G = cfg.gains
    lim = cfg.limits
    rd, rd1, rd2, vs, vs_rho, vs_t, psi_d = ref.eval(st.rho, t)
    ot = outer_terms(m.r, m.v, rd, rd1, rd2, vs, vs_rho, vs_t, G.c1, G.c2)
    phi, theta, psi = m.eta
    u, phi_d, theta_d, sat = attitude_planner(ot.mu_d, psi, st.k_hat, cfg.g, lim, xp)
    # (3.11) drive: v~' u R(eta) e3 with the measured attitude
    b3 = thrust_axis(phi, theta, psi, xp)
    vw = ot.v_err
    k_drive = u * (vw[0] * b3[0] + vw[1] * b3[1] + vw[2] * b3[2])
    # Assumption 3 guard: H(eta) is evaluated at |theta| <= theta_max
    th, f_theta = xp.guard(theta, -lim.theta_max, lim.theta_max, SAT_THETA)
    # (3.14)-(3.17): attitude error against the filtered reference, virtual rate alpha_3
    eta_err = attitude_error(m.eta, st.zeta21)
    a2d_dot = filter_output_rate(G.kappa2, st.zeta21, st.zeta22)
    alpha3 = virtual_rate(phi, th, eta_err, a2d_dot, G.c3, xp)
    # (3.20): torque from the filtered rate reference alpha_3d = zeta_31 and its rate
    a3d_dot = filter_output_rate(G.kappa3, st.zeta31, st.zeta32)
    tau = torque(phi, th, m.omega, eta_err, st.zeta31, a3d_dot, cfg.J, G.c4, xp)
    sat = sat | f_theta | ((st.k_hat <= lim.k_hat_min) | (st.k_hat >= lim.k_hat_max)) * SAT_KHAT
    # positional, in the field order (u, tau, r_d, phi_d, theta_d, psi_d, v_s, rho_dot, k_drive,
    # grad, alpha2, alpha3, r_err, eta_err, sat): a quarter of keyword arguments' cost
    return Evaluation(u, tau, rd, phi_d, theta_d, psi_d, vs, vs - st.w_s, k_drive, ot.grad,
                      (phi_d, theta_d, psi_d), alpha3, ot.r_err, eta_err, sat)


def advance(cfg: ControllerConfig, st: ControllerState, ev: Evaluation, dt: float,
            xp: Namespace = SCALAR) -> ControllerState:
    """Advance every controller state by dt [s] with the signals of ``ev`` held (see module doc)."""
    G = cfg.gains
    k_hat, _ = k_hat_step(G.p, ev.k_drive, st.k_hat, dt, cfg.limits, xp)
    w_s, rho = path_step(G.lam, G.gamma, G.d1, ev.grad, st.w_s, ev.v_s, st.rho, dt, xp)
    z21, z22 = filter_step(G.kappa2, st.zeta21, st.zeta22, ev.alpha2, dt, xp)
    z31, z32 = filter_step(G.kappa3, st.zeta31, st.zeta32, ev.alpha3, dt, xp)
    return ControllerState(k_hat, rho, w_s, z21, z22, z31, z32)


def step(cfg: ControllerConfig, ref: Reference, st: ControllerState, m: Measurement, t: float,
         dt: float, xp: Namespace = SCALAR) -> tuple[ControllerState, Evaluation]:
    """One fixed-rate firmware step: evaluate at t, then advance the states to t + dt."""
    ev = evaluate(cfg, ref, st, m, t, xp)
    return advance(cfg, st, ev, dt, xp), ev


def state_derivatives(cfg: ControllerConfig, st: ControllerState,
                      ev: Evaluation) -> tuple[float, float, float, Vec3, Vec3, Vec3, Vec3]:
    """Continuous-time d/dt of (k_hat, rho, w_s, zeta21, zeta22, zeta31, zeta32)."""
    G = cfg.gains
    dk = k_hat_rate_projected(G.p, ev.k_drive, st.k_hat, cfg.limits)  # (3.11)
    dw = w_s_rate(G.lam, G.gamma, G.d1, ev.grad, st.w_s)  # (4.11)
    drho = ev.v_s - st.w_s  # (3.5)
    d21, d22 = filter_derivatives(G.kappa2, st.zeta21, st.zeta22, ev.alpha2)  # (3.15)
    d31, d32 = filter_derivatives(G.kappa3, st.zeta31, st.zeta32, ev.alpha3)  # (3.15)
    return dk, drho, dw, d21, d22, d31, d32
