"""Crashes of the firmware process (kill -9) and its parameter store, the firmware on its own.

* kill -9 during a parameter save (held between the fsync of the temporary file and the rename
  by the ``FCU_FAULT_SAVE_STALL`` hook of ``fcu.mavlink.params_file.write_params``): the store is
  the
  previous file byte for byte, and the leftover temporary file does not confuse a restart.
* kill -9 at random moments while parameters are set at full speed (no hook): the store is
  always one complete table the firmware held (the one before some PARAM_SET or after it),
  and the next start reads it.

kill -9 mid-flight and a restart that flies again: tests/e2e/test_crash.py; the hook itself:
tests/unit/test_crash.py.
"""

from __future__ import annotations

import random
import time

import pytest
from pymavlink.dialects.v20 import common as M

from fcu import params as P
from fcu.mavlink.params_file import (
    FAULT_SAVE_STALL_ENV,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    format_params,
    read_params,
)
from fcu.mavlink.text import int32_to_wire
from groundstation.client.vehicle import f32, wire_value
from tests.harness.stack import STORE, kill9, running, start_fw, stop, store_warnings, temporaries

pytestmark = pytest.mark.usefixtures("no_process_left")


def param_set_msg(name: str, value: float) -> M.MAVLink_param_set_message:
    """A PARAM_SET for ``name`` (table type, PX4's bytewise INT32 encoding), sent without
    waiting for the echo."""
    if P.BY_NAME[name].kind == "i":
        return M.MAVLink_param_set_message(1, 1, name.encode("ascii"),
                                           int32_to_wire(int(value)), MAV_PARAM_TYPE_INT32)
    return M.MAVLink_param_set_message(1, 1, name.encode("ascii"), float(value),
                                       MAV_PARAM_TYPE_REAL32)


# -- 2a. kill -9 inside a save (fault hook) ------------------------------------------------
def test_kill9_during_save_leaves_previous_file(tmp_path, monkeypatch):
    d = tmp_path / "fw"
    with running(d) as fw, fw.client() as c:  # the previous file: YAW_AMP 0.25
        assert c.param_set("YAW_AMP", 0.25)[0]
    before = (d / STORE).read_bytes()
    old = read_params(d / STORE)
    assert old["YAW_AMP"] == f32(0.25)

    monkeypatch.setenv(FAULT_SAVE_STALL_ENV, "3")
    fw = start_fw(d)  # the child's environment is copied here
    monkeypatch.delenv(FAULT_SAVE_STALL_ENV)
    try:
        with fw.client() as c:
            assert c.param_get("YAW_AMP") == f32(0.25)  # a read saves nothing: no stall
            c.send(param_set_msg("YAW_AMP", 0.75))
            new_text = format_params({**old, "YAW_AMP": f32(0.75)}).encode()
            deadline = time.monotonic() + 2.5  # well inside the 3 s stall
            while not any(t.read_bytes() == new_text for t in temporaries(d)):
                assert time.monotonic() < deadline, "the save never reached its stall point"
                assert fw.proc.poll() is None, fw.stderr.read_text()
                time.sleep(0.005)
            # the temporary file is complete (written, fsynced); the rename has not happened
            assert (d / STORE).read_bytes() == before
            kill9(fw)
            echoes = [m for m in c.recv(0.0) if m.get_type() == "PARAM_VALUE"]
            assert echoes == [], "the set was confirmed although it was never stored"
    finally:
        stop(fw.proc)

    assert (d / STORE).read_bytes() == before  # byte-identical: the old values
    assert read_params(d / STORE) == old
    left = temporaries(d)
    assert [t.read_bytes() for t in left] == [new_text]  # the kill skipped the cleanup

    with running(d) as fw, fw.client() as c:  # the leftover is not read, nor in the way
        assert store_warnings(fw) == []
        assert c.param_get("YAW_AMP") == f32(0.25)
        assert c.param_list() == old
        assert c.param_set("YAW_AMP", 0.5)[0]  # saving works next to the leftover
    assert read_params(d / STORE) == {**old, "YAW_AMP": f32(0.5)}
    assert temporaries(d) == left  # the new save left nothing; the old leftover is untouched


# -- 2b. kill -9 at random moments while setting parameters at full speed ----------------
# (name, value of the j-th set in iteration i): distinct, in range, no cross-parameter checks
_SEQ = (
    ("YAW_AMP", lambda i, j: (1 + 100 * i + j) * 1e-4),
    ("HOME_LAT_E7", lambda i, j: 473977420 + 1000 * i + j),
    ("HOME_ALT", lambda i, j: 100.0 + i + j / 64),
    ("YAW_BIAS", lambda i, j: -(1 + 100 * i + j) * 1e-4),
)
SETS_PER_KILL = 60  # queued at once: well inside a UDP receive buffer, so none is dropped


def test_kill9_at_random_while_saving_never_corrupts_the_store(tmp_path):
    d = tmp_path / "fw"
    with running(d) as fw, fw.client() as c:  # a store to start from
        assert c.param_set("YAW_AMP", 0.3)[0]
    seed = int(time.time() * 1000) % 100000
    rng = random.Random(seed)
    t0 = time.monotonic()
    killed_mid_save = done = 0
    for i in range(30):
        if time.monotonic() - t0 > 13.0:
            break
        text = (d / STORE).read_text()
        table = read_params(d / STORE)
        assert text == format_params(table)  # the file is exactly what the firmware writes
        # every state the firmware goes through: the table before each set, and after the last
        states = [text]
        sets = []
        for j in range(SETS_PER_KILL):
            name, value = _SEQ[j % len(_SEQ)]
            v = value(i, j)
            table = {**table, name: wire_value(name, v)}
            states.append(format_params(table))
            sets.append(param_set_msg(name, v))
        fw = start_fw(d)
        try:
            with fw.client() as c:
                # the restart read the store as it was left (the previous iteration's kill)
                assert store_warnings(fw) == [], f"seed {seed}"
                assert c.param_list() == read_params(d / STORE), f"seed {seed}, iteration {i}"
                tmps_before = set(temporaries(d))
                for m in sets:  # at full speed, no waiting for echoes
                    c.send(m)
                time.sleep(rng.uniform(0.0, 0.15))
                kill9(fw)
        finally:
            stop(fw.proc)
        got = (d / STORE).read_text()
        assert got in states, f"seed {seed}, iteration {i}: the store is no table the " \
                              f"firmware held:\n{got}"
        read_params(d / STORE)  # parses
        new_tmps = set(temporaries(d)) - tmps_before
        killed_mid_save += bool(new_tmps)
        for t in new_tmps:  # a save cut short: whatever it holds, it never became the store
            t.unlink()
        done += 1
    assert done >= 10, f"only {done} kills within the time bound"
    with running(d) as fw, fw.client() as c:  # the last kill's store is read too
        assert store_warnings(fw) == []
        assert c.param_list() == read_params(d / STORE)
    print(f"seed {seed}: {done} kills, {killed_mid_save} inside a save")


