"""RotorPy's runner and the launcher's rotorpy path, refusing what they cannot fly before
anything starts: a scenario whose vehicle is not RotorPy's (exit 2, one line naming the field,
nothing written), real time, several vehicles, link faults, a busy TCP plant port."""

from __future__ import annotations

import socket
import subprocess

import pytest

from sim_bridge.scenario import load_scenario
from tests.harness.rotorpy import require_rotorpy
from tests.harness.scenarios import write_scenario
from tests.harness.stack import PY, ROOT, env, free_ports, port_args, run_gcs

QUADX = (ROOT / "sim_bridge" / "scenarios" / "rotorpy-quadx.toml").read_text()


def run_runner(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "sim_bridge.rotorpy_runner", *args], capture_output=True,
                          text=True, timeout=120, env=env(), cwd=ROOT)


@pytest.mark.parametrize("old,new,field", [
    ("m = 1.0", "m = 2.0", "vehicle.m"),
    ("J = [0.025, 0.025, 0.030]\nmodel", "J = [0.025, 0.03, 0.030]\nmodel", "vehicle.J"),
    ("k_eta = 5e-6", "k_eta = 6e-6", "vehicle.k_eta"),
    ("tau_m = 0.05", "tau_m = 0.02", "vehicle.tau_m"),
    ("c_d = [0.01, 0.01, 0.01]", "c_d = [0.0, 0.0, 0.0]", "vehicle.c_d"),
])
def test_runner_refuses_a_vehicle_that_is_not_rotorpys(tmp_path, old, new, field):
    require_rotorpy()
    assert old in QUADX
    f = write_scenario(tmp_path, QUADX.replace(old, new, 1))
    log = tmp_path / "state.csv"
    r = run_runner(str(f), "--port", "0", "--state-log", str(log))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f" {field}: " in lines[0] and "px4_sihsim_quadx" in lines[0], lines
    assert not log.exists()


def test_the_builtin_scenario_is_rotorpys_vehicle():
    require_rotorpy()
    from rotorpy.vehicles.px4_sihsim_quadx_params import quad_params

    from sim_bridge.rotorpy_runner import initial_state, vehicle_mismatch

    sc = load_scenario("rotorpy-quadx")
    assert vehicle_mismatch(sc, quad_params) is None
    assert sc.simulator == "rotorpy" and sc.end == "land" and sc.rate == 250.0
    p = sc.params  # the allocation is RotorPy's rotors: CT = k_eta w_max^2, KM = k_m / k_eta
    assert p["CA_ROTOR0_CT"] == pytest.approx(quad_params["k_eta"] * 1000.0 ** 2)
    assert p["CA_ROTOR0_KM"] == pytest.approx(quad_params["k_m"] / quad_params["k_eta"])
    s0 = initial_state(sc, 4)
    assert list(s0["x"]) == [0.0, 0.0, 0.0] and list(s0["q"]) == [0.0, 0.0, 0.0, 1.0]
    assert list(s0["rotor_speeds"]) == [0.0] * 4  # on the ground


def test_gcs_sitl_rotorpy_refusals_start_nothing(tmp_path):
    ports = free_ports(3)
    out = tmp_path / "out"
    for extra, opt in ((("--realtime",), "--realtime"), (("--vehicles", "2"), "--vehicles"),
                       (("--loss", "0.1"), "--loss")):
        r = run_gcs("sitl", "rotorpy-quadx", "--out", str(out), *extra, *port_args(ports),
                    timeout=60)
        assert r.returncode == 2 and opt in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as held:  # RotorPy's TCP port
        held.bind(("127.0.0.1", ports[0]))
        held.listen(1)
        r = run_gcs("sitl", "rotorpy-quadx", "--out", str(out), *port_args(ports), timeout=60)
    assert r.returncode == 2 and "--plant-port" in r.stderr and not out.exists(), r.stderr
