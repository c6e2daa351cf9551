"""Scenario files: the vehicle, its initial state, the controller parameters and the run.

A scenario is a TOML file; ``paper`` names the one shipped with the package (the paper's
Section 5). The controller part maps one-to-one onto the parameter table (fcu.params): each
table row's ``key`` is where its value sits in the file. ``load_scenario`` validates the whole
file and raises ScenarioError naming the first bad field; nothing is run or written before that.

Sections:
  [vehicle]    m [kg], g [m/s^2], J = [Jxx, Jyy, Jzz] [kg m^2]  (the plant; the firmware never
               sees m); model ("rigid": the paper's (2.1), the default | "rotors": four lagged
               rotors taking motor commands) with rotor_xy [m], k_eta, k_m, tau_m [s],
               rotor_speed_min, rotor_speed_max [rad/s]; c_d = [x, y, z] body drag
               [N/(m/s)^2] (sim_bridge.plant.VEHICLE, sim_bridge.rotors, sim_bridge.model)
  [wind]       mean = [e, n, u] [m/s] (the air's velocity, ENU), w20 [m/s] (Dryden
               turbulence, MIL-F-8785C), altitude [m], seed (sim_bridge.wind); it acts
               through the body drag, so it needs vehicle.c_d
  [allocation] output ("wrench" | "motors"; "motors" with a "rotors" vehicle, which sets it),
               thr_mdl_fac, rotors = [{px, py, km, ct}, ...] (PX4's CA_ROTORn_*, body FRD;
               CA_ROTOR_COUNT is their number): the firmware's control allocation
  [initial]    r [m], v [m/s] (ENU), eta [rad] (ZYX Euler), omega [rad/s] (FLU body rates),
               stand (true: the vehicle is held at this state on a test stand until the
               maneuver starts, so t = 0 of every output is this state; default false: the
               plant integrates as soon as the firmware is armed)
  [controller] c1 c2 c3 c4 d1 lambda gamma p kappa2 kappa3 k_hat0 rho0 g J
  [limits]     k_hat_min k_hat_max thrust_min thrust_max tilt_max theta_max fz_min
  [path]       min_drho check_span, and [path.x|y|z] const, terms = [{f, a, b, c}, ...]
  [speed]      mode ("rate" | "speed") amp omega phase bias
  [yaw]        amp omega phase bias
  [landing]    speed ground_z (the gcs-loss action "land" and MAV_CMD_NAV_LAND)
  [mission]    speed speed_max blend end_ramp reach, and waypoints = [{x, y, z, speed}, ...]
               (ENU metres; speed [m/s], optional, from that waypoint on): fly a waypoint
               spline (uploaded with the mission protocol) instead of the [path] terms
  [run]        duration [s], rate [Hz], simulator ("sim-bridge": this project's plant, the
               default | "rotorpy": RotorPy's PX4Multirotor over PX4's simulator API, see
               sim_bridge.rotorpy_runner), end ("disarm": the maneuver ends disarmed, the
               default | "land": MAV_CMD_NAV_LAND after the duration, ended by the touchdown)

The vehicle's values are bounded by the plant's table (sim_bridge.plant.VEHICLE), the
controller's by the parameter table; a mission holds at most MAX_MISSION_ITEMS items, as the
firmware's store does.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path as FsPath
from typing import Any

from pymavlink.dialects.v20 import common as M

from fcu import params as ptable
from fcu.mavlink.mission_item import MissionItem
from fcu.modules.control_allocator import allocation_problem
from fcu.modules.navigator.mission import MAX_MISSION_ITEMS, build_plan
from fcu.modules.navigator.param_path import path_flyability, path_problem
from fcu.platform.argtypes import RATE_HZ
from sim_bridge.model import MODELS, VehicleSpec
from sim_bridge.plant import GROUND_Z, VEHICLE, PlantParams, VehicleState, make_state
from sim_bridge.wind import WIND, WindSpec

TOP_KEYS = {"name", "description", "vehicle", "initial", "controller", "limits", "path", "speed",
            "yaw", "landing", "battery", "modes", "rtl", "mission", "run", "wind",
            "allocation"}
SIMULATORS = ("sim-bridge", "rotorpy")
ENDS = ("disarm", "land")


class ScenarioError(ValueError):
    """A scenario file is unusable; ``field`` names the offending entry."""

    def __init__(self, source: str, field: str, message: str) -> None:
        self.source = source
        self.field = field
        self.message = message
        super().__init__(f"scenario {source}: {field}: {message}")


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the plant, its initial state, parameters and run settings."""

    name: str
    source: str
    plant: PlantParams
    initial: VehicleState
    params: dict[str, float] = field(default_factory=dict)
    duration: float = 200.0
    rate: float = 500.0
    description: str = ""
    #: waypoint mission: ((east, north, up) [m], speed from this waypoint on [m/s] or None)
    waypoints: tuple[tuple[tuple[float, float, float], float | None], ...] = ()
    stand: bool = False  # held at the initial state until the maneuver starts
    vehicle: VehicleSpec = field(default_factory=VehicleSpec)  # the model, rotors, drag
    wind: WindSpec | None = None
    simulator: str = "sim-bridge"  # what flies it in SITL: this project's plant or RotorPy
    end: str = "disarm"  # how a SITL flight ends after its duration: disarmed, or landed

    def mission_items(self) -> list[MissionItem]:
        """The mission as MAVLink items (see ``mission_items``)."""
        return mission_items(self.waypoints)


