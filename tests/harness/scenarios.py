"""Scenario files with one bad field, for the loader (tests/unit/test_scenario.py) and for the
command line (tests/integration/test_scenario.py)."""

from __future__ import annotations


def write_scenario(tmp_path, text):
    """``text`` as the scenario file ``tmp_path/s.toml``."""
    f = tmp_path / "s.toml"
    f.write_text(text)
    return f


BAD = [
    # (substitution in paper.toml, field named in the error)
    (("c1 = 0.25", "c1 = 0.25\nc9 = 1.0"), "controller.c9"),
    (("[run]", "[rnu]"), "rnu"),
    (("m = 2.0", "m = nan"), "vehicle.m"),
    (("m = 2.0", "m = -2.0"), "vehicle.m"),
    (("J = [0.005, 0.005, 0.005]\n\n[initial]", "J = [0.005, -0.005, 0.005]\n\n[initial]"),
     "vehicle.J[1]"),
    (("c2 = 0.8", "c2 = -0.8"), "controller.c2"),
    (("kappa2 = 20.0", "kappa2 = inf"), "controller.kappa2"),
    (("p = 0.05", "p = \"fast\""), "controller.p"),
    (("mode = \"speed\"", "mode = \"warp\""), "speed.mode"),
    (("f = \"atan\"", "f = \"sqrt\""), "path.z.terms[0].f"),
    (("k_hat0 = 0.8", "k_hat0 = 0.0"), "controller.k_hat0"),
    # r_d^rho vanishes: x = cos(rho) alone has zero tangent at rho = 0 (y, z constant)
    (("terms = [{ f = \"sin\", a = 2.0, b = 0.1, c = 0.0 }]", "terms = []"), None),
]
