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
    # the vehicle's model, drag and wind, the allocation, the run's simulator and end
    (("m = 2.0", 'm = 2.0\nmodel = "quad"'), "vehicle.model"),
    (("m = 2.0", "m = 2.0\nc_d = [0.1, -1.0, 0.1]"), "vehicle.c_d[1]"),
    (("m = 2.0", "m = 2.0\ntau_m = 0.0"), "vehicle.tau_m"),
    (("[run]", "[wind]\nmean = [3.0, 0.0, 0.0]\n\n[run]"), "wind"),  # no drag to act on
    (("[run]", "[wind]\nw20 = -1.0\n\n[run]"), "wind.w20"),
    (("[run]", "[wind]\nspeed = 3.0\n\n[run]"), "wind.speed"),
    (("[run]", '[allocation]\noutput = "motors"\n\n[run]'), "allocation.output"),  # rigid
    (("[run]", "[allocation]\nrotors = [{ px = 0.1, py = 0.1, km = 0.05, ct = 5.0 }]\n\n"
      "[run]"), "allocation.rotors"),
    (("[run]", "[allocation]\nrotors = [" + ", ".join(
        f"{{ px = 0.1, py = 0.1, km = 0.05, ct = {ct} }}" for ct in (5.0, -1.0, 5.0, 5.0))
      + "]\n\n[run]"), "allocation.rotors[1].ct"),
    (("[run]", "[allocation]\nrotors = [" + ", ".join(  # every rotor the same way: no yaw
        f"{{ px = {x}, py = {y}, km = 0.05, ct = 5.0 }}"
        for x, y in ((0.1, 0.1), (-0.1, -0.1), (0.1, -0.1), (-0.1, 0.1))) + "]\n\n[run]"),
     "allocation.rotors"),
    (("duration = 200.0", 'duration = 200.0\nsimulator = "gazebo"'), "run.simulator"),
    (("duration = 200.0", 'duration = 200.0\nend = "crash"'), "run.end"),
    # r_d^rho vanishes: x = cos(rho) alone has zero tangent at rho = 0 (y, z constant)
    (("terms = [{ f = \"sin\", a = 2.0, b = 0.1, c = 0.0 }]", "terms = []"), None),
]
