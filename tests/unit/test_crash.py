"""The parameter store's fault hook in process: ``FCU_FAULT_SAVE_STALL`` stalls a save of
``fcu.mavlink.params_file.write_params`` between the fsync and the rename only when it is a
positive number. The kills it serves: tests/integration/test_crash.py."""

from __future__ import annotations

import time

import pytest

from fcu.mavlink.params_file import FAULT_SAVE_STALL_ENV, read_params
from tests.harness.stack import STORE, temporaries

pytestmark = pytest.mark.usefixtures("no_process_left")


def test_fault_hook_is_off_without_the_variable(tmp_path, monkeypatch):
    """The hook costs nothing when unset and ignores a value that is not a positive number."""
    from fcu.mavlink.params_file import _fault_save_stall, write_params

    for v in ("", "0", "-1", "nan", "inf", "x"):
        monkeypatch.setenv(FAULT_SAVE_STALL_ENV, v)
        assert _fault_save_stall() == 0.0, v
    monkeypatch.setenv(FAULT_SAVE_STALL_ENV, "0.2")
    assert _fault_save_stall() == 0.2
    t = time.monotonic()
    write_params(tmp_path / STORE, {"YAW_AMP": 0.5})
    assert time.monotonic() - t >= 0.2
    assert read_params(tmp_path / STORE) == {"YAW_AMP": 0.5}
    assert temporaries(tmp_path) == []
