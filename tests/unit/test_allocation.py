"""Control allocation (fcu.control.allocation, fcu.modules.control_allocator): the effectiveness
of PX4's quad-X, exact allocation inside the achievable set, PX4's saturation priorities (thrust
never raised, roll and pitch before yaw, nothing reversed or amplified), the thrust curve, the
parameters' FRD geometry, refused geometries, and the counters."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from fcu import params as ptable
from fcu.contracts import Wrench
from fcu.control.allocation import (
    MINIMUM_YAW_MARGIN,
    SAT_CA_ROLL_PITCH,
    SAT_CA_THRUST,
    SAT_CA_YAW,
    AllocationError,
    Rotor,
    allocate,
    effectiveness,
    make_mixer,
    produced,
    quad_x,
    thrust_curve_command,
)
from fcu.modules.control_allocator import (
    ControlAllocator,
    allocation_problem,
    mixer_from_params,
    rotors_from_params,
)
from fcu.modules.core import FirmwareCore


def hexa_x(arm: float, km: float, ct: float) -> tuple[Rotor, ...]:
    """A hexarotor in X, rotors alternating in direction."""
    out = []
    for i in range(6):
        a = math.pi / 6 + i * math.pi / 3
        out.append(Rotor(arm * math.cos(a), arm * math.sin(a), km * (-1) ** i, ct))
    return tuple(out)


@st.composite
def geometries(draw, kinds=("quad", "hexa", "skewed")):
    """Quad-X, hexa-X and perturbed quads, with their thrust curve factor."""
    kind = draw(st.sampled_from(kinds))
    arm = draw(st.floats(0.08, 0.6))
    km = draw(st.floats(0.01, 0.1))
    ct = draw(st.floats(1.0, 30.0))
    if kind == "quad":
        rotors = quad_x(arm, km, ct)
    elif kind == "hexa":
        rotors = hexa_x(arm, km, ct)
    else:
        rotors = tuple(Rotor(r.x * draw(st.floats(0.7, 1.3)), r.y * draw(st.floats(0.7, 1.3)),
                             r.km, ct * draw(st.floats(0.8, 1.2)))
                       for r in quad_x(arm, km, ct))
    return make_mixer(rotors, draw(st.floats(0.0, 1.0)))


def wrenches(mixer_ct_sum: float = 60.0):
    return st.tuples(st.floats(0.0, 1.4 * mixer_ct_sum), st.floats(-3.0, 3.0),
                     st.floats(-3.0, 3.0), st.floats(-1.0, 1.0))


def test_quad_x_effectiveness_is_px4s():
    """Rotor 0 front right and 1 rear left turn counter-clockwise: a roll torque (FLU, left
    side up) raises the left rotors, a yaw torque (FLU, counter-clockwise) the clockwise ones."""
    B = effectiveness(quad_x(0.17, 0.05, 15.0))
    assert np.allclose(B[3], 15.0)  # every rotor lifts
    assert np.allclose(B[0], 15.0 * 0.17 * np.array([-1, 1, 1, -1]))  # roll: y of each rotor
    assert np.allclose(B[1], 15.0 * 0.17 * np.array([-1, 1, -1, 1]))  # pitch: -x
    assert np.allclose(B[2], 15.0 * 0.05 * np.array([-1, -1, 1, 1]))  # yaw: CCW rotors push -z
    m = make_mixer(quad_x(), 1.0)
    hover = allocate(m, 19.6, (0.0, 0.0, 0.0))
    assert hover.sat == 0 and np.allclose(hover.fractions, 19.6 / 60.0)
    assert np.allclose(hover.commands, math.sqrt(19.6 / 60.0))  # THR_MDL_FAC = 1


def test_the_tables_default_geometry_is_px4s_quad_x_in_frd():
    """CA_ROTORn_PX/PY/KM are PX4's FRD values; the mixer sees them in FLU."""
    assert rotors_from_params(ptable.defaults()) == quad_x(0.17, 0.05, 15.0)
    v = ptable.defaults()
    v["CA_ROTOR0_PY"] = -0.17  # FRD: the front-right rotor moved to the left
    assert rotors_from_params(v)[0].y == pytest.approx(0.17)


@settings(max_examples=300, deadline=None)
@given(geometries(), wrenches())
def test_fractions_and_commands_stay_within_0_and_1(mixer, w):
    a = allocate(mixer, w[0], w[1:])
    assert all(0.0 <= f <= 1.0 for f in a.fractions)
    assert all(0.0 <= c <= 1.0 for c in a.commands)


@settings(max_examples=300, deadline=None)
@given(geometries(), st.data())
def test_an_achievable_wrench_is_allocated_exactly(mixer, data):
    """A wrench the rotors give with every thrust fraction inside (0.25, 0.75), achievable
    without its yaw as well (PX4 mixes roll, pitch and thrust first, so a mix that only the yaw
    brings back within the limits is desaturated before the yaw comes in)."""
    f = [data.draw(st.floats(0.25, 0.75)) for _ in range(mixer.count)]
    tx, ty, tz, u = produced(mixer, f)
    tau = (tx, ty, tz)
    pinv = np.linalg.pinv(np.array(mixer.effectiveness))
    f_no_yaw = pinv @ np.array([tx, ty, 0.0, u])
    assume(f_no_yaw.min() >= 1e-6 and f_no_yaw.max() <= 1.0 - 1e-6)
    a = allocate(mixer, u, tau)
    assert a.sat == 0
    assert np.allclose(produced(mixer, a.fractions), [*tau, u], atol=1e-9)
    assert np.allclose(a.fractions, pinv @ np.array([*tau, u]), atol=1e-9)


