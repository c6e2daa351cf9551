"""The parameter table: every gain, limit, path term, speed-profile and yaw-reference value.

This is the one table that the firmware, the scenario loader, the docs and the ground station
read, and the only place parameter defaults live. It is data and range checks only: what the
values mean to the controller is built by fcu.modules.controller.config_from_params, the path
by fcu.modules.navigator.param_path. Each row has a MAVLink name (at most 16 characters), a
unit, a default, an allowed range, a scenario key (where the value sits in a scenario TOML
file) and a meaning.

The path r_d(rho) is stored as, per axis X/Y/Z, a constant ``PTH_<A>_C0`` plus up to
``MAX_TERMS`` terms ``a * f(b * rho + c)``: ``PTH_<A><i>_F`` (function code, see
``FUNCTION_CODES``), ``PTH_<A><i>_A``, ``PTH_<A><i>_B``, ``PTH_<A><i>_C``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

MAX_TERMS = 4
AXES = ("x", "y", "z")
MAX_ROTORS = 8  # rotors the allocation table has rows for (CA_ROTOR0_* .. CA_ROTOR7_*)

#: Path term function codes as stored in the integer parameters ``PTH_<A><i>_F``.
FUNCTION_CODES: dict[str, int] = {"off": 0, "lin": 1, "sin": 2, "cos": 3, "atan": 4, "tanh": 5}
FUNCTION_NAMES: dict[int, str] = {v: k for k, v in FUNCTION_CODES.items()}

#: What the firmware sends its plant, as stored in ``CA_OUT_MODE``.
OUTPUT_MODES: dict[str, int] = {"wrench": 0, "motors": 1}
OUTPUT_MODE_NAMES: dict[int, str] = {v: k for k, v in OUTPUT_MODES.items()}

#: Speed assignment modes as stored in ``SPD_MODE``.
SPEED_MODES: dict[str, int] = {"rate": 0, "speed": 1}
SPEED_MODE_NAMES: dict[int, str] = {v: k for k, v in SPEED_MODES.items()}


@dataclass(frozen=True, slots=True)
class ParamDef:
    """One row of the parameter table.

    ``kind`` is ``"f"`` (float, sent as MAV_PARAM_TYPE_REAL32) or ``"i"`` (integer, sent as
    MAV_PARAM_TYPE_INT32). ``lo`` and ``hi`` bound the accepted value (inclusive).
    ``key`` is the dotted location in a scenario file, e.g. ``controller.c1``.
    """

    name: str
    unit: str
    default: float
    lo: float
    hi: float
    key: str
    meaning: str
    kind: str = "f"

    def check(self, value: float) -> str | None:
        """Return a reason string if ``value`` is not acceptable for this parameter, else None."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{self.name} must be a number, got {type(value).__name__}"
        if not math.isfinite(value):
            return f"{self.name} must be finite, got {value!r}"
        if self.kind == "i" and float(value) != int(value):
            return f"{self.name} must be an integer, got {value!r}"
        if not (self.lo <= value <= self.hi):
            return f"{self.name}={value!r} is outside [{_fmt(self.lo)}, {_fmt(self.hi)}]"
        return None


def _fmt(x: float) -> str:
    return f"{x:g}"