def mission_items(waypoints: tuple | list) -> list[MissionItem]:
    """Waypoints ((e, n, u) [m], speed [m/s] or None) as MAVLink items: NAV_WAYPOINT
    (MAV_FRAME_LOCAL_ENU) per waypoint, and a DO_CHANGE_SPEED after each waypoint that sets a
    speed."""
    items: list[MissionItem] = []
    for (e, n, u), speed in waypoints:
        items.append(MissionItem.waypoint(len(items), e, n, u))
        if speed is not None:
            items.append(MissionItem(seq=len(items), frame=M.MAV_FRAME_MISSION,
                                     command=M.MAV_CMD_DO_CHANGE_SPEED, param1=1.0,
                                     param2=speed, param3=-1.0))
    return items


def builtin_names() -> list[str]:
    """Names of the scenarios shipped in sim_bridge/scenarios/."""
    folder = resources.files("sim_bridge") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def resolve(spec: str) -> tuple[str, bytes]:
    """Return (source label, file bytes) for a scenario name or file path."""
    p = FsPath(spec)
    if p.suffix == ".toml" or p.exists():
        try:
            return str(p), p.read_bytes()
        except OSError as e:
            raise ScenarioError(str(p), "file", f"cannot read: {e.strerror or e}") from None
    if spec in builtin_names():
        res = resources.files("sim_bridge") / "scenarios" / f"{spec}.toml"
        return spec, res.read_bytes()
    known = ", ".join(builtin_names())
    raise ScenarioError(spec, "file", f"no such file or built-in scenario (built-in: {known})")


def load_scenario(spec: str) -> Scenario:
    """Load and validate a scenario by built-in name or path. Raises ScenarioError."""
    source, data = resolve(spec)
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ScenarioError(source, "file", f"not valid TOML: {e}") from None
    return parse_scenario(doc, source)


def _number(source: str, where: str, x: Any, positive: bool = False) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ScenarioError(source, where, f"must be a number, got {x!r}")
    x = float(x)
    if not math.isfinite(x):
        raise ScenarioError(source, where, f"must be finite, got {x!r}")
    if positive and x <= 0.0:
        raise ScenarioError(source, where, f"must be positive, got {x!r}")
    return x


def _vec3(source: str, where: str, x: Any, positive: bool = False) -> tuple[float, float, float]:
    if not isinstance(x, list) or len(x) != 3:
        raise ScenarioError(source, where, f"must be a list of 3 numbers, got {x!r}")
    a, b, c = (_number(source, f"{where}[{i}]", e, positive) for i, e in enumerate(x))
    return (a, b, c)