@settings(max_examples=400, deadline=None)
@given(geometries(kinds=("quad", "hexa")), wrenches())
def test_saturation_priorities_are_px4s(mixer, w):
    """On a symmetric frame: thrust is never raised to make room (airmode off); roll and pitch
    are given up only if yaw is too, or if they cannot be had even without yaw; the SAT bits
    name exactly the axes that differ from the request. (On a skewed frame the final clip to
    [0, 1] couples the axes, in PX4's algorithm as here, so none of this is promised there.)"""
    u, tau = w[0], w[1:]
    a = allocate(mixer, u, tau)
    assert a.u <= u + 1e-9
    no_yaw = allocate(mixer, u, (tau[0], tau[1], 0.0))
    if a.sat & SAT_CA_ROLL_PITCH and not a.sat & SAT_CA_YAW:
        assert no_yaw.sat != 0
    given_up = ((abs(a.u - u) > 1e-6) * SAT_CA_THRUST
                | (max(abs(a.tau[0] - tau[0]), abs(a.tau[1] - tau[1])) > 1e-6) * SAT_CA_ROLL_PITCH
                | (abs(a.tau[2] - tau[2]) > 1e-6) * SAT_CA_YAW)
    assert a.sat == given_up


@settings(max_examples=300, deadline=None)
@given(geometries(kinds=("quad",)), wrenches())
def test_a_quad_x_never_reverses_or_amplifies_an_axis(mixer, w):
    """On PX4's quad-X, what is given up is given up toward zero, axis by axis. (On a hexa the
    sequential roll-then-pitch desaturation can leave some of one axis in the other.)"""
    u, tau = w[0], w[1:]
    a = allocate(mixer, u, tau)
    for got, want in zip(a.tau, tau):
        assert got * want >= -1e-9 * abs(want) and abs(got) <= abs(want) + 1e-9  # (roundoff)


def test_yaw_is_given_up_first():
    """Near hover with a yaw demand beyond the motors: roll, pitch and thrust are kept, yaw is
    cut (with PX4's 15 % margin: at most half of the rotors past full command by that much)."""
    m = make_mixer(quad_x(), 1.0)
    a = allocate(m, 19.6, (0.3, -0.2, 5.0))
    assert a.sat == SAT_CA_YAW
    assert a.u == pytest.approx(19.6) and a.tau[:2] == pytest.approx((0.3, -0.2))
    assert 0.0 < a.tau[2] < 5.0
    hover = allocate(m, 19.6, (0.3, -0.2, 0.0))
    assert min(hover.fractions) >= MINIMUM_YAW_MARGIN  # room for the thrust to stay


def test_thrust_is_reduced_not_raised_at_both_ends():
    m = make_mixer(quad_x(), 1.0)
    top = allocate(m, 80.0, (0.0, 0.0, 0.0))  # more than 4 x 15 N
    assert top.sat == SAT_CA_THRUST and top.u == pytest.approx(60.0)
    low = allocate(m, 1.0, (2.0, 0.0, 0.0))  # a roll the low thrust cannot carry
    assert low.u <= 1.0 + 1e-9 and low.sat & SAT_CA_ROLL_PITCH
    assert 0.0 < low.tau[0] < 2.0


@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_thrust_curve_command_inverts_thr_mdl_fac(f, fac):
    c = thrust_curve_command(f, fac)
    assert 0.0 <= c <= 1.0
    assert fac * c * c + (1.0 - fac) * c == pytest.approx(f, abs=1e-12)


@pytest.mark.parametrize("rotors, why", [
    (quad_x()[:3], "at least 4"),
    (tuple(Rotor(r.x, 0.0, r.km, 10.0) for r in quad_x()), "rank below 4"),  # no roll arm
    (tuple(Rotor(r.x, r.y, 0.05, 10.0) for r in quad_x()), "rank below 4"),  # no yaw
    ((Rotor(0.1, 0.1, 0.05, 0.0),) + quad_x()[1:], "positive thrust"),
])
def test_geometries_that_cannot_allocate_are_refused(rotors, why):
    with pytest.raises(AllocationError, match=why):
        make_mixer(rotors)


def test_the_table_check_names_the_rotors():
    v = ptable.defaults()
    assert allocation_problem(v) is None
    for i in range(4):
        v[f"CA_ROTOR{i}_KM"] = 0.05
    assert "CA_ROTOR" in allocation_problem(v) and "rank below 4" in allocation_problem(v)
    v = ptable.defaults()
    v["CA_ROTOR_COUNT"] = 6  # rotors 4 and 5 at the centre still leave a working mixer
    assert allocation_problem(v) is None and mixer_from_params(v).count == 6


def test_allocator_counts_saturation_into_the_cores_sat_count():
    core = FirmwareCore(ptable.defaults())
    out = core.outputs(0, Wrench(19.6, (0.0, 0.0, 0.0)), True, motors=True)
    assert out.motors == (0.0,) * 4  # disarmed: every motor stopped
    assert core.arm() is None
    out = core.outputs(1, Wrench(19.6, (0.0, 0.0, 0.0)), True, motors=True)
    assert out.motors == pytest.approx((math.sqrt(19.6 / 60.0),) * 4)
    core.outputs(2, Wrench(19.6, (0.0, 0.0, 9.0)), True, motors=True)
    assert core.saturations()["ca_yaw"] == 1 and sum(core.saturations().values()) == 1
    assert core.outputs(3, Wrench(19.6, (0.0, 0.0, 0.0)), True, motors=False).motors == ()
    a = ControlAllocator(ptable.defaults())
    assert a.commands(Wrench(80.0, (0.0, 0.0, 0.0))) == pytest.approx((1.0,) * 4)
    assert a.c.saturations == {"ca_thrust": 1, "ca_roll_pitch": 0, "ca_yaw": 0}
