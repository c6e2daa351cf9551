"""Crashes of the firmware process (kill -9) and its parameter store.

* kill -9 mid-flight, restart on the same ``--params`` file: every parameter set before the
  kill is back, and the vehicle flies again.
* kill -9 during a parameter save (held between the fsync of the temporary file and the rename
  by the ``FCU_FAULT_SAVE_STALL`` hook of ``fcu.mavlink.params_file.write_params``): the store is
  the
  previous file byte for byte, and the leftover temporary file does not confuse a restart.
* kill -9 at random moments while parameters are set at full speed (no hook): the store is
  always one complete table the firmware held (the one before some PARAM_SET or after it),
  and the next start reads it.
"""

from __future__ import annotations

import os
import random
import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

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
from groundstation.client.vehicle import VehicleClient, f32, wire_value
from tests.stack import Fw, flying_stack, start_fw, stop

STORE = "p.params"  # the file tests.stack.start_fw passes as --params
DFA = "DEBUG_FLOAT_ARRAY"


def kill9(fw: Fw) -> None:
    """SIGKILL the firmware (no handler, no cleanup, no final save) and reap it."""
    os.kill(fw.proc.pid, signal.SIGKILL)
    fw.proc.wait(timeout=5)
    assert fw.proc.returncode == -signal.SIGKILL


@contextmanager
def running(tmp: Path, plant_port: int | None = None) -> Iterator[Fw]:
    """A firmware started on ``tmp`` (its store is ``tmp/p.params``), always stopped after."""
    fw = start_fw(tmp, plant_port)
    try:
        yield fw
    finally:
        stop(fw.proc)


def temporaries(d: Path) -> list[Path]:
    """Temporary files of an atomic write of the store (``.p.params.<random>.tmp``)."""
    return sorted(d.glob(f".{STORE}.*.tmp"))


def store_warnings(fw: Fw) -> list[str]:
    """What the firmware said about its parameter store on start (nothing, when it is sound)."""
    return [ln for ln in fw.stderr.read_text().splitlines()
            if ln.startswith("fcu: ") and ("param" in ln or STORE in ln)
            and not ln.startswith("fcu: sysid")]


def param_set_msg(name: str, value: float) -> M.MAVLink_param_set_message:
    """A PARAM_SET for ``name`` (table type, PX4's bytewise INT32 encoding), sent without
    waiting for the echo."""
    if P.BY_NAME[name].kind == "i":
        return M.MAVLink_param_set_message(1, 1, name.encode("ascii"),
                                           int32_to_wire(int(value)), MAV_PARAM_TYPE_INT32)
    return M.MAVLink_param_set_message(1, 1, name.encode("ascii"), float(value),
                                       MAV_PARAM_TYPE_REAL32)


def maneuver_time(c: VehicleClient, t_min: float, timeout: float = 20.0) -> float:
    """Wait until the maneuver clock (telemetry row 'maneuver', field 0) passes ``t_min``."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for m in c.recv(0.05):
            if m.get_type() == DFA and m.name.rstrip("\0") == "maneuver" and m.data[0] >= t_min:
                return float(m.data[0])
    raise AssertionError(f"the maneuver clock never reached {t_min} s")


def positions(c: VehicleClient, seconds: float) -> list[tuple[float, float, float]]:
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        out += [(m.x, m.y, m.z) for m in c.recv(0.05) if m.get_type() == "LOCAL_POSITION_NED"]
    return out


# -- 1. kill -9 mid-flight, restart ------------------------------------------------------
BEFORE_ARM = {"YAW_AMP": 0.15, "HOME_LAT_E7": 473977999, "HOME_ALT": 500.5,
              "LIM_THR_MAX": 55.0, "MAN_C4": 0.45}
IN_FLIGHT = {"HOME_ALT": 501.25, "YAW_BIAS": 0.05, "HOME_LON_E7": 85456001}


def test_kill9_mid_flight_restart_keeps_parameters_and_flies(tmp_path):
    ok = M.MAV_RESULT_ACCEPTED
    with flying_stack(tmp_path) as fw:
        with fw.client() as c:
            for name, value in BEFORE_ARM.items():
                assert c.param_set(name, value)[0], name
            assert c.set_message_interval(M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY, 20000) == ok
            assert c.arm() == ok and c.start() == ok
            maneuver_time(c, 1.0)  # flying
            for name, value in IN_FLIGHT.items():  # parameters the maneuver does not lock
                assert c.param_set(name, value)[0], name
            maneuver_time(c, 2.0)
        kill9(fw)
        want = {n: wire_value(n, v) for n, v in {**BEFORE_ARM, **IN_FLIGHT}.items()}
        stored = read_params(fw.dir / STORE)
        assert {n: stored[n] for n in want} == want

        # same --params file, same plant (the bridge switches to the new firmware's address)
        with running(fw.dir, fw.plant_port) as fw2, fw2.client() as c:
            assert store_warnings(fw2) == []
            assert positions(c, 1.0), "no plant state reached the restarted firmware"
            got = c.param_list()
            assert {n: got[n] for n in want} == want
            assert got == stored  # the whole table, not only what was set
            assert c.set_message_interval(M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY, 20000) == ok
            assert c.arm() == ok, c.last_reason
            assert c.start() == ok, c.last_reason
            maneuver_time(c, 1.0)  # it flies again
            track = positions(c, 0.5)
            assert len(track) > 1 and track[0] != track[-1], "the vehicle does not move"
            assert c.disarm() == ok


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


def _processes_using(path: Path) -> list[str]:
    """Command lines of live (non-zombie) processes that name ``path``."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if str(path) in cmd and state != "Z":
            out.append(f"{d}: {cmd}")
    return out


@pytest.fixture(autouse=True)
def _no_process_left(tmp_path):
    """Every process a test started (they all name a path under tmp_path) is gone after it."""
    yield
    assert _processes_using(tmp_path) == []
