"""The layers of docs/architecture.md, held by the import graph: every import (at module level
or inside a function) of every module of fcu/, sim_bridge/ and groundstation/ points to the
same or a lower layer, no module imports a cycle, the top-level packages depend one way
(fcu <- sim_bridge <- groundstation), nothing imports the gcs CLI, and the pure libraries do
no I/O (no sockets, processes, clocks, files or MAVLink)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("fcu", "sim_bridge", "groundstation")

#: lowest first; a module belongs to the first layer with a prefix of its dotted name
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("pure", ("fcu.contracts", "fcu.frames", "fcu.params", "fcu.xp", "fcu.control",
              "fcu.reference", "sim_bridge.plant", "sim_bridge.rotors", "sim_bridge.wind",
              "sim_bridge.model")),
    ("infrastructure", ("fcu.mavlink", "fcu.platform")),
    ("firmware modules", ("fcu.modules", "sim_bridge.faults")),
    ("schema, analysis, client", ("sim_bridge.scenario", "groundstation.analysis",
                                  "groundstation.client", "groundstation.errors")),
    ("processes and commands", ("fcu.app", "sim_bridge.bridge", "sim_bridge.rotorpy_runner",
                                "groundstation.launcher",
                                "groundstation.link_options", "groundstation.run_options",
                                "groundstation.commands", "groundstation.modes",
                                "groundstation.watch",
                                "groundstation.offline", "groundstation.sitl",
                                "groundstation.bench", "groundstation.scaling",
                                "groundstation.bench_command", "groundstation.campaign")),
    ("cli", ("groundstation.cli",)),
)
PACKAGE_ORDER = {"fcu": 0, "sim_bridge": 1, "groundstation": 2}
#: what a pure library must not import (I/O, processes, clocks, the wire)
IMPURE = ("socket", "select", "subprocess", "threading", "signal", "time", "os", "sys",
          "pathlib", "io", "tempfile", "shutil", "pymavlink", "asyncio", "multiprocessing")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def all_modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            out[module_name(path)] = path
    return out


MODULES = all_modules()


def resolve(name: str) -> str | None:
    """The project module an import names (the longest known prefix), or None (third party)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def imports_of(mod: str) -> set[str]:
    """Every module ``mod`` imports, anywhere in its body (dotted names, relative resolved)."""
    path = MODULES[mod]
    tree = ast.parse(path.read_text(), str(path))
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)  # "from pkg import module"
    return out


def project_imports(mod: str) -> set[str]:
    found = {resolve(n) for n in imports_of(mod)}
    return {m for m in found if m is not None and m != mod}


def layer_of(mod: str) -> int:
    for i, (_, prefixes) in enumerate(LAYERS):
        if any(mod == p or mod.startswith(p + ".") for p in prefixes):
            return i
    raise AssertionError(f"{mod} is in no layer of docs/architecture.md: add it to LAYERS")


def test_every_module_has_a_layer():
    assert len(MODULES) > 60 and "fcu.app" in MODULES  # the walk found the tree
    for mod in MODULES:
        if mod in PACKAGES:
            continue  # the package __init__ files
        layer_of(mod)


def test_no_upward_import():
    bad = []
    for mod in MODULES:
        if mod in PACKAGES:
            continue
        for dep in project_imports(mod):
            if dep in PACKAGES:
                continue
            if layer_of(dep) > layer_of(mod):
                bad.append(f"{mod} ({LAYERS[layer_of(mod)][0]}) imports {dep} "
                           f"({LAYERS[layer_of(dep)][0]})")
    assert not bad, "\n".join(bad)


def test_top_level_packages_depend_one_way():
    bad = []
    for mod in MODULES:
        for dep in project_imports(mod):
            a, b = mod.split(".")[0], dep.split(".")[0]
            if PACKAGE_ORDER[b] > PACKAGE_ORDER[a]:
                bad.append(f"{mod} imports {dep}")
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    graph = {m: project_imports(m) for m in MODULES}
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                cycle = stack[stack.index(d):] + [d]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_nothing_imports_the_cli():
    users = [m for m in MODULES if "groundstation.cli" in project_imports(m)]
    tests = [str(p.relative_to(ROOT)) for p in (ROOT / "tests").rglob("*.py")
             if "groundstation.cli" in {resolve(n) for n in imports_of_file(p)}]
    assert not users and not tests, users + tests


def imports_of_file(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def test_pure_libraries_do_no_io():
    bad = []
    for mod in MODULES:
        if mod in PACKAGES or layer_of(mod) != 0:
            continue
        for name in imports_of(mod):
            top = name.split(".")[0]
            if top in IMPURE:
                bad.append(f"{mod} imports {name}")
    assert not bad, "\n".join(bad)


def test_the_checker_sees_imports_inside_functions():
    """The walk is not fooled by a function-level import (the kind that hid the old cycles):
    sim_bridge.bridge imports its scenario inside main()."""
    assert "sim_bridge.scenario" in project_imports("sim_bridge.bridge")
    assert layer_of("sim_bridge.scenario") < layer_of("sim_bridge.bridge")
