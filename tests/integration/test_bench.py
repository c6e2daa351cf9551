"""gcs bench's command line: a bad option is one clear error (exit 2), naming it."""

from __future__ import annotations

from tests.harness.stack import run_gcs


def test_bench_bad_option_is_one_clear_error():
    r = run_gcs("bench", "--no-such-option")
    assert r.returncode == 2 and "--no-such-option" in r.stderr