def _keys(source: str, where: str, t: dict, allowed: set[str] | tuple[str, ...]) -> None:
    for k in t:
        if k not in allowed:
            raise ScenarioError(source, f"{where}.{k}" if where else k, f"unknown key (expected "
                                f"one of: {', '.join(sorted(allowed))})")


def _table(source: str, doc: dict, name: str, allowed: set[str]) -> dict:
    t = doc.get(name, {})
    if not isinstance(t, dict):
        raise ScenarioError(source, name, "must be a table")
    _keys(source, name, t, allowed)
    return t


def _section_keys(section: str, rows: tuple[ptable.ParamDef, ...] = ptable.PARAMS) -> set[str]:
    """Scenario keys of one section of a parameter table (vectors collapsed: J.0 -> J)."""
    return {p.key.split(".")[1] for p in rows if p.key.split(".")[0] == section}


class _Values:
    """The parameter values a scenario sets, checked against their table rows as they come."""

    def __init__(self, source: str, by_key: dict[str, ptable.ParamDef]) -> None:
        self.source = source
        self.by_key = by_key
        self.values: dict[str, float] = {}

    def put(self, key: str, x: Any, where: str | None = None) -> None:
        p = self.by_key[key]
        where = where or key
        if p.kind == "i" and isinstance(x, str):
            raise ScenarioError(self.source, where, f"must be a number, got {x!r}")
        xv = _number(self.source, where, x)
        reason = p.check(xv)
        if reason:
            raise ScenarioError(self.source, where, reason)
        self.values[p.name] = xv

    def section(self, doc: dict, section: str, allowed: set[str] | None = None) -> None:
        """Every key of a flat section ([controller], [limits], [yaw], [landing], [vehicle]),
        vectors (J) as three rows."""
        rows = tuple(self.by_key.values())
        t = _table(self.source, doc, section, allowed or _section_keys(section, rows))
        for k, x in t.items():
            key = f"{section}.{k}"
            if isinstance(x, list):
                if f"{key}.0" not in self.by_key:
                    raise ScenarioError(self.source, key, "must be a number")
                for i, e in enumerate(_vec3(self.source, key, x)):
                    self.put(f"{key}.{i}", e, where=f"{key}[{i}]")
            elif key not in self.by_key:
                raise ScenarioError(self.source, key, "must be a list of 3 numbers")
            else:
                self.put(key, x)


def _enum(vals: _Values, key: str, x: Any, names: tuple[str, ...] | dict[str, int]) -> None:
    """A string-valued enum entry (vehicle.model, allocation.output) as its table code."""
    codes = names if isinstance(names, dict) else {n: i for i, n in enumerate(names)}
    if x not in codes:
        raise ScenarioError(vals.source, key, f"must be one of {', '.join(map(repr, codes))}, "
                            f"got {x!r}")
    vals.values[vals.by_key[key].name] = float(codes[x])


def _plant(source: str, doc: dict) -> VehicleSpec:
    vals = _Values(source, {p.key: p for p in VEHICLE})
    t = dict(_table(source, doc, "vehicle", _section_keys("vehicle", VEHICLE)))
    if "model" in t:
        _enum(vals, "vehicle.model", t.pop("model"), MODELS)
    vals.section({"vehicle": t}, "vehicle")
    return VehicleSpec.from_values(vals.values)


def _wind(source: str, doc: dict, vehicle: VehicleSpec) -> WindSpec | None:
    if "wind" not in doc:
        return None
    vals = _Values(source, {p.key: p for p in WIND})
    vals.section(doc, "wind")
    wind = WindSpec.from_values(vals.values)
    if wind.active and not vehicle.dragged:
        raise ScenarioError(source, "wind", "the wind acts on the vehicle through its body drag: "
                            "set vehicle.c_d (all zero now)")
    return wind


