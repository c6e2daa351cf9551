"""The test tiers and the shared fixtures.

Tiers, one folder each; every test is marked with its folder's name, so ``-m unit`` selects
the same tests as ``tests/unit`` (the markers are registered in pyproject.toml):

    tests/unit         pure functions and in-process objects: no process is started (UDP
                       sockets in this process are fine); the fast tier
    tests/integration  one component over real sockets, or one process of the stack on its own
    tests/e2e          the whole stack: fcu and sim-bridge processes together, gcs sitl, MAVProxy,
                       flights, crash/flood/fuzz against a flying stack, benchmarks

What the tests share lives in the package tests.harness; no test module imports another.
Test modules are imported under their rootdir-relative names (tests.unit.test_landing,
tests.e2e.test_landing; pyproject.toml sets --import-mode=importlib), so a file split by tier
keeps one base name in each folder.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

_ROOTDIR = str(Path(__file__).resolve().parents[1])
if _ROOTDIR not in sys.path:  # ``tests`` is a package of the rootdir, with bare ``pytest`` too
    sys.path.insert(0, _ROOTDIR)

TIERS = ("unit", "integration", "e2e")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark every test with the tier of its folder (tests/<tier>/...)."""
    tests = Path(__file__).resolve().parent
    for item in items:
        try:
            tier = item.path.resolve().relative_to(tests).parts[0]
        except ValueError:
            tier = None
        if tier not in TIERS:
            raise pytest.UsageError(f"{item.nodeid}: every test belongs in one tier folder, "
                                    f"tests/{{{','.join(TIERS)}}}/")
        item.add_marker(getattr(pytest.mark, tier))


@pytest.fixture
def no_process_left(tmp_path: Path):
    """After the test, no process that names a path under its tmp_path still runs (every
    process a test starts names its directory). Use with
    ``pytestmark = pytest.mark.usefixtures("no_process_left")``."""
    from tests.harness.stack import processes_using

    yield
    assert processes_using(tmp_path) == []


@pytest.fixture
def paper_toml() -> str:
    from tests.harness.stack import ROOT

    return (ROOT / "sim_bridge" / "scenarios" / "paper.toml").read_text()