def _core_rows() -> list[ParamDef]:
    P = ParamDef
    deg = math.pi / 180.0
    return [
        # Outer loop (3.6), (3.10)
        P("MAN_C1", "1/s", 0.25, 1e-3, 50.0, "controller.c1",
          "position error gain c1 of the virtual velocity (3.6)"),
        P("MAN_C2", "1/s", 0.8, 1e-3, 50.0, "controller.c2",
          "velocity error gain c2 of the virtual control mu_d (3.10)"),
        # Inner loop (3.17), (3.20)
        P("MAN_C3", "1/s", 0.6, 1e-3, 100.0, "controller.c3",
          "Euler angle error gain c3 of the virtual rate alpha_3 (3.17)"),
        P("MAN_C4", "1/s", 0.4, 1e-3, 100.0, "controller.c4",
          "body rate error gain c4 of the torque law (3.20)"),
        # Filter-gradient update (4.11)
        P("MAN_D1", "-", 5.0, 1e-3, 1e6, "controller.d1",
          "damping constant d1 of the filter-gradient update (4.11)"),
        P("MAN_LAMBDA", "1/s", 0.5, 1e-4, 100.0, "controller.lambda",
          "filter gain lambda of the path-speed update (4.11)"),
        P("MAN_GAMMA", "-", 0.4, 1e-4, 100.0, "controller.gamma",
          "gradient gain gamma of the path-speed update (4.11)"),
        # Adaptive law (3.11)
        P("MAN_P", "-", 0.05, 0.0, 100.0, "controller.p",
          "adaptive gain p of the mass-inverse estimate k_hat (3.11)"),
        P("MAN_KHAT0", "1/kg", 0.8, 1e-3, 100.0, "controller.k_hat0",
          "initial estimate of k = 1/m at maneuver start"),
        # Double dynamic filters (3.15)
        P("MAN_KAPPA2", "1/s", 20.0, 1e-2, 1e4, "controller.kappa2",
          "time constant kappa_2 of the attitude reference filter (3.15)"),
        P("MAN_KAPPA3", "1/s", 20.0, 1e-2, 1e4, "controller.kappa3",
          "time constant kappa_3 of the body rate reference filter (3.15)"),
        # The firmware's model of the vehicle (the mass is never known: it is adapted)
        P("MAN_G", "m/s^2", 9.8, 0.1, 100.0, "controller.g",
          "gravitational acceleration assumed by the controller (3.2)"),
        P("MAN_JXX", "kg m^2", 0.005, 1e-6, 100.0, "controller.J.0",
          "roll moment of inertia Jxx used by the torque law (3.20)"),
        P("MAN_JYY", "kg m^2", 0.005, 1e-6, 100.0, "controller.J.1",
          "pitch moment of inertia Jyy used by the torque law (3.20)"),
        P("MAN_JZZ", "kg m^2", 0.005, 1e-6, 100.0, "controller.J.2",
          "yaw moment of inertia Jzz used by the torque law (3.20)"),
        P("MAN_RHO0", "-", 0.0, -1e6, 1e6, "controller.rho0",
          "path variable rho at maneuver start"),
        # Guards the paper's run never touches
        P("LIM_KHAT_MIN", "1/kg", 0.02, 1e-4, 100.0, "limits.k_hat_min",
          "lower bound of k_hat (projection); u divides by k_hat"),
        P("LIM_KHAT_MAX", "1/kg", 20.0, 1e-4, 1e4, "limits.k_hat_max",
          "upper bound of k_hat (projection)"),
        P("LIM_THR_MIN", "N", 0.0, 0.0, 1e4, "limits.thrust_min",
          "minimum collective thrust u"),
        P("LIM_THR_MAX", "N", 60.0, 0.0, 1e4, "limits.thrust_max",
          "maximum collective thrust u"),
        P("LIM_TILT", "rad", 60.0 * deg, 1.0 * deg, 89.0 * deg, "limits.tilt_max",
          "maximum tilt of the desired thrust direction from vertical"),
        P("LIM_THETA", "rad", 80.0 * deg, 1.0 * deg, 89.5 * deg, "limits.theta_max",
          "pitch at which H(eta) is evaluated at most (|theta| < pi/2, Assumption 3)"),
        P("LIM_FZ_MIN", "m/s^2", 0.5, 1e-3, 100.0, "limits.fz_min",
          "minimum of mu_dz + g: the desired thrust must point up (3.3)"),
        P("PTH_MIN_DRHO", "m", 1e-3, 1e-9, 1e3, "path.min_drho",
          "smallest |r_d^rho| accepted where v_s divides by it (speed mode)"),
        P("PTH_CHK_SPAN", "-", 200.0, 0.0, 1e6, "path.check_span",
          "half-width in rho around rho0 over which the path is checked"),
        # Speed assignment v_s(rho, t) = (bias + amp * sin(omega t + phase)) [/|r_d^rho|]
        P("SPD_MODE", "enum", 1, 0, 1, "speed.mode",
          "0: v_s is a rate of rho (1/s); 1: a speed along the path (m/s) divided by |r_d^rho|",
          "i"),
        P("SPD_AMP", "m/s|1/s", 0.2, -1e3, 1e3, "speed.amp",
          "amplitude of the speed profile bias + amp sin(omega t + phase)"),
        P("SPD_OMEGA", "rad/s", 0.05, -1e3, 1e3, "speed.omega",
          "angular frequency of the speed profile"),
        P("SPD_PHASE", "rad", 0.0, -1e3, 1e3, "speed.phase",
          "phase of the speed profile"),
        P("SPD_BIAS", "m/s|1/s", 0.0, -1e3, 1e3, "speed.bias",
          "constant part of the speed profile"),
        P("SPD_RAMP_T", "s", 2.0, 0.0, 600.0, "speed.ramp_time",
          "time over which pause and continue (and a mission's start) ramp v_s"),
        # Landing (land mode, MAV_CMD_NAV_LAND, the gcs-loss action "land", RTL's last leg)
        P("MPC_LAND_SPEED", "m/s", 0.7, 0.05, 5.0, "landing.speed",
          "descent speed of a landing below MPC_LAND_ALT2 above the ground"),
        P("MPC_LAND_ALT1", "m", 10.0, 0.0, 1000.0, "landing.alt1",
          "a landing descends at MPC_Z_VEL_MAX_DN above this height over the ground"),
        P("MPC_LAND_ALT2", "m", 5.0, 0.0, 1000.0, "landing.alt2",
          "... and at MPC_LAND_SPEED below this one (blended in between)"),
        P("LND_ALT", "m", 0.0, -1e4, 1e4, "landing.ground_z",
          "local z (ENU, up) of the ground: landed (and disarmed) at or below LND_ALT + 0.02"),
        P("COM_DISARM_LAND", "s", 2.0, -1.0, 20.0, "landing.disarm_after",
          "disarm this long after landing (-1: never)"),
        P("COM_DISARM_PRFLT", "s", 10.0, -1.0, 300.0, "landing.disarm_preflight",
          "disarm when armed on the ground this long without taking off (-1: never)"),
        # Flight modes (PX4's names and defaults): every mode is a path and a speed
        P("MIS_TAKEOFF_ALT", "m", 2.5, 0.0, 1000.0, "modes.takeoff_alt",
          "takeoff altitude above home (MAV_CMD_NAV_TAKEOFF without one)"),
        P("MPC_TKO_SPEED", "m/s", 1.5, 0.1, 20.0, "modes.takeoff_speed",
          "climb speed of a takeoff"),
        P("MPC_XY_CRUISE", "m/s", 5.0, 0.1, 50.0, "modes.cruise",
          "horizontal speed of goto, return and offboard position legs"),
        P("MPC_Z_VEL_MAX_UP", "m/s", 3.0, 0.1, 20.0, "modes.climb",
          "largest climb rate of a goto, return or offboard leg"),
        P("MPC_Z_VEL_MAX_DN", "m/s", 1.5, 0.1, 20.0, "modes.sink",
          "largest descent rate of a goto, return or offboard leg (and of a high landing)"),
        P("MPC_ACC_HOR", "m/s^2", 3.0, 0.1, 50.0, "modes.accel",
          "acceleration the start and stop ramps of a leg stay within"),
        P("MPC_YAWRAUTO_MAX", "deg/s", 45.0, 1.0, 1000.0, "modes.yaw_rate",
          "largest yaw rate of a heading change in the modes"),
        P("NAV_ACC_RAD", "m", 2.0, 0.05, 200.0, "modes.acceptance",
          "a leg's end counts as reached when the vehicle is within this of it"),
        P("RTL_RETURN_ALT", "m", 60.0, 0.0, 1000.0, "rtl.return_alt",
          "return to launch climbs to this height above home (if lower) before flying home"),
        P("RTL_DESCEND_ALT", "m", 30.0, 0.0, 1000.0, "rtl.descend_alt",
          "... then descends to this height above home before landing"),
        P("COM_OF_LOSS_T", "s", 1.0, 0.0, 60.0, "modes.offboard_timeout",
          "offboard: setpoints older than this are lost (hold); also needed to enter it"),
        # The simulated battery (fcu.modules.battery, as PX4 SITL's battery_simulator)
        P("BAT1_CAPACITY", "mAh", 5000.0, 100.0, 100000.0, "battery.capacity",
          "capacity of the simulated battery"),
        P("BAT1_N_CELLS", "-", 4, 1, 14, "battery.cells", "cells in series", "i"),
        P("BAT1_V_CHARGED", "V", 4.05, 3.0, 4.4, "battery.v_charged",
          "cell voltage when full (open circuit)"),
        P("BAT1_V_EMPTY", "V", 3.5, 2.5, 4.0, "battery.v_empty",
          "cell voltage when empty (open circuit)"),
        P("BAT1_R_INTERNAL", "Ohm", 0.005, 0.0, 0.5, "battery.r_internal",
          "internal resistance of the pack: the voltage sags by R I under load"),
        P("SIM_BAT_A_PER_N", "A/N", 1.2, 0.0, 10.0, "battery.amps_per_newton",
          "current the motors draw per newton of collective thrust u"),
        P("SIM_BAT_I_IDLE", "A", 0.5, 0.0, 10.0, "battery.idle_current",
          "current drawn while armed, besides the thrust's"),
        P("SIM_BAT_MIN_PCT", "%", 50.0, 0.0, 100.0, "battery.min_percent",
          "the simulated battery never drains below this (PX4 SITL's SIM_BAT_MIN_PCT)"),
        # Waypoint missions (fcu.modules.navigator.mission)
        P("MIS_SPEED", "m/s", 0.5, 0.01, 50.0, "mission.speed",
          "speed along a mission's path where no DO_CHANGE_SPEED item sets one"),
        P("MIS_SPEED_MAX", "m/s", 5.0, 0.01, 50.0, "mission.speed_max",
          "largest speed a mission may ask for"),
        P("MIS_BLEND", "m", 0.5, 0.01, 100.0, "mission.blend",
          "length of path over which a speed change blends in"),
        P("MIS_END_RAMP", "m", 1.0, 0.01, 1000.0, "mission.end_ramp",
          "length of path over which the speed goes to zero at the last waypoint"),
        P("MIS_REACH", "m", 0.1, 0.0, 100.0, "mission.reach",
          "a waypoint counts as reached when rho is within this of its knot"),
        P("HOME_LAT_E7", "deg*1e7", 473977420, -900000000, 900000000, "mission.home_lat_e7",
          "latitude of the local origin, for missions in global frames", "i"),
        P("HOME_LON_E7", "deg*1e7", 85455940, -1800000000, 1800000000, "mission.home_lon_e7",
          "longitude of the local origin, for missions in global frames", "i"),
        P("HOME_ALT", "m", 488.0, -1000.0, 10000.0, "mission.home_alt",
          "altitude (AMSL) of the local origin, for missions in absolute-altitude frames"),
        # Yaw reference psi_d(t) = bias + amp * cos(omega t + phase)
        P("YAW_AMP", "rad", 0.1, -10.0, 10.0, "yaw.amp",
          "amplitude of the yaw reference bias + amp cos(omega t + phase)"),
        P("YAW_OMEGA", "rad/s", 0.1, -1e3, 1e3, "yaw.omega",
          "angular frequency of the yaw reference"),
        P("YAW_PHASE", "rad", 0.0, -1e3, 1e3, "yaw.phase", "phase of the yaw reference"),
        P("YAW_BIAS", "rad", 0.0, -10.0, 10.0, "yaw.bias", "constant part of the yaw reference"),
    ]


