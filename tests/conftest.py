"""Shared test helpers."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run_gcs(*args: str, timeout: float = 300.0,
            cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run the gcs command line as a real process (python -m groundstation.cli)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "groundstation.cli", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd, env=env)


@pytest.fixture
def paper_toml() -> str:
    return (ROOT / "sim_bridge" / "scenarios" / "paper.toml").read_text()