def _allocation(vals: _Values, doc: dict) -> None:
    """The [allocation] section: output, thr_mdl_fac, and the rotors (their number is
    CA_ROTOR_COUNT)."""
    source = vals.source
    t = _table(source, doc, "allocation", {"output", "thr_mdl_fac", "rotors"})
    if "output" in t:
        _enum(vals, "allocation.output", t["output"], ptable.OUTPUT_MODES)
    if "thr_mdl_fac" in t:
        vals.put("allocation.thr_mdl_fac", t["thr_mdl_fac"])
    if "rotors" not in t:
        return
    rotors = t["rotors"]
    if not isinstance(rotors, list) or not 4 <= len(rotors) <= ptable.MAX_ROTORS:
        raise ScenarioError(source, "allocation.rotors", f"must be a list of 4 to "
                            f"{ptable.MAX_ROTORS} tables {{px, py, km, ct}}")
    vals.values["CA_ROTOR_COUNT"] = float(len(rotors))
    for i, rotor in enumerate(rotors):
        where = f"allocation.rotors[{i}]"
        if not isinstance(rotor, dict):
            raise ScenarioError(source, where, "must be a table {px, py, km, ct}")
        _keys(source, where, rotor, ("px", "py", "km", "ct"))
        for k, x in rotor.items():
            vals.put(f"allocation.rotors.{i}.{k}", x, where=f"{where}.{k}")


def _output(source: str, full: dict[str, float], vehicle: VehicleSpec, simulator: str,
            doc: dict) -> None:
    """The firmware's output matches the vehicle: motor commands for rotors (set here when
    the file says nothing), the wrench for the rigid body of this project's plant."""
    said = "output" in doc.get("allocation", {})
    motors = ptable.OUTPUT_MODE_NAMES[int(full["CA_OUT_MODE"])] == "motors"
    if vehicle.motors and not motors:
        if said:
            raise ScenarioError(source, "allocation.output", 'a "rotors" vehicle takes motor '
                                'commands: output must be "motors"')
        full["CA_OUT_MODE"] = float(ptable.OUTPUT_MODES["motors"])
    elif motors and not vehicle.motors and simulator == "sim-bridge":
        raise ScenarioError(source, "allocation.output", 'the "rigid" vehicle takes thrust and '
                            'torque: output "motors" needs vehicle.model = "rotors"')
    problem = allocation_problem(full)
    if problem:
        raise ScenarioError(source, "allocation.rotors", problem)


def _initial(source: str, doc: dict) -> tuple[VehicleState, bool]:
    ini = _table(source, doc, "initial", {"r", "v", "eta", "omega", "stand"})
    z = [0.0, 0.0, 0.0]
    eta = _vec3(source, "initial.eta", ini.get("eta", z))
    if abs(eta[1]) >= math.pi / 2:
        raise ScenarioError(source, "initial.eta[1]", "pitch must satisfy |theta| < pi/2 "
                            "(Assumption 3)")
    initial = make_state(_vec3(source, "initial.r", ini.get("r", z)),
                         _vec3(source, "initial.v", ini.get("v", z)), eta,
                         _vec3(source, "initial.omega", ini.get("omega", z)))
    if initial.z < GROUND_Z:
        raise ScenarioError(source, "initial.r[2]", f"the vehicle must start on or above the "
                            f"ground plane z = {GROUND_Z:g} m (ENU, up), got {initial.z:g}")
    stand = ini.get("stand", False)
    if not isinstance(stand, bool):
        raise ScenarioError(source, "initial.stand", f"must be true or false, got {stand!r}")
    return initial, stand


def _speed(vals: _Values, doc: dict) -> None:
    spd = _table(vals.source, doc, "speed", _section_keys("speed"))
    for k, x in spd.items():
        if k != "mode":
            vals.put(f"speed.{k}", x)
        elif x in ptable.SPEED_MODES:
            vals.values["SPD_MODE"] = float(ptable.SPEED_MODES[x])
        else:
            raise ScenarioError(vals.source, "speed.mode", f"must be 'rate' or 'speed', got {x!r}")