# Default path: the paper's r_d(rho) = [cos(0.1 rho), 2 sin(0.1 rho), 1 + 2 atan(0.2 rho)].
_PAPER_PATH: dict[str, tuple[float, list[tuple[str, float, float, float]]]] = {
    "x": (0.0, [("cos", 1.0, 0.1, 0.0)]),
    "y": (0.0, [("sin", 2.0, 0.1, 0.0)]),
    "z": (1.0, [("atan", 2.0, 0.2, 0.0)]),
}


# PX4's quad-X (CA_AIRFRAME 0, geometry as its 4001 quadx airframe): rotor 0 front right and 1
# rear left counter-clockwise (KM > 0), 2 front left and 3 rear right clockwise; FRD positions.
_QUAD_X: tuple[tuple[float, float, float], ...] = (
    (0.17, 0.17, 0.05), (-0.17, -0.17, 0.05), (0.17, -0.17, -0.05), (-0.17, 0.17, -0.05))


def _allocation_rows() -> list[ParamDef]:
    """The control allocator's parameters, by PX4's names (fcu.control.allocation)."""
    P = ParamDef
    rows = [
        P("CA_OUT_MODE", "enum", 0, 0, 1, "allocation.output",
          "what the native plant link sends: 0 thrust and torque (the paper's plant (2.1)), "
          "1 normalized motor commands from the control allocation (a rotor plant; the PX4 "
          "simulator link always sends motor commands)", "i"),
        P("CA_ROTOR_COUNT", "-", 4, 4, MAX_ROTORS, "allocation.rotor_count",
          "number of rotors the allocation drives (their commands in controls[0..n-1])", "i"),
        P("THR_MDL_FAC", "-", 1.0, 0.0, 1.0, "allocation.thr_mdl_fac",
          "thrust curve f = a c^2 + (1 - a) c of a motor command c (1: thrust as the square of "
          "a command proportional to rotor speed)"),
    ]
    for i in range(MAX_ROTORS):
        px, py, km = _QUAD_X[i] if i < len(_QUAD_X) else (0.0, 0.0, 0.05)
        where = f"allocation.rotors.{i}"
        rows += [
            P(f"CA_ROTOR{i}_PX", "m", px, -100.0, 100.0, f"{where}.px",
              f"rotor {i} position forward of the centre of mass (body FRD x, as PX4)"),
            P(f"CA_ROTOR{i}_PY", "m", py, -100.0, 100.0, f"{where}.py",
              f"rotor {i} position right of the centre of mass (body FRD y, as PX4)"),
            P(f"CA_ROTOR{i}_KM", "m", km, -10.0, 10.0, f"{where}.km",
              f"rotor {i} yaw moment per newton of thrust about FRD z (> 0: counter-clockwise "
              "rotor seen from above)"),
            P(f"CA_ROTOR{i}_CT", "N", 15.0, 1e-3, 1e4, f"{where}.ct",
              f"rotor {i} thrust at full command (the maximum thrust of the rotor)"),
        ]
    return rows


