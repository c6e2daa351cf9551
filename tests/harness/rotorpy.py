"""RotorPy for the tests: whether it is there (CI installs it, and then its tests must run), the
runner process (sim_bridge.rotorpy_runner: RotorPy's PX4Multirotor as the plant) and the state
it logs (RotorPy's own, ENU)."""

from __future__ import annotations

import csv
import importlib.util
import os
import subprocess
from pathlib import Path

import pytest

from tests.harness.stack import PY, ROOT, env

REQUIRE = "MANEUVER_REQUIRE_ROTORPY"  # .ci/run sets it: RotorPy's tests may not be skipped


def require_rotorpy() -> None:
    """Skip the test when RotorPy (the extra ``rotorpy``) is not installed, unless the
    environment says it must be (CI): then fail."""
    if importlib.util.find_spec("rotorpy") is not None:
        return
    if os.environ.get(REQUIRE) == "1":
        pytest.fail("RotorPy is not installed but $MANEUVER_REQUIRE_ROTORPY=1: pip install "
                    "-e '.[rotorpy]'")
    pytest.skip("RotorPy is not installed (pip install -e '.[rotorpy]')")


def start_runner(tmp: Path, port: int, *args: str) -> subprocess.Popen:
    """``python -m sim_bridge.rotorpy_runner ARGS --port PORT --state-log tmp/state.csv``,
    its output in tmp/rotorpy.log."""
    with open(tmp / "rotorpy.log", "wb") as log:
        return subprocess.Popen([PY, "-m", "sim_bridge.rotorpy_runner", *args, "--port",
                                 str(port), "--state-log", str(tmp / "state.csv")],
                                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                env=env(), cwd=ROOT, start_new_session=True)


def read_state(path: Path) -> dict[str, list[float]]:
    """The runner's state log as columns."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in rows[0]}
