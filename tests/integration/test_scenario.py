"""Scenario files on gcs simulate's command line: a bad field, an unknown scenario and bad
options are one clear error (exit 2, one line, no output). The loader itself:
tests/unit/test_scenario.py."""

from __future__ import annotations

import re

import pytest

from tests.harness.scenarios import BAD, write_scenario
from tests.harness.stack import run_gcs


@pytest.mark.parametrize("sub,field", [BAD[0], BAD[3], BAD[5], BAD[-1]])
def test_cli_bad_scenario_exit2_one_line_no_output(tmp_path, paper_toml, sub, field):
    old, new = sub
    text = paper_toml.replace(old, new, 1)
    if field is None:
        text = text.replace('terms = [{ f = "atan", a = 2.0, b = 0.2, c = 0.0 }]', "terms = []")
        field = "path"
    f = write_scenario(tmp_path, text)
    out = tmp_path / "out"
    r = run_gcs("simulate", str(f), "--out", str(out), "--duration", "1")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert re.search(rf"\b{re.escape(field)}\b", lines[0]), lines[0]
    assert not out.exists()
    assert r.stdout == ""


def test_cli_unknown_scenario_and_bad_options(tmp_path):
    out = tmp_path / "out"
    r = run_gcs("simulate", "no-such-scenario", "--out", str(out))
    assert r.returncode == 2 and "no-such-scenario" in r.stderr and not out.exists()
    r = run_gcs("simulate", "paper", "--out", str(out), "--rate", "-5")
    assert r.returncode == 2 and "--rate" in r.stderr and not out.exists()
    r = run_gcs("simulate", "paper", "--out", str(out), "--duration", "nan")
    assert r.returncode == 2 and "--duration" in r.stderr and not out.exists()
    r = run_gcs("simulate", "paper", "--out", str(out), "--duration", "0.001", "--rate", "100")
    assert r.returncode == 2 and "less than one step" in r.stderr and not out.exists()
    bad = tmp_path / "broken.toml"
    bad.write_text("[vehicle\nm = 2")
    r = run_gcs("simulate", str(bad), "--out", str(out))
    assert r.returncode == 2 and "TOML" in r.stderr and not out.exists()