def _path_rows() -> list[ParamDef]:
    rows: list[ParamDef] = []
    for axis in AXES:
        A = axis.upper()
        const, terms = _PAPER_PATH[axis]
        rows.append(ParamDef(f"PTH_{A}_C0", "m", const, -1e6, 1e6, f"path.{axis}.const",
                             f"constant part of {axis}_d(rho)"))
        for i in range(MAX_TERMS):
            f, a, b, c = terms[i] if i < len(terms) else ("off", 0.0, 0.0, 0.0)
            n = i + 1
            where = f"term {n} of {axis}_d(rho): a f(b rho + c)"
            rows += [
                ParamDef(f"PTH_{A}{n}_F", "enum", FUNCTION_CODES[f], 0, max(FUNCTION_NAMES),
                         f"path.{axis}.terms.{i}.f",
                         f"{where}, f: 0 off, 1 lin, 2 sin, 3 cos, 4 atan, 5 tanh", "i"),
                ParamDef(f"PTH_{A}{n}_A", "m", a, -1e6, 1e6, f"path.{axis}.terms.{i}.a",
                         f"{where}, amplitude a"),
                ParamDef(f"PTH_{A}{n}_B", "-", b, -1e6, 1e6, f"path.{axis}.terms.{i}.b",
                         f"{where}, rate b"),
                ParamDef(f"PTH_{A}{n}_C", "rad|-", c, -1e6, 1e6, f"path.{axis}.terms.{i}.c",
                         f"{where}, offset c"),
            ]
    return rows


