"""The true vehicle's models (sim_bridge.model, sim_bridge.rotors, sim_bridge.wind): the rigid
path unchanged, the rotors' hover, lag, limits and torque signs against the firmware's
allocation, body drag, and the Dryden turbulence's intensities, correlation and seed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fcu.contracts import ZERO_WRENCH, ActuatorOutputs, Wrench
from fcu.control.allocation import allocate, make_mixer, quad_x
from sim_bridge.model import PlantModel, VehicleSpec
from sim_bridge.plant import PlantParams, ground_contact, make_state, rk4_step
from sim_bridge.rotors import RotorParams, derivatives, drag_force
from sim_bridge.wind import FT, WindField, WindSpec, dryden_low_altitude, second_order_gain

ROTORS = VehicleSpec(model="rotors")


def motors(*c: float) -> ActuatorOutputs:
    return ActuatorOutputs(0, ZERO_WRENCH, True, True, True, tuple(c))


def test_rigid_model_is_the_papers_integration_bit_for_bit():
    s0 = make_state(r=(0.1, -0.2, 1.0), v=(0.3, 0.0, -0.1), eta=(0.05, -0.02, 0.3),
                    omega=(0.1, 0.2, -0.1))
    w = Wrench(21.0, (0.001, -0.002, 0.0005))
    pm = PlantModel(VehicleSpec(), s0)
    out = ActuatorOutputs(0, w, True, True, True)
    s = s0
    for _ in range(50):
        s = ground_contact(rk4_step(s, w.u, w.tau, PlantParams.default(), 0.002))
        assert pm.step(out, 0.002) == s  # equal floats, not approximately


def test_rotors_hover_at_the_hover_command_and_start_spinning_in_the_air():
    pm = PlantModel(ROTORS, make_state(r=(0.0, 0.0, 1.0)))
    w_hover = ROTORS.rotors.hover_speed(2.0, 9.8)
    assert pm.rotor_speeds == (w_hover,) * 4
    c = w_hover / ROTORS.rotors.w_max
    for _ in range(500):
        pm.step(motors(c, c, c, c), 0.002)
    assert pm.state == pytest.approx(make_state(r=(0.0, 0.0, 1.0)), abs=1e-9)
    on_ground = PlantModel(ROTORS, make_state())
    assert on_ground.rotor_speeds == (0.0,) * 4


def test_motor_lag_is_first_order_with_tau_m_and_speed_is_limited():
    rp = RotorParams(tau_m=0.05, w_min=100.0, w_max=1000.0)
    spec = VehicleSpec(model="rotors", rotors=rp)
    pm = PlantModel(spec, make_state(r=(0.0, 0.0, 1.0)))
    w0 = pm.rotor_speeds[0]
    for _ in range(25):  # 0.05 s = one time constant
        pm.step(motors(1.0, 1.0, 1.0, 1.0), 0.002)
    assert pm.rotor_speeds[0] == pytest.approx(1000.0 - (1000.0 - w0) / math.e, rel=1e-6)
    assert rp.speed_commands((2.0, -1.0, 0.0, 0.5)) == (1000.0, 100.0, 100.0, 500.0)


def test_rotor_torques_match_the_firmwares_allocation():
    """The plant's rotors turn the commands of the firmware's default quad-X allocation back
    into the wrench it allocated (THR_MDL_FAC = 1: thrust as the square of the command)."""
    mixer = make_mixer(quad_x(0.17, 0.05, 15.0), 1.0)
    rp = RotorParams(d=0.17, k_eta=1.5e-5, k_m=7.5e-7, w_max=1000.0)
    want = (19.6, 0.02, -0.015, 0.004)
    a = allocate(mixer, want[0], want[1:])
    w = rp.speed_commands(a.commands)
    s = [0.0] * 12 + list(w)
    ds = derivatives(s, w, (0.0, 0.0, 0.0), 2.0, 9.8, (0.005, 0.006, 0.007), rp, (0.0,) * 3)
    assert ds[5] * 2.0 + 2.0 * 9.8 == pytest.approx(want[0])  # m (az + g) = u, level
    assert (ds[9] * 0.005, ds[10] * 0.006, ds[11] * 0.007) == pytest.approx(want[1:])
    assert ds[12:] == [0.0] * 4  # at the commanded speeds


def test_body_drag_opposes_the_airspeed_and_the_wind_pushes():
    assert drag_force((2.0, 0.0, 0.0), (0.1, 0.1, 0.1)) == pytest.approx((-0.4, 0.0, 0.0))
    dragged = VehicleSpec(drag=(0.1, 0.1, 0.1))
    pm = PlantModel(dragged, make_state(r=(0.0, 0.0, 1.0)), WindSpec(mean=(3.0, 0.0, 0.0)))
    hover = ActuatorOutputs(0, Wrench(2.0 * 9.8, (0.0, 0.0, 0.0)), True, True, True)
    for _ in range(50):
        pm.step(hover, 0.002)
    assert pm.state.vx > 0.0 and abs(pm.state.vy) < 1e-12  # the air drags it east
    assert pm.state.vx == pytest.approx(0.1 * 9.0 / 2.0 * 0.1, rel=0.02)  # c_d |a| a / m t


def test_dryden_intensities_and_scale_lengths_are_mil_f_8785c():
    d = dryden_low_altitude(15.0 * 0.5144, 50.0 * FT)  # light turbulence (15 kt) at 50 ft
    k = 0.177 + 0.000823 * 50.0
    assert d.sigma_w == pytest.approx(0.1 * 15.0 * 0.5144)
    assert d.sigma_u == d.sigma_v == pytest.approx(d.sigma_w / k ** 0.4)
    assert d.L_w == pytest.approx(50.0 * FT) and d.L_u == pytest.approx(50.0 / k ** 1.2 * FT)
    assert dryden_low_altitude(5.0, 0.5) == dryden_low_altitude(5.0, 10.0 * FT)  # the floor


@pytest.mark.parametrize("a", [0.5, 0.9, 0.999])
def test_second_order_gain_gives_unit_variance(a):
    g = second_order_gain(a)
    rng = np.random.default_rng(1)
    x1 = x2 = 0.0
    ys = []
    for n in rng.standard_normal(200_000):
        x1, x2 = a * x1 + g * n, a * x2 + (1.0 - a) * x1
        ys.append(math.sqrt(3.0) * x1 + (1.0 - math.sqrt(3.0)) * x2)
    assert np.var(ys[2000:]) == pytest.approx(1.0, rel=0.05 if a < 0.99 else 0.25)


def test_turbulence_has_its_sigmas_its_direction_and_its_seed():
    spec = WindSpec(mean=(0.0, 3.0, 0.0), w20=6.0, altitude=3.0, seed=11)
    f = WindField(spec, 0.01)
    samples = np.array([f.step() for _ in range(200_000)])  # 2000 s, many time constants
    d = f.dryden
    gust = samples - np.array(spec.mean)
    # longitudinal is north here (the mean wind's direction), lateral west, vertical up
    assert np.std(gust[:, 1]) == pytest.approx(d.sigma_u, rel=0.15)
    assert np.std(gust[:, 0]) == pytest.approx(d.sigma_v, rel=0.15)
    assert np.std(gust[:, 2]) == pytest.approx(d.sigma_w, rel=0.1)
    assert np.mean(samples[:, 1]) == pytest.approx(3.0, abs=0.3)
    # correlated over about T = L / V, not white
    lag = int(0.1 * d.L_w / 3.0 / 0.01)
    w = gust[:, 2]
    assert np.corrcoef(w[:-lag], w[lag:])[0, 1] > 0.5
    again = WindField(spec, 0.01)
    assert [again.step() for _ in range(5)] == [tuple(x) for x in samples[:5]]
    other = WindField(WindSpec(mean=(0.0, 3.0, 0.0), w20=6.0, altitude=3.0, seed=12), 0.01)
    assert other.step() != tuple(samples[0])
    assert all(type(x) is float for x in again.step())  # plain floats (repr in the CSV)
    calm = WindField(WindSpec(mean=(1.0, 2.0, 0.0)), 0.01)
    assert calm.step() == (1.0, 2.0, 0.0)  # no turbulence: the mean, every step
