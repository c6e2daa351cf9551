"""The MAVLink parameter protocol (fcu.modules.gcs.param_server) and the .params file format
(fcu.mavlink.params_file): unit tests with a recording send(). The tests over real UDP sockets on
127.0.0.1 with pymavlink-encoded MAVLink 2 frames: tests/integration/test_param_server.py."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from fcu import params as P
from fcu.mavlink.link import UdpLink
from fcu.mavlink.params_file import (
    format_params,
    read_params,
    write_params,
)
from fcu.mavlink.text import f32, int32_to_wire, statustext_messages
from fcu.modules.gcs.param_server import ParamServer
from fcu.modules.navigator.param_path import table_problem
from tests.harness.params import COUNT, INT32, REAL32, plist, pread, pset, statustexts, values_of


# -- helpers ---------------------------------------------------------------------------------
class Recorder:
    """A fake send(): records (msg, addr), per tick if asked."""

    def __init__(self) -> None:
        self.sent: list[tuple[object, object]] = []

    def __call__(self, msg, addr) -> None:
        self.sent.append((msg, addr))

    def msgs(self, addr=None) -> list:
        return [m for m, a in self.sent if addr is None or a == addr]

    def clear(self) -> None:
        self.sent.clear()


def server(tmp_path: Path | None = None, **kw) -> tuple[ParamServer, Recorder]:
    rec = Recorder()
    store = tmp_path / "params.params" if tmp_path is not None else None
    return ParamServer(store, 1, 1, rec, check=table_problem, **kw), rec


def through_wire(msg):
    """Encode ``msg`` with pymavlink and decode it again, as the firmware would receive it."""
    a = UdpLink()
    try:
        out = a.decode_datagram(a.pack(msg))
    finally:
        a.close()
    assert len(out) == 1
    return out[0]


# -- list ------------------------------------------------------------------------------------
def test_list_is_paced_by_tick() -> None:
    s, rec = server(burst=10, interval=0.002)
    assert s.handle(plist(), "A", 0.0)
    assert rec.sent == []  # nothing goes out before tick
    per_tick, now = [], 0.0
    while s.streaming():
        rec.clear()
        n = s.tick(now)
        assert n == len(rec.sent) <= 10
        per_tick.append(n)
        assert s.tick(now + 0.001) == 0  # within the interval: nothing more
        now += 0.002
    assert sum(per_tick) == COUNT and max(per_tick) == 10 and len(per_tick) >= COUNT // 10


def test_list_restart_and_concurrent_addresses() -> None:
    s, rec = server(burst=4, interval=0.0)
    s.handle(plist(), "A", 0.0)
    for k in range(5):
        s.tick(k)
    rec.clear()
    s.handle(plist(), "A", 5.0)  # restart from index 0
    s.handle(plist(0, 0), "B", 5.0)
    now = 6.0
    while s.streaming():
        before = len(rec.sent)
        s.tick(now)
        assert len(rec.sent) - before <= 4
        now += 1.0
    for addr in ("A", "B"):
        idx = [m.param_index for m in rec.msgs(addr)]
        assert idx == list(range(COUNT))


def test_requests_for_other_targets_are_not_handled() -> None:
    s, rec = server()
    assert not s.handle(plist(2, 1), "A", 0.0)
    assert not s.handle(plist(1, 5), "A", 0.0)
    assert not s.handle(pread("MAN_C1", ts=3), "A", 0.0)
    assert not s.handle(pset("MAN_C1", 0.3, REAL32, tc=42), "A", 0.0)
    assert not s.handle(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), "A", 0.0)
    assert not s.streaming() and rec.sent == [] and s.get("MAN_C1") == f32(0.25)
    assert s.handle(plist(0, 0), "A", 0.0) and s.handle(plist(1, 0), "A", 0.0)
    assert s.handle(pread("MAN_C1", tc=0), "A", 0.0)


# -- read ------------------------------------------------------------------------------------
def test_read_16_char_name_without_nul() -> None:
    s, rec = server()
    assert s.handle(through_wire(pread(b"ABCDEFGHIJKLMNOP")), "A", 0.0)
    assert statustexts(rec.msgs()) == ["unknown parameter ABCDEFGHIJKLMNOP"]
    rec.clear()
    s.handle(through_wire(pread(b"MAN_C1" + b"\0" * 10)), "A", 0.0)
    assert [m.param_id for m in rec.msgs()] == ["MAN_C1"]


# -- set -------------------------------------------------------------------------------------
def test_set_same_value_again_is_accepted_even_when_locked() -> None:
    s, rec = server()
    s.locked = lambda name: "maneuver in progress" if name.startswith("PTH_") else None
    s.handle(pset("PTH_X1_A", 2.0, REAL32), "A", 0.0)
    (m,) = rec.msgs()[:1]
    assert m.param_value == 1.0
    assert statustexts(rec.msgs()) == ["PTH_X1_A: maneuver in progress"]
    rec.clear()
    s.handle(pset("PTH_X1_A", 1.0, REAL32), "A", 0.0)  # unchanged: a retransmission
    assert [m.get_type() for m in rec.msgs()] == ["PARAM_VALUE"]
    rec.clear()
    s.handle(pset("MAN_C1", 0.5, REAL32), "A", 0.0)
    assert [m.get_type() for m in rec.msgs()] == ["PARAM_VALUE"] and s.get("MAN_C1") == 0.5


def test_float32_rounding_at_the_bounds() -> None:
    s, _ = server()
    hi = P.BY_NAME["LIM_TILT"].hi  # 89 deg: its float32 lies just above the double
    assert f32(hi) > hi
    assert s.set("LIM_TILT", hi) is None and s.get("LIM_TILT") == f32(hi)
    assert s.set("MAN_C1", 1e-3) is None and s.get("MAN_C1") == f32(1e-3)
    assert s.set("MAN_C1", 1e300) is not None  # beyond float32


# -- persistence -----------------------------------------------------------------------------
def test_values_survive_a_restart(tmp_path: Path) -> None:
    s, _ = server(tmp_path)
    s.handle(pset("MAN_C2", 1.25, REAL32), "A", 0.0)
    s.handle(pset("SPD_MODE", int32_to_wire(0), INT32), "A", 0.0)
    s2, _ = server(tmp_path)
    assert s2.warnings == []
    assert s2.get("MAN_C2") == 1.25 and s2.get("SPD_MODE") == 0
    assert s2.values == s.values


def _kept_aside(path: Path) -> list[Path]:
    return sorted(path.parent.glob(path.name + ".bad-*"))


def test_corrupt_store_keeps_defaults_reports_the_line_and_keeps_the_file(tmp_path: Path):
    path = tmp_path / "params.params"
    defaults = server()[0].values
    for data in (b"1\t1\tMAN_C1\tbanana\t9\n", b"\xff\xfe\x00garbage", b"MAN_C1 0.3\n"):
        for old in _kept_aside(path):
            old.unlink()
        path.write_bytes(data)
        s, _ = server(tmp_path)
        assert s.values == defaults
        assert any(f"{path}:1:" in w for w in s.load_problems), s.load_problems
        (aside,) = _kept_aside(path)
        assert aside.read_bytes() == data  # the original, before any save
        assert any(aside.name in w for w in s.load_problems)


def test_one_bad_line_costs_that_line_only_and_nothing_a_user_set_is_lost(tmp_path: Path):
    """The hostile probe's repro: a firmware-written store with the tabs of one line (MAN_C4)
    turned into spaces. Every other entry is kept, the bad line is named, the file is kept
    aside before the next save writes the store anew."""
    path = tmp_path / "params.params"
    first, _ = server(tmp_path)
    for name, value in (("MAN_C1", 0.35), ("MAN_C4", 0.45), ("YAW_AMP", 0.2)):
        assert first.set(name, value) is None
    written = path.read_text()
    line = next(ln for ln in written.splitlines() if "\tMAN_C4\t" in ln)
    path.write_text(written.replace(line, line.replace("\t", " ")))
    broken = path.read_bytes()
    s, _ = server(tmp_path)
    expected = dict(first.values, MAN_C4=f32(0.4))  # the default, the line was unusable
    assert s.values == expected
    bad = [w for w in s.load_problems if "MAN_C4" in w]
    assert len(bad) == 1 and "tab-separated" in bad[0]
    assert any("1 bad entry skipped, the sound ones kept" in w for w in s.load_problems)
    assert s.set("MAN_C2", 0.9) is None  # the next save keeps every sound value
    again, _ = server(tmp_path)
    assert again.values == dict(expected, MAN_C2=f32(0.9)) and again.load_problems == []
    (aside,) = _kept_aside(path)
    assert aside.read_bytes() == broken


def test_store_skips_bad_entries_and_rejects_an_invalid_table(tmp_path: Path) -> None:
    path = tmp_path / "params.params"
    write_params(path, {"MAN_C1": 0.5, "NOT_A_PARAM": 1.0, "MAN_C2": 999.0, "SPD_MODE": 0})
    s, _ = server(tmp_path)
    assert s.get("MAN_C1") == 0.5 and s.get("SPD_MODE") == 0 and s.get("MAN_C2") == f32(0.8)
    problems = s.load_problems  # the summary first, then the entries
    assert "2 bad entries skipped" in problems[0]
    assert "NOT_A_PARAM" in problems[1] and "MAN_C2: 999 is outside" in problems[2]
    path.write_text("1\t1\tSPD_MODE\t1\t9\n")  # wrong type for an INT32 parameter
    s, _ = server(tmp_path)
    assert s.get("SPD_MODE") == 1 and any("expected INT32" in w for w in s.load_problems)
    write_params(path, {"MAN_C1": 0.5, "LIM_KHAT_MIN": 30.0})  # each fine, together not
    s, _ = server(tmp_path)
    assert s.get("MAN_C1") == f32(0.25) and s.get("LIM_KHAT_MIN") == f32(0.02)
    assert any("not a valid table" in w for w in s.load_problems)


def test_a_failed_save_is_reported_before_the_echo_and_retried(tmp_path: Path) -> None:
    """The store's folder becomes a file (as unwritable as an immutable folder): the change
    is taken, the failure reported to on_store_error before the PARAM_VALUE echo, and the
    next change retries; once it saves again that is reported too."""
    folder = tmp_path / "store"
    events: list = []
    rec = Recorder()
    s = ParamServer(folder / "params.params", 1, 1, lambda m, a: events.append(m),
                    check=table_problem, on_store_error=events.append)
    folder.write_text("not a folder")  # mkdir and write now fail
    s.handle(pset(b"MAN_C1", 0.35, REAL32), "A", 0.0)
    reason, echo = events
    assert isinstance(reason, str) and reason.startswith("parameter store: could not save")
    assert str(folder) in reason and echo.get_type() == "PARAM_VALUE"
    assert s.get("MAN_C1") == f32(0.35) and s.save_error == reason
    events.clear()
    folder.unlink()  # writable again: the next change saves, and says so
    assert s.set("MAN_C2", 0.9) is None
    assert events == [None] and s.save_error is None
    assert read_params(folder / "params.params")["MAN_C1"] == f32(0.35)
    del rec


# -- robustness ------------------------------------------------------------------------------
@pytest.mark.parametrize("pid", [b"ABCDEFGHIJKLMNOP", b"", b"\xff\xfe\x80MAN_C1", b"\0MAN_C1",
                                 b"MAN_C1\xff", b" MAN_C1"])
def test_garbage_ids_are_handled(pid: bytes) -> None:
    s, rec = server()
    before = s.values
    assert s.handle(through_wire(pset(pid, 1.0, REAL32)), "A", 0.0)
    assert s.handle(through_wire(pread(pid)), "A", 0.0)
    assert s.values == before and s.warnings == []
    assert values_of(rec.msgs()) == []
    assert len(statustexts(rec.msgs())) == 2


names = st.one_of(st.binary(max_size=16),
                  st.sampled_from([p.name.encode() for p in P.PARAMS]))


@settings(max_examples=150, deadline=None)
@given(pid=names, value=st.floats(width=32), typ=st.integers(0, 255),
       index=st.integers(-32768, 32767), ts=st.sampled_from([0, 1, 2]),
       tc=st.sampled_from([0, 1, 7]))
def test_handle_never_raises(pid: bytes, value: float, typ: int, index: int, ts: int,
                             tc: int) -> None:
    s, rec = server()
    for msg in (pset(pid, value, typ, ts, tc), pread(pid, index, ts, tc), plist(ts, tc)):
        assert s.handle(through_wire(msg), "A", 0.0) in (True, False)
    s.tick(0.0)
    assert s.warnings == []
    assert s.set("MAN_C1", 0.5) is None  # still serving


def test_long_statustext_is_chunked() -> None:
    (one,) = statustext_messages(4, "x" * 50)
    assert one.id == 0 and one.text == "x" * 50
    two = statustext_messages(4, "y" * 51, 9)
    assert [(m.id, m.chunk_seq, len(m.text)) for m in two] == [(9, 0, 50), (9, 1, 1)]
    three = statustext_messages(4, "z" * 100, 9)
    assert [len(m.text) for m in three] == [50, 50, 0]
    assert statustexts([through_wire(m) for m in three]) == ["z" * 100]


# -- the .params file ------------------------------------------------------------------------
def _value_strategy(p: P.ParamDef):
    if p.kind == "i":
        return st.integers(-(2**31), 2**31 - 1)
    return st.floats(width=32, allow_nan=False, allow_infinity=False)


param_dicts = st.lists(st.sampled_from(P.PARAMS), unique=True, max_size=20).flatmap(
    lambda ps: st.fixed_dictionaries({p.name: _value_strategy(p) for p in ps}))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(values=param_dicts,
       extra=st.dictionaries(st.from_regex(r"[A-Z][A-Z0-9_]{0,15}", fullmatch=True),
                             st.floats(width=32, allow_nan=False, allow_infinity=False),
                             max_size=3))
def test_params_file_round_trip(tmp_path_factory: pytest.TempPathFactory,
                                values: dict[str, float], extra: dict[str, float]) -> None:
    values = {**{k: v for k, v in extra.items() if k not in P.BY_NAME}, **values}
    path = tmp_path_factory.mktemp("rt") / "x.params"
    write_params(path, values, sysid=7, compid=3)
    back = read_params(path)
    assert back == values
    assert all(type(back[k]) is type(v) or P.BY_NAME.get(k) is None for k, v in values.items())
    assert list(path.parent.iterdir()) == [path]  # no temporary file left behind


def test_params_file_header_as_qgc_writes_it() -> None:
    lines = format_params({"MAN_C1": f32(0.25), "SPD_MODE": 1}).splitlines()
    assert lines[:4] == ["# Onboard parameters for Vehicle 1", "#", "# Stack: PX4 Pro",
                         "# Vehicle: Multi-Rotor"]
    assert lines[4].startswith("# Version: ")
    assert lines[5:] == ["#", "# MAV ID  COMPONENT ID  PARAM NAME  VALUE (TYPE)",
                         "1\t1\tMAN_C1\t0.25\t9", "1\t1\tSPD_MODE\t1\t6"]


@pytest.mark.parametrize("line,reason", [
    ("1\t1\tMAN_C1\t0.3", "expected 5 tab-separated fields"),
    ("1\t1\tMAN_C1\t0.3\t9\t0", "expected 5 tab-separated fields"),
    ("1 1 MAN_C1 0.3 9", "expected 5 tab-separated fields"),
    ("1\t1\tMAN_C1\tabc\t9", "value 'abc' is not a number"),
    ("1\t1\tMAN_C1\tnan\t9", "not a finite number"),
    ("1\t1\tMAN_C1\t0.3\t42", "unknown type 42"),
    ("1\t1\tMAN_C1\t0.3\tREAL32", "type 'REAL32' is not an integer"),
    ("1\t1\tSPD_MODE\t0.5\t6", "is not an integer but the type is INT32"),
    ("x\t1\tMAN_C1\t0.3\t9", "sysid 'x' is not an integer"),
    ("1\t1\t\t0.3\t9", "empty parameter name"),
    ("1\t1\tABCDEFGHIJKLMNOPQ\t0.3\t9", "longer than 16 characters"),
    ("1\t1\tMAN_C2\t0.5\t9", "MAN_C2 given twice (first on line 3)"),
])
def test_params_file_malformed_lines(tmp_path: Path, line: str, reason: str) -> None:
    path = tmp_path / "bad.params"
    path.write_text(f"# header\n\n1\t1\tMAN_C2\t0.5\t9\n{line}\n")
    with pytest.raises(ValueError) as e:
        read_params(path)
    assert str(e.value).startswith(f"{path}:4: ")
    assert reason in str(e.value)


def test_params_file_crlf_comments_and_unknown_names(tmp_path: Path) -> None:
    path = tmp_path / "qgc.params"
    path.write_bytes(b"# Onboard parameters for Vehicle 1\r\n#\r\n1\t1\tMAN_C1\t0.300000011920929"
                     b"\t9\r\n1\t1\tFOREIGN_PARAM\t3\t6\r\n")
    values = read_params(path)
    assert values == {"MAN_C1": 0.300000011920929, "FOREIGN_PARAM": 3}  # as written
    assert f32(values["MAN_C1"]) == f32(0.3)


def test_write_params_refuses_what_it_cannot_write(tmp_path: Path) -> None:
    for bad in ({"MAN_C1": math.nan}, {"SPD_MODE": 0.5}, {"WAY_TOO_LONG_A_NAME": 1.0},
                {"HAS SPACE": 1.0}):
        with pytest.raises(ValueError):
            write_params(tmp_path / "w.params", bad)
    assert list(tmp_path.iterdir()) == []