#: The table, in a fixed order (this order is the MAVLink param_index).
PARAMS: tuple[ParamDef, ...] = tuple(_core_rows() + _path_rows() + _allocation_rows())
BY_NAME: dict[str, ParamDef] = {p.name: p for p in PARAMS}
BY_KEY: dict[str, ParamDef] = {p.key: p for p in PARAMS}

assert all(len(p.name) <= 16 for p in PARAMS), "MAVLink parameter names are at most 16 chars"
assert len(BY_NAME) == len(PARAMS) and len(BY_KEY) == len(PARAMS)


def defaults() -> dict[str, float]:
    """Return ``{name: default}`` for every parameter."""
    return {p.name: p.default for p in PARAMS}


def validate(values: dict[str, float]) -> list[str]:
    """Check a full or partial ``{name: value}`` mapping; return one reason per bad entry."""
    errors = []
    for name, value in values.items():
        p = BY_NAME.get(name)
        if p is None:
            errors.append(f"unknown parameter {name!r}")
            continue
        reason = p.check(value)
        if reason:
            errors.append(reason)
    lo, hi = values.get("LIM_KHAT_MIN"), values.get("LIM_KHAT_MAX")
    if lo is not None and hi is not None and lo >= hi:
        errors.append(f"LIM_KHAT_MIN={lo!r} must be below LIM_KHAT_MAX={hi!r}")
    lo, hi = values.get("LIM_THR_MIN"), values.get("LIM_THR_MAX")
    if lo is not None and hi is not None and lo >= hi:
        errors.append(f"LIM_THR_MIN={lo!r} must be below LIM_THR_MAX={hi!r}")
    return errors


def markdown_table(rows: tuple[ParamDef, ...] = PARAMS) -> str:
    """Render the table (or another table of rows, e.g. the plant's) as Markdown
    (docs/parameters.md is generated from this)."""
    lines = [
        "| name | unit | default | range | scenario key | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for p in rows:
        lines.append(
            f"| `{p.name}` | {p.unit} | {_fmt(p.default)} | [{_fmt(p.lo)}, {_fmt(p.hi)}] "
            f"| `{p.key}` | {p.meaning} |"
        )
    return "\n".join(lines) + "\n"
