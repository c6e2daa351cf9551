"""A campaign's spec file: which scenario, how many runs, what each run changes. Checked whole
before anything runs; a problem is one SpecError naming the field (``gcs campaign`` exits 2
and writes nothing).

    scenario = "paper"     # built-in name or scenario file (relative to the spec's folder)
    runs = 200             # Monte Carlo draws (per grid point when [grid] is present)
    seed = 1               # draw d of every grid point: numpy default_rng(run_seed(seed, d))
    mode = "simulate"      # or "sitl": fcu and sim-bridge processes in lockstep
    transient = 50.0       # metrics over t >= transient [s] (default: as gcs simulate,
                           # min(50 s, a quarter of the duration))
    batch = true           # mode simulate: fly runs together as arrays (default true)
    chunk = 1000           # runs per batch (a job of a worker)
    [override]             # fixed changes, by the scenario file's dotted keys
    "run.duration" = 100.0
    [vary]                 # per-run draws (groundstation.campaign.draws)
    "vehicle.m" = { uniform = [1.0, 3.0] }
    [grid]                 # crossed with the draws: every grid point gets the same draws
    "controller.p" = [0.01, 0.05]

Keys may be written quoted ("vehicle.m") or as TOML dotted keys (vehicle.m). Run r of a
campaign with R runs per grid point is draw r mod R at grid point r div R (grid points in the
order of itertools.product over the [grid] keys as listed).
"""

from __future__ import annotations

import copy
import itertools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.analysis.batch import CHUNK
from groundstation.campaign import keys as K
from groundstation.campaign.draws import KINDS, Draw, args_problem, run_seed, support
from groundstation.errors import UsageError
from sim_bridge.scenario import ScenarioError, parse_scenario, resolve

TOP_KEYS = ("scenario", "runs", "seed", "mode", "transient", "batch", "chunk", "override",
            "vary", "grid")
MODES = ("simulate", "sitl")
MAX_RUNS = 10_000_000


class SpecError(UsageError):
    """A campaign spec is unusable; ``field`` names the offending entry."""

    def __init__(self, source: str, field: str, message: str) -> None:
        self.source = source
        self.field = field
        self.message = message
        super().__init__(f"campaign {source}: {field}: {message}")


@dataclass(frozen=True)
class RunPlan:
    """One run: its index, the seed of its draws, and every key it sets (draws, then grid)."""

    run: int
    seed: int
    values: dict[str, Any]


@dataclass(frozen=True)
class CampaignSpec:
    """A checked spec. ``doc`` is the scenario document with the overrides in it; ``raw`` the
    spec and the scenario as read (what a stored campaign is compared against)."""

    source: str
    scenario_source: str
    doc: dict
    runs: int
    seed: int
    mode: str
    transient: float | None
    vary: tuple[Draw, ...]
    grid: tuple[tuple[str, tuple], ...]
    raw: dict = field(repr=False)
    batch: bool = True
    chunk: int = CHUNK

    @property
    def grid_points(self) -> int:
        return math.prod(len(v) for _, v in self.grid)

    @property
    def total(self) -> int:
        """Runs in all: draws times grid points."""
        return self.runs * self.grid_points

    @property
    def varied(self) -> list[str]:
        """The keys a run sets: the drawn ones, then the grid's."""
        return [d.key for d in self.vary] + [k for k, _ in self.grid]

    def plan(self, run: int) -> RunPlan:
        """Run ``run``'s seed and values (module doc: draw run mod R at grid point run div R)."""
        g, d = divmod(run, self.runs)
        seed = run_seed(self.seed, d)
        rng = np.random.default_rng(seed)
        values = {dr.key: dr.sample(rng) for dr in self.vary}
        point = next(itertools.islice(itertools.product(*(v for _, v in self.grid)), g, None))
        values.update(zip((k for k, _ in self.grid), point))
        return RunPlan(run, seed, values)

    def scenario_doc(self, values: dict[str, Any]) -> dict:
        """The scenario document of a run that sets ``values`` (a copy; not yet validated)."""
        doc = copy.deepcopy(self.doc)
        for key, value in values.items():
            K.set_key(doc, key, value)
        return doc