def _path_term(vals: _Values, axis: str, i: int, term: Any) -> None:
    source = vals.source
    base = f"path.{axis}.terms.{i}"
    where = f"path.{axis}.terms[{i}]"
    if not isinstance(term, dict):
        raise ScenarioError(source, where, "must be a table {f, a, b, c}")
    _keys(source, where, term, ("f", "a", "b", "c"))
    f = term.get("f")
    if f not in ptable.FUNCTION_CODES or f == "off":
        names = ", ".join(n for n in ptable.FUNCTION_CODES if n != "off")
        raise ScenarioError(source, f"{where}.f", f"must be one of {names}, got {f!r}")
    vals.values[ptable.BY_KEY[f"{base}.f"].name] = float(ptable.FUNCTION_CODES[f])
    for k in ("a", "b", "c"):
        vals.put(f"{base}.{k}", term.get(k, 0.0), where=f"{where}.{k}")


def _path_axis(vals: _Values, axis: str, ax: Any) -> None:
    source = vals.source
    if not isinstance(ax, dict):
        raise ScenarioError(source, f"path.{axis}", "must be a table with const and terms")
    _keys(source, f"path.{axis}", ax, ("const", "terms"))
    vals.put(f"path.{axis}.const", ax.get("const", 0.0))
    terms = ax.get("terms", [])
    if not isinstance(terms, list):
        raise ScenarioError(source, f"path.{axis}.terms", "must be a list of tables")
    if len(terms) > ptable.MAX_TERMS:
        raise ScenarioError(source, f"path.{axis}.terms",
                            f"at most {ptable.MAX_TERMS} terms per axis, got {len(terms)}")
    for i in range(ptable.MAX_TERMS):
        if i < len(terms):
            _path_term(vals, axis, i, terms[i])
        else:  # unused slots are switched off
            vals.values[ptable.BY_KEY[f"path.{axis}.terms.{i}.f"].name] = 0.0


def _path(vals: _Values, doc: dict) -> None:
    pth = _table(vals.source, doc, "path", {"min_drho", "check_span", *ptable.AXES})
    for k in ("min_drho", "check_span"):
        if k in pth:
            vals.put(f"path.{k}", pth[k])
    for axis in ptable.AXES:
        if axis in pth:
            _path_axis(vals, axis, pth[axis])


def _full_table(vals: _Values) -> dict[str, float]:
    """Every parameter (defaults where the file says nothing), checked as a whole table."""
    source = vals.source
    errs = ptable.validate(vals.values)
    if errs:
        raise ScenarioError(source, "limits", errs[0])
    full = ptable.defaults()
    full.update(vals.values)
    if not (full["LIM_KHAT_MIN"] <= full["MAN_KHAT0"] <= full["LIM_KHAT_MAX"]):
        raise ScenarioError(source, "controller.k_hat0", f"{full['MAN_KHAT0']!r} is outside "
                            f"[k_hat_min, k_hat_max] = [{full['LIM_KHAT_MIN']:g}, "
                            f"{full['LIM_KHAT_MAX']:g}]")
    problem = path_problem(full)
    if problem:
        raise ScenarioError(source, "path", problem)
    return full


def _waypoint(source: str, i: int, w: Any) -> tuple[tuple[float, float, float], float | None]:
    where = f"mission.waypoints[{i}]"
    if not isinstance(w, dict):
        raise ScenarioError(source, where, "must be a table {x, y, z[, speed]}")
    _keys(source, where, w, ("x", "y", "z", "speed"))
    x, y, z = (_number(source, f"{where}.{k}", w.get(k)) for k in ("x", "y", "z"))
    sp = w.get("speed")
    return (x, y, z), (None if sp is None else _number(source, f"{where}.speed", sp,
                                                       positive=True))


