"""MAVLink 2 message signing through the whole stack: ``gcs sitl --signing-key`` flies signed
(nothing refused, the key in no file it writes) and refuses a missing key file before starting
anything. The key file and the link in process: tests/unit/test_signing.py; the firmware with a
key: tests/integration/test_signing.py.
"""

from __future__ import annotations

from fcu.mavlink.signing import write_key
from tests.harness.signing import secret_forms
from tests.harness.stack import free_ports, port_args, run_gcs


# -- gcs sitl ----------------------------------------------------------------------------------
def test_sitl_flies_signed_and_refuses_a_bad_key(tmp_path):
    key_file = tmp_path / "secret.key"
    key = write_key(key_file)
    port_opts = port_args(free_ports(3))
    out = tmp_path / "out"
    r = run_gcs("sitl", "paper", "--duration", "2", "--out", str(out), "--signing-key",
                str(key_file), *port_opts, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    log = (out / "fcu.log").read_text()
    assert "signing required" in log
    assert "signing refused: unsigned 0, bad signature 0, replay 0" in log
    for p in out.rglob("*"):
        if p.is_file():
            blob = p.read_bytes()
            assert not any(form in blob for form in secret_forms(key)), p.name
    missing = tmp_path / "no-such.key"
    r = run_gcs("sitl", "paper", "--duration", "2", "--out", str(tmp_path / "never"),
                "--signing-key", str(missing), *port_opts, timeout=60)
    assert r.returncode == 2 and str(missing) in r.stderr
    assert not (tmp_path / "never").exists()