def load_spec(path: str) -> CampaignSpec:
    """Read and check a spec file; raises SpecError."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except OSError as e:
        raise SpecError(path, "file", f"cannot read: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise SpecError(path, "file", f"not UTF-8: {e}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SpecError(path, "file", f"not valid TOML: {e}") from None
    return parse_spec(doc, path, p.parent)


def parse_spec(doc: dict, source: str, folder: Path) -> CampaignSpec:
    """Check a parsed spec document; ``folder`` is where a relative scenario file is."""
    for k in doc:
        if k not in TOP_KEYS:
            raise SpecError(source, k, f"unknown key (expected one of: {', '.join(TOP_KEYS)})")
    runs = _integer(source, doc, "runs", 1, 1)
    seed = _integer(source, doc, "seed", 0, 0)
    mode = doc.get("mode", "simulate")
    if mode not in MODES:
        raise SpecError(source, "mode", f"must be one of {', '.join(MODES)}, got {mode!r}")
    transient = _transient(source, doc)
    batch = doc.get("batch", True)
    if not isinstance(batch, bool):
        raise SpecError(source, "batch", f"must be true or false, got {batch!r}")
    chunk = _integer(source, doc, "chunk", CHUNK, 1)
    override = _override(source, doc)
    vary = _vary(source, doc)
    grid = _grid(source, doc)
    _no_overlap(source, override, [d.key for d in vary], [k for k, _ in grid])
    label, base = _base_doc(source, doc, folder)
    scenario_doc = _with_overrides(source, label, copy.deepcopy(base), override)
    raw = {"spec": {k: v for k, v in doc.items() if k not in ("batch", "chunk")},
           "scenario": base}  # how runs are flown is not which campaign it is
    spec = CampaignSpec(source, label, scenario_doc, runs, seed, mode, transient, vary, grid,
                        raw, batch, chunk)
    if spec.total > MAX_RUNS:
        raise SpecError(source, "runs", f"{spec.total} runs in all, more than {MAX_RUNS}")
    _settable(spec)
    return spec


def _integer(source: str, doc: dict, key: str, default: int, lo: int) -> int:
    x = doc.get(key, default)
    if isinstance(x, bool) or not isinstance(x, int) or x < lo:
        raise SpecError(source, key, f"must be an integer >= {lo}, got {x!r}")
    return x


def _transient(source: str, doc: dict) -> float | None:
    x = doc.get("transient")
    if x is None:
        return None
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0:
        raise SpecError(source, "transient", f"must be a number of seconds >= 0, got {x!r}")
    return float(x)


def _table(source: str, doc: dict, name: str) -> dict:
    t = doc.get(name, {})
    if not isinstance(t, dict):
        raise SpecError(source, name, "must be a table of scenario keys")
    return t


def _flatten(source: str, where: str, table: dict, prefix: str = "") -> dict[str, Any]:
    """``{dotted key: value}`` of a table whose keys are quoted ("vehicle.m") or TOML dotted
    (vehicle.m, a nested table) alike: a table is a value (a distribution) at a scenario key,
    or a table naming a distribution, a nesting of keys otherwise."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        full = f"{prefix}{k}"
        if isinstance(v, dict) and K.key_info(full) is None and not set(v) & set(KINDS):
            items = _flatten(source, where, v, f"{full}.")
        else:
            items = {full: v}
        for kk, vv in items.items():
            if kk in out:
                raise SpecError(source, f"{where}.{kk}", "given twice")
            out[kk] = vv
    return out


def _known(source: str, where: str, key: str) -> K.KeyInfo:
    info = K.key_info(key)
    if info is None:
        raise SpecError(source, f"{where}.{key}", "unknown key: not a scenario key (e.g. "
                        "vehicle.m, initial.r, initial.r.2, controller.c1, limits.tilt_max, "
                        "path.x.terms.0.a, speed.amp, run.duration; see docs/campaigns.md)")
    return info


def _checked_value(source: str, where: str, key: str, value: Any) -> None:
    problem = K.value_problem(key, value)
    if problem:
        raise SpecError(source, f"{where}.{key}", problem)


def _override(source: str, doc: dict) -> dict[str, Any]:
    out = _flatten(source, "override", _table(source, doc, "override"))
    for key, value in out.items():
        _known(source, "override", key)
        _checked_value(source, "override", key, value)
    return out