def _mission(vals: _Values, doc: dict) -> tuple:
    """The [mission] section: its MIS_ values, and the waypoints (checked as the firmware's
    upload checks them: capacity, then the flight plan)."""
    source = vals.source
    mis = _table(source, doc, "mission", _section_keys("mission") | {"waypoints"})
    for k, x in mis.items():
        if k != "waypoints":
            vals.put(f"mission.{k}", x)
    if "mission" not in doc or "waypoints" not in mis:  # MIS_ values alone
        return ()
    wps = mis.get("waypoints")
    if not isinstance(wps, list) or len(wps) < 2:
        raise ScenarioError(source, "mission.waypoints", "must be a list of at least 2 "
                            "waypoints {x, y, z[, speed]}")
    waypoints = tuple(_waypoint(source, i, w) for i, w in enumerate(wps))
    try:
        items = [MissionItem.coerce(it) for it in mission_items(waypoints)]
    except ValueError as e:
        raise ScenarioError(source, "mission.waypoints", str(e)) from None
    if len(items) > MAX_MISSION_ITEMS:
        raise ScenarioError(source, "mission.waypoints", f"{len(items)} mission items, more "
                            f"than the firmware stores ({MAX_MISSION_ITEMS})")
    full = ptable.defaults()
    full.update(vals.values)
    plan = build_plan(items, full)
    if isinstance(plan, str):
        raise ScenarioError(source, "mission", plan)
    return waypoints


def _run(source: str, doc: dict) -> tuple[float, float, str, str]:
    run = _table(source, doc, "run", {"duration", "rate", "simulator", "end"})
    duration = _number(source, "run.duration", run.get("duration", 200.0), positive=True)
    rate = _number(source, "run.rate", run.get("rate", 500.0), positive=True)
    if not RATE_HZ[0] <= rate <= RATE_HZ[1]:
        raise ScenarioError(source, "run.rate", f"must be within [{RATE_HZ[0]:g}, "
                            f"{RATE_HZ[1]:g}] Hz, got {rate:g}")
    choice = []
    for key, allowed in (("simulator", SIMULATORS), ("end", ENDS)):
        x = run.get(key, allowed[0])
        if x not in allowed:
            raise ScenarioError(source, f"run.{key}", f"must be one of "
                                f"{', '.join(map(repr, allowed))}, got {x!r}")
        choice.append(x)
    return duration, rate, choice[0], choice[1]


def _text(source: str, doc: dict, key: str, default: str) -> str:
    v = doc.get(key, default)
    if not isinstance(v, str):
        raise ScenarioError(source, key, "must be a string")
    return v


def parse_scenario(doc: dict, source: str) -> Scenario:
    """Validate a parsed TOML document and build the Scenario. Raises ScenarioError."""
    _keys(source, "", doc, TOP_KEYS)
    name = _text(source, doc, "name", FsPath(source).stem)
    desc = _text(source, doc, "description", "")
    vehicle = _plant(source, doc)
    wind = _wind(source, doc, vehicle)
    initial, stand = _initial(source, doc)
    vals = _Values(source, ptable.BY_KEY)
    for section in ("controller", "limits", "yaw", "landing", "battery", "modes", "rtl"):
        vals.section(doc, section)
    _speed(vals, doc)
    _path(vals, doc)
    _allocation(vals, doc)
    full = _full_table(vals)
    waypoints = _mission(vals, doc)
    full.update(vals.values)
    if not waypoints:  # the PTH_ path is flown: its tilt and thrust demand (the start check)
        problem = path_flyability(full)
        if problem:
            raise ScenarioError(source, "path", problem)
    duration, rate, simulator, end = _run(source, doc)
    _output(source, full, vehicle, simulator, doc)
    return Scenario(name=name, source=source, plant=vehicle.params, initial=initial,
                    params=full, duration=duration, rate=rate, description=desc,
                    waypoints=waypoints, stand=stand, vehicle=vehicle, wind=wind,
                    simulator=simulator, end=end)
