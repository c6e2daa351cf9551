"""Scenario files: the vehicle, its initial state, the controller parameters and the run.

A scenario is a TOML file; ``paper`` names the one shipped with the package (the paper's
Section 5). The controller part maps one-to-one onto the parameter table (fcu.params): each
table row's ``key`` is where its value sits in the file. ``load_scenario`` validates the whole
file and raises ScenarioError naming the first bad field; nothing is run or written before that.

Sections:
  [vehicle]    m [kg], g [m/s^2], J = [Jxx, Jyy, Jzz] [kg m^2]  (the plant; the firmware never
               sees m)
  [initial]    r [m], v [m/s] (ENU), eta [rad] (ZYX Euler), omega [rad/s] (FLU body rates)
  [controller] c1 c2 c3 c4 d1 lambda gamma p kappa2 kappa3 k_hat0 rho0 g J
  [limits]     k_hat_min k_hat_max thrust_min thrust_max tilt_max theta_max fz_min
  [path]       min_drho check_span, and [path.x|y|z] const, terms = [{f, a, b, c}, ...]
  [speed]      mode ("rate" | "speed") amp omega phase bias
  [yaw]        amp omega phase bias
  [landing]    speed ground_z (the gcs-loss action "land" and MAV_CMD_NAV_LAND)
  [mission]    speed speed_max blend end_ramp reach, and waypoints = [{x, y, z, speed}, ...]
               (ENU metres; speed [m/s], optional, from that waypoint on): fly a waypoint
               spline (uploaded with the mission protocol) instead of the [path] terms
  [run]        duration [s], rate [Hz]
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path as FsPath
from typing import Any

from fcu import params as ptable
from sim_bridge.plant import GROUND_Z, PlantParams, State, make_state

TOP_KEYS = {"name", "description", "vehicle", "initial", "controller", "limits", "path", "speed",
            "yaw", "landing", "mission", "run"}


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
    initial: State
    params: dict[str, float] = field(default_factory=dict)
    duration: float = 200.0
    rate: float = 500.0
    description: str = ""
    #: waypoint mission: ((east, north, up) [m], speed from this waypoint on [m/s] or None)
    waypoints: tuple[tuple[tuple[float, float, float], float | None], ...] = ()

    def mission_items(self) -> list:
        """The mission as MAVLink items: NAV_WAYPOINT (MAV_FRAME_LOCAL_ENU) per waypoint, and a
        DO_CHANGE_SPEED after each waypoint that sets a speed."""
        from pymavlink.dialects.v20 import common as M

        from fcu.modules.gcs.mission_server import MissionItem

        items = []
        for (e, n, u), speed in self.waypoints:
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


def _table(source: str, doc: dict, name: str, allowed: set[str]) -> dict:
    t = doc.get(name, {})
    if not isinstance(t, dict):
        raise ScenarioError(source, name, "must be a table")
    for k in t:
        if k not in allowed:
            raise ScenarioError(source, f"{name}.{k}", f"unknown key (expected one of: "
                                f"{', '.join(sorted(allowed))})")
    return t


def _section_keys(section: str) -> set[str]:
    """Scenario keys of one section of the parameter table (vectors collapsed: J.0 -> J)."""
    keys = set()
    for p in ptable.PARAMS:
        parts = p.key.split(".")
        if parts[0] == section:
            keys.add(parts[1])
    return keys


def parse_scenario(doc: dict, source: str) -> Scenario:
    """Validate a parsed TOML document and build the Scenario. Raises ScenarioError."""
    for k in doc:
        if k not in TOP_KEYS:
            raise ScenarioError(source, k, f"unknown key (expected one of: "
                                f"{', '.join(sorted(TOP_KEYS))})")
    name = doc.get("name", FsPath(source).stem)
    if not isinstance(name, str):
        raise ScenarioError(source, "name", "must be a string")
    desc = doc.get("description", "")
    if not isinstance(desc, str):
        raise ScenarioError(source, "description", "must be a string")

    veh = _table(source, doc, "vehicle", {"m", "g", "J"})
    plant = PlantParams(
        m=_number(source, "vehicle.m", veh.get("m", 2.0), positive=True),
        g=_number(source, "vehicle.g", veh.get("g", 9.8), positive=True),
        J=_vec3(source, "vehicle.J", veh.get("J", [0.005, 0.005, 0.005]), positive=True),
    )
    ini = _table(source, doc, "initial", {"r", "v", "eta", "omega"})
    z = [0.0, 0.0, 0.0]
    eta = _vec3(source, "initial.eta", ini.get("eta", z))
    if abs(eta[1]) >= math.pi / 2:
        raise ScenarioError(source, "initial.eta[1]", "pitch must satisfy |theta| < pi/2 "
                            "(Assumption 3)")
    initial = make_state(_vec3(source, "initial.r", ini.get("r", z)),
                         _vec3(source, "initial.v", ini.get("v", z)), eta,
                         _vec3(source, "initial.omega", ini.get("omega", z)))
    if initial[2] < GROUND_Z:
        raise ScenarioError(source, "initial.r[2]", f"the vehicle must start on or above the "
                            f"ground plane z = {GROUND_Z:g} m (ENU, up), got {initial[2]:g}")

    values: dict[str, float] = {}

    def put(key: str, x: Any) -> None:
        p = ptable.BY_KEY[key]
        if p.kind == "i" and isinstance(x, str):
            raise ScenarioError(source, key, f"must be a number, got {x!r}")
        xv = _number(source, key, x)
        reason = p.check(xv)
        if reason:
            raise ScenarioError(source, key, reason)
        values[p.name] = xv

    for section in ("controller", "limits", "yaw", "landing"):
        t = _table(source, doc, section, _section_keys(section))
        for k, x in t.items():
            if isinstance(x, list):
                if not any(f"{section}.{k}.{i}" in ptable.BY_KEY for i in range(3)):
                    raise ScenarioError(source, f"{section}.{k}", "must be a number")
                for i, e in enumerate(_vec3(source, f"{section}.{k}", x)):
                    put(f"{section}.{k}.{i}", e)
            else:
                if f"{section}.{k}" not in ptable.BY_KEY:
                    raise ScenarioError(source, f"{section}.{k}", "must be a list of 3 numbers")
                put(f"{section}.{k}", x)

    spd = _table(source, doc, "speed", _section_keys("speed"))
    for k, x in spd.items():
        if k == "mode":
            if x not in ptable.SPEED_MODES:
                raise ScenarioError(source, "speed.mode", f"must be 'rate' or 'speed', got {x!r}")
            values["SPD_MODE"] = float(ptable.SPEED_MODES[x])
        else:
            put(f"speed.{k}", x)

    pth = _table(source, doc, "path", {"min_drho", "check_span", *ptable.AXES})
    for k in ("min_drho", "check_span"):
        if k in pth:
            put(f"path.{k}", pth[k])
    for axis in ptable.AXES:
        if axis not in pth:
            continue
        ax = pth[axis]
        if not isinstance(ax, dict):
            raise ScenarioError(source, f"path.{axis}", "must be a table with const and terms")
        for k in ax:
            if k not in ("const", "terms"):
                raise ScenarioError(source, f"path.{axis}.{k}", "unknown key (expected one of: "
                                    "const, terms)")
        put(f"path.{axis}.const", ax.get("const", 0.0))
        terms = ax.get("terms", [])
        if not isinstance(terms, list):
            raise ScenarioError(source, f"path.{axis}.terms", "must be a list of tables")
        if len(terms) > ptable.MAX_TERMS:
            raise ScenarioError(source, f"path.{axis}.terms",
                                f"at most {ptable.MAX_TERMS} terms per axis, got {len(terms)}")
        for i in range(ptable.MAX_TERMS):
            base = f"path.{axis}.terms.{i}"
            if i >= len(terms):  # unused slots are switched off
                values[ptable.BY_KEY[f"{base}.f"].name] = 0.0
                continue
            term = terms[i]
            where = f"path.{axis}.terms[{i}]"
            if not isinstance(term, dict):
                raise ScenarioError(source, where, "must be a table {f, a, b, c}")
            for k in term:
                if k not in ("f", "a", "b", "c"):
                    raise ScenarioError(source, f"{where}.{k}", "unknown key (expected one of: "
                                        "f, a, b, c)")
            f = term.get("f")
            if f not in ptable.FUNCTION_CODES or f == "off":
                names = ", ".join(n for n in ptable.FUNCTION_CODES if n != "off")
                raise ScenarioError(source, f"{where}.f", f"must be one of {names}, got {f!r}")
            values[ptable.BY_KEY[f"{base}.f"].name] = float(ptable.FUNCTION_CODES[f])
            for k in ("a", "b", "c"):
                try:
                    put(f"{base}.{k}", term.get(k, 0.0))
                except ScenarioError as e:
                    raise ScenarioError(source, f"{where}.{k}", e.message) from None

    errs = ptable.validate(values)
    if errs:
        raise ScenarioError(source, "limits", errs[0])
    full = ptable.defaults()
    full.update(values)
    if not (full["LIM_KHAT_MIN"] <= full["MAN_KHAT0"] <= full["LIM_KHAT_MAX"]):
        raise ScenarioError(source, "controller.k_hat0", f"{full['MAN_KHAT0']!r} is outside "
                            f"[k_hat_min, k_hat_max] = [{full['LIM_KHAT_MIN']:g}, "
                            f"{full['LIM_KHAT_MAX']:g}]")
    problem = ptable.path_problem(full)
    if problem:
        raise ScenarioError(source, "path", problem)

    waypoints = []
    mis = _table(source, doc, "mission", _section_keys("mission") | {"waypoints"})
    for k, x in mis.items():
        if k != "waypoints":
            put(f"mission.{k}", x)
    if "mission" in doc:
        full.update(values)
        wps = mis.get("waypoints")
        if not isinstance(wps, list) or len(wps) < 2:
            raise ScenarioError(source, "mission.waypoints", "must be a list of at least 2 "
                                "waypoints {x, y, z[, speed]}")
        for i, w in enumerate(wps):
            where = f"mission.waypoints[{i}]"
            if not isinstance(w, dict):
                raise ScenarioError(source, where, "must be a table {x, y, z[, speed]}")
            for k in w:
                if k not in ("x", "y", "z", "speed"):
                    raise ScenarioError(source, f"{where}.{k}", "unknown key (expected one "
                                        "of: x, y, z, speed)")
            pos = tuple(_number(source, f"{where}.{k}", w.get(k)) for k in ("x", "y", "z"))
            sp = w.get("speed")
            if sp is not None:
                sp = _number(source, f"{where}.speed", sp, positive=True)
            waypoints.append((pos, sp))
        from fcu.modules.gcs.mission_server import MissionItem
        from fcu.modules.navigator.mission import build_plan

        items = Scenario("", source, plant, initial, waypoints=tuple(waypoints)).mission_items()
        try:
            items = [MissionItem.coerce(it) for it in items]
        except ValueError as e:
            raise ScenarioError(source, "mission.waypoints", str(e)) from None
        plan = build_plan(items, full)
        if isinstance(plan, str):
            raise ScenarioError(source, "mission", plan)

    if not waypoints:  # the PTH_ path is flown: its tilt and thrust demand (the firmware's
        full.update(values)  # start check, fcu.params.path_flyability)
        problem = ptable.path_flyability(full)
        if problem:
            raise ScenarioError(source, "path", problem)

    run = _table(source, doc, "run", {"duration", "rate"})
    duration = _number(source, "run.duration", run.get("duration", 200.0), positive=True)
    rate = _number(source, "run.rate", run.get("rate", 500.0), positive=True)
    full.update(values)
    return Scenario(name=name, source=source, plant=plant, initial=initial, params=full,
                    duration=duration, rate=rate, description=desc,
                    waypoints=tuple(waypoints))