def _vary(source: str, doc: dict) -> tuple[Draw, ...]:
    table = _flatten(source, "vary", _table(source, doc, "vary"))
    return tuple(_draw(source, key, d) for key, d in table.items())


def _draw(source: str, key: str, d: Any) -> Draw:
    where = f"vary.{key}"
    info = _known(source, "vary", key)
    if not isinstance(d, dict) or len(d) != 1 or next(iter(d)) not in KINDS:
        raise SpecError(source, where, f"must be one distribution {{kind = [...]}} with kind "
                        f"one of {', '.join(KINDS)}, got {d!r}")
    kind, args = next(iter(d.items()))
    if kind != "choice" and info.kind not in ("number", "vector"):
        raise SpecError(source, where, f"{kind} draws numbers; a {info.kind} key takes a "
                        "choice")
    problem = args_problem(kind, args, info.kind == "vector")
    if problem:
        raise SpecError(source, where, problem)
    draw = Draw(key, kind, tuple(args))
    for value in support(draw):
        _checked_value(source, "vary", key, value)
    return draw


def _grid(source: str, doc: dict) -> tuple[tuple[str, tuple], ...]:
    table = _flatten(source, "grid", _table(source, doc, "grid"))
    out = []
    for key, values in table.items():
        _known(source, "grid", key)
        if not isinstance(values, list) or not values:
            raise SpecError(source, f"grid.{key}", f"must be a non-empty list of values, got "
                            f"{values!r}")
        for v in values:
            _checked_value(source, "grid", key, v)
        out.append((key, tuple(values)))
    return tuple(out)


def _no_overlap(source: str, override: dict, vary: list[str], grid: list[str]) -> None:
    """A key (or a vector and one of its components) is set by one table only."""
    seen: dict[str, str] = {}
    for where, ks in (("override", list(override)), ("vary", vary), ("grid", grid)):
        for key in ks:
            for other, other_where in seen.items():
                if key == other or key.startswith(other + ".") or other.startswith(key + "."):
                    raise SpecError(source, f"{where}.{key}", f"also set by {other_where}."
                                    f"{other}: a key is set in one place")
            seen[key] = where


def _base_doc(source: str, doc: dict, folder: Path) -> tuple[str, dict]:
    name = doc.get("scenario")
    if not isinstance(name, str) or not name:
        raise SpecError(source, "scenario", "must name a built-in scenario or a .toml file")
    local = folder / name
    spec = str(local) if (name.endswith(".toml") or local.exists()) else name
    try:
        label, data = resolve(spec)
        return label, tomllib.loads(data.decode("utf-8"))
    except ScenarioError as e:
        raise SpecError(source, "scenario", e.message) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise SpecError(source, "scenario", f"{spec}: not valid TOML: {e}") from None


def _with_overrides(source: str, label: str, sdoc: dict, override: dict) -> dict:
    """The scenario document with the overrides, validated as a file would be (the scenario
    alone first, so that a problem is blamed on the file or on the overrides rightly)."""
    _parsed(source, "scenario", label, sdoc, {})
    for key, value in override.items():
        try:
            K.set_key(sdoc, key, value)
        except ValueError as e:
            raise SpecError(source, f"override.{key}", str(e)) from None
    if override:
        _parsed(source, "override", label, sdoc, override)
    return sdoc


def _parsed(source: str, where: str, label: str, sdoc: dict, override: dict) -> None:
    try:
        parse_scenario(copy.deepcopy(sdoc), label)
    except ScenarioError as e:
        key = next((k for k in override if _names(e.field, k)), None)
        raise SpecError(source, f"override.{key}" if key else where,
                        f"{e.field}: {e.message}") from None


def _names(scenario_field: str, key: str) -> bool:
    """True if a scenario error's field (``initial.r[2]``) is about dotted ``key``."""
    f = scenario_field.replace("[", ".").replace("]", "")
    return f == key or f.startswith(key + ".") or key.startswith(f + ".")


def _settable(spec: CampaignSpec) -> None:
    """Every varied key can be put into the scenario document (its list entries exist)."""
    values = spec.plan(0).values
    for key, value in values.items():
        where = "vary" if key in {d.key for d in spec.vary} else "grid"
        try:
            K.set_key(copy.deepcopy(spec.doc), key, value)
        except ValueError as e:
            raise SpecError(spec.source, f"{where}.{key}", str(e)) from None
