"""MAVProxy, a third-party ground station, against the real firmware and plant processes.

One fcu (lockstep) + sim-bridge pair on free ports serves the whole module. MAVProxy runs as a
subprocess with its stdin as a pipe (commands) and its stdout read by a thread (no TTY, no GUI),
in its usual ``--master=udpin:HOST:PORT`` form: it listens where the firmware sends unasked (the
remote port of the ground-station or API link, as PX4 SITL sends to 14550 and 14540). Our own
pymavlink client on the API link's local port is the reference it is compared against.

Needs ``mavproxy.py`` (skipped if it is not installed). The lean install CI uses:
``pip install --no-deps MAVProxy==1.8.75 pyserial`` (MAVProxy's declared dependencies pull in
opencv, vtk and matplotlib, none of which the console modules used here need).

MAVProxy output relied on (MAVProxy 1.8.75, pymavlink 2.4.x):
  ``Detected vehicle 1:1 on link 0``, ``online system 1``, ``Mode LOITER`` / ``Mode MISSION``
  (PX4 custom mode AUTO.LOITER / AUTO.MISSION, decoded by pymavlink's interpret_px4_mode),
  ``Requested parameter list``, ``Received N parameters`` (N = len(fcu.params.PARAMS)),
  ``param show NAME`` -> ``NAME<spaces>VALUE`` (INT32 decoded bytewise for a PX4 autopilot),
  STATUSTEXT -> ``AP: <text>``, ``Failed to set NAME to VALUE (invalid returned value OLD)``,
  ``Got COMMAND_ACK: <COMMAND without MAV_CMD_>: ACCEPTED``, ``ARMED`` / ``DISARMED``,
  ``status TYPE`` -> ``COUNT: TYPE {field : value, ...}``, ``link`` -> ``link 1 OK (... N% loss``.
  Missions (MAVProxy's wp module): ``wp load FILE`` -> ``Loaded N waypoints from FILE``,
  ``Loaded N waypoints in T s``, ``Sent all N waypoints``, then the vehicle's MISSION_ACK as
  ``Got MISSION_ACK: TYPE_MISSION: ACCEPTED`` (or ``INVALID``); ``wp list`` -> ``Requesting N
  waypoints t=...``, one ``CMD FRAME LAT LON ALT p1=.. p2=.. p3=.. p4=.. cur=C auto=A`` line per
  item (lat/lon %.10f), ``Saved N waypoints to FILE``; MISSION_CURRENT with a new seq ->
  ``waypoint SEQ`` (the wpupdates setting); MISSION_ITEM_REACHED prints nothing (only
  ``status MISSION_ITEM_REACHED`` shows it); ``status NAMED_VALUE_FLOAT*`` -> one line per name.
  MAVProxy converts lat/lon to MISSION_ITEM_INT with int(deg * 1e7): truncation, not rounding.
Commands: ``param fetch|show|set``, ``arm throttle``, ``disarm``, ``long MISSION_START``,
``long SET_MESSAGE_INTERVAL <msgid> <us>``, ``status LOCAL_POSITION_NED``, ``link``,
``wp load|list``, ``status MISSION_CURRENT|MISSION_ITEM_REACHED|ATTITUDE|NAMED_VALUE_FLOAT*``;
quit = EOF.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from fcu import params as P
from fcu.frames import enu_to_geodetic
from fcu.mavlink.mission_item import MissionItem
from fcu.mavlink.params_file import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32, read_entries
from fcu.mavlink.text import f32, int32_to_wire, wire_to_int32
from groundstation.client.mission import download_mission
from groundstation.client.vehicle import VehicleClient
from tests.harness.stack import ROOT, env, free_port, stop, wait_for

M = mavutil.mavlink
NUM = r"(-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)"
# MAVProxy prints its prompt ("MAV> ", "LOITER> ", ...) without a newline from two threads, so
# it sticks to the start or the end of other lines.
PROMPT_RE = re.compile(r"[A-Z][A-Z0-9_.]*> ")
MODULES = "log,wp,param,mode,arm,cmdlong,misc,rally,fence"  # no 'ftp': param fetch via MAVLink


def _find_mavproxy() -> str | None:
    """$MAVPROXY, else mavproxy.py next to this Python, else on PATH."""
    if os.environ.get("MAVPROXY"):
        return os.environ["MAVPROXY"]
    here = Path(sys.executable).parent / "mavproxy.py"
    return str(here) if here.exists() else shutil.which("mavproxy.py")


MAVPROXY = _find_mavproxy()
if MAVPROXY is None and os.environ.get("CI"):
    raise RuntimeError("CI must install MAVProxy: pip install --no-deps MAVProxy==1.8.75 pyserial")
pytestmark = pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py is not installed "
                                "(pip install --no-deps MAVProxy==1.8.75 pyserial)")


# -- MAVProxy driver ------------------------------------------------------------------------
class MAVProxy:
    """mavproxy.py as a subprocess: ``send(command)``, ``expect(regex)`` on its output lines."""

    def __init__(self, master: str, workdir: Path) -> None:
        workdir.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ)
        env["PYTHONUNBUFFERED"] = "1"  # else its stdout is block-buffered into the pipe
        env["HOME"] = str(workdir)  # no ~/.mavinit.scr of whoever runs the tests
        env.pop("DISPLAY", None)
        self.proc = subprocess.Popen(
            [MAVPROXY, "--master=" + master, "--state-basedir=" + str(workdir),
             "--aircraft=ci", "--source-system=255", "--default-modules=" + MODULES],
            cwd=workdir, env=env, text=True, bufsize=1, stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
        self.transcript: list[str] = []
        self._cond = threading.Condition()
        self._eof = False
        self._cursor = 0
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            line = PROMPT_RE.sub("", line.rstrip("\n")).strip()
            with self._cond:
                self.transcript.append(line)
                self._cond.notify_all()
        with self._cond:
            self._eof = True
            self._cond.notify_all()

    def mark(self) -> int:
        """Later expect()s only look at output from here on."""
        with self._cond:
            self._cursor = len(self.transcript)
            return self._cursor

    def send(self, command: str) -> None:
        self.mark()
        try:
            self.proc.stdin.write(command + "\n")
            self.proc.stdin.flush()
        except OSError as e:  # BrokenPipeError: MAVProxy is gone
            raise AssertionError(f"cannot send {command!r} to MAVProxy ({e}); output:\n"
                                 + self.tail()) from None

    def tail(self, n: int = 40) -> str:
        return "\n".join(self.transcript[-n:]) + f"\n[UDP receive drops: {self.udp_drops()}]"

    def udp_drops(self) -> int | None:
        """Datagrams the kernel dropped at MAVProxy's sockets (full receive buffer), from
        /proc/net/udp; None where that cannot be read."""
        try:
            inodes = {os.readlink(f"/proc/{self.proc.pid}/fd/{fd}")[8:-1]
                      for fd in os.listdir(f"/proc/{self.proc.pid}/fd")
                      if os.readlink(f"/proc/{self.proc.pid}/fd/{fd}").startswith("socket:[")}
            rows = Path("/proc/net/udp").read_text().splitlines()[1:]
        except OSError:
            return None
        return sum(int(r.split()[-1]) for r in rows if r.split()[9] in inodes)

    def expect(self, pattern: str, timeout: float = 10.0, since: int | None = None) -> re.Match:
        """The first line (from the mark, or ``since``) matching ``pattern`` (re.search)."""
        rx = re.compile(pattern)
        i = self._cursor if since is None else since
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                while i < len(self.transcript):
                    m = rx.search(self.transcript[i])
                    i += 1
                    if m:
                        return m
                left = deadline - time.monotonic()
                if self._eof or left <= 0:
                    why = "MAVProxy exited" if self._eof else f"nothing within {timeout:g} s"
                    raise AssertionError(f"{why}: no line matching {pattern!r}; output:\n"
                                         + self.tail())
                self._cond.wait(left)

    def close(self, timeout: float = 10.0) -> int:
        """Quit: EOF on stdin (modules unloaded), then SIGINT, then SIGKILL. Returns the exit code
        (mavproxy.py always ends with sys.exit(1))."""
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()
            except OSError:
                pass
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGINT)
                try:
                    self.proc.wait(5)
                except subprocess.TimeoutExpired:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                    self.proc.wait()
        self._reader.join(2)
        return self.proc.returncode


# -- our own reference client ---------------------------------------------------------------
class Client:
    """A pymavlink client on one firmware port: keeps the newest message of every type, the
    LOCAL_POSITION_NEDs by time_boot_ms and every PARAM_VALUE; sends a HEARTBEAT each second."""

    def __init__(self, port: int, sysid: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                               source_component=M.MAV_COMP_ID_MISSIONPLANNER)
        self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.lock = threading.Lock()
        self.latest: dict[str, object] = {}
        self.positions: dict[int, object] = {}
        self.param_values: list[object] = []
        self._stop = False
        self._heartbeat()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _heartbeat(self) -> None:
        with self.lock:
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self._hb_at = time.monotonic()

    def _run(self) -> None:
        while not self._stop:
            if time.monotonic() - self._hb_at > 1.0:
                self._heartbeat()
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is None or m.get_type() == "BAD_DATA":
                continue
            with self.lock:
                t = m.get_type()
                self.latest[t] = m
                if t == "LOCAL_POSITION_NED":
                    self.positions[m.time_boot_ms] = m
                    if len(self.positions) > 5000:
                        self.positions.pop(next(iter(self.positions)))
                elif t == "PARAM_VALUE":
                    self.param_values.append(m)

    def send(self, method: str, *args) -> None:
        with self.lock:
            getattr(self.conn.mav, method)(*args)

    def read_param(self, name: str, timeout: float = 3.0):
        """PARAM_REQUEST_READ by name; the PARAM_VALUE answering it."""
        with self.lock:
            n = len(self.param_values)
        self.send("param_request_read_send", 1, 1, name.encode(), -1)

        def answer():
            with self.lock:
                return next((m for m in self.param_values[n:] if m.param_id == name), None)
        m = wait_for(answer, timeout)
        assert m is not None, f"no PARAM_VALUE {name} from the firmware"
        return m

    def position(self, after_ms: int = -1, timeout: float = 3.0):
        """The newest LOCAL_POSITION_NED with time_boot_ms > after_ms."""
        def get():
            with self.lock:
                m = self.latest.get("LOCAL_POSITION_NED")
            return m if m is not None and m.time_boot_ms > after_ms else None
        m = wait_for(get, timeout)
        assert m is not None, "no LOCAL_POSITION_NED from the firmware"
        return m

    def close(self) -> None:
        self._stop = True
        self._thread.join(2)
        self.conn.close()


# -- fixtures -------------------------------------------------------------------------------
class Sitl:
    def __init__(self, work: Path) -> None:
        self.work = work
        self.gcs_port, self.api_port, self.plant_port = free_port(), free_port(), free_port()
        # where the firmware sends unasked, as PX4 SITL sends to 14550 and 14540: MAVProxy
        # listens there in its usual udpin form
        self.gcs_remote, self.api_remote = free_port(), free_port()
        self.params_file = work / "p.params"
        self.fcu_err = work / "fcu.stderr"
        self.bridge_err = work / "bridge.stderr"
        self._files = [self.fcu_err.open("w"), self.bridge_err.open("w")]
        self.bridge = subprocess.Popen(
            [sys.executable, "-m", "sim_bridge.bridge", "paper", "--port", str(self.plant_port),
             "--quiet"], cwd=ROOT, env=env(), stdout=subprocess.DEVNULL,
            stderr=self._files[1])
        self.fcu = subprocess.Popen(
            [sys.executable, "-m", "fcu.app", "--gcs-local-port", str(self.gcs_port),
             "--api-local-port", str(self.api_port), "--gcs-port", str(self.gcs_remote),
             "--api-port", str(self.api_remote), "--plant", f"127.0.0.1:{self.plant_port}",
             "--params",
             str(self.params_file), "--log-dir", str(work / "logs")],
            cwd=ROOT, env=env(), stdout=subprocess.DEVNULL, stderr=self._files[0])
        # Lockstep runs as fast as the CPU allows (the pair is busy even while disarmed), so on
        # a small machine it starves the ground stations, whose UDP buffers then overflow; a
        # lower priority for the pair changes nothing in a lockstep run but its wall speed.
        for proc in (self.bridge, self.fcu):
            try:
                os.setpriority(os.PRIO_PROCESS, proc.pid, 10)
            except OSError:
                pass

    def stderr(self) -> str:
        return (f"fcu stderr:\n{self.fcu_err.read_text()}\n"
                f"bridge stderr:\n{self.bridge_err.read_text()}")

    def stop(self) -> tuple[int, int]:
        rcs = stop(self.fcu, 5.0), stop(self.bridge, 5.0)
        for f in self._files:
            f.close()
        return rcs


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("mavproxy")


@pytest.fixture(scope="module")
def sitl(work):
    s = Sitl(work)
    try:
        yield s
    finally:
        s.stop()


#: Streams the tests do not look at (switched off per link to spare CPU on small machines).
UNUSED_STREAMS = {"ATTITUDE": 30, "ATTITUDE_TARGET": 83, "POSITION_TARGET_LOCAL_NED": 85,
                  "NAMED_VALUE_FLOAT": 251}


@pytest.fixture(scope="module")
def client(sitl):
    c = Client(sitl.api_port, sysid=250)
    try:
        for mid in UNUSED_STREAMS.values():
            c.send("command_long_send", 1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, -1,
                   0, 0, 0, 0, 0)
        yield c
    finally:
        c.close()


@pytest.fixture(scope="module")
def mp(sitl, client, work):
    # Start MAVProxy only once the firmware is up: MAVProxy requests the parameter list before
    # it has seen a HEARTBEAT, and the firmware (which only heartbeats known peers, once a
    # second) may answer first; MAVProxy then never learns the autopilot is PX4 and shows INT32
    # values undecoded (SPD_MODE 1.401298464324817e-45).
    hb = wait_for(lambda: client.latest.get("HEARTBEAT"), 15)
    assert hb is not None, f"no HEARTBEAT from the firmware\n{sitl.stderr()}"
    client.position(after_ms=0, timeout=15)  # and the plant is stepping it
    m = MAVProxy(f"udpin:127.0.0.1:{sitl.gcs_remote}", work / "mavproxy_gcs")
    try:
        yield m
    finally:
        m.close()


def _show(mp: MAVProxy, name: str) -> str:
    mp.send(f"param show {name}")
    return mp.expect(rf"^{name}\s+{NUM}$", 5).group(1)


def _status_position(mp: MAVProxy) -> dict[str, float]:
    mp.send("status LOCAL_POSITION_NED")
    m = mp.expect(r"^\d+: LOCAL_POSITION_NED \{(.*)\}$", 5)
    fields = dict(kv.split(" : ") for kv in m.group(1).split(", "))
    return {k: float(v) for k, v in fields.items()}


def _file_entry(sitl: Sitl, name: str):
    entries = {e.name: e for e in read_entries(sitl.params_file)} \
        if sitl.params_file.exists() else {}
    return entries.get(name)


# -- missions in MAVProxy's QGC WPL 110 files -------------------------------------------------
DEFAULTS = {p.name: p.default for p in P.PARAMS}
HOME_LAT = DEFAULTS["HOME_LAT_E7"] * 1e-7
HOME_LON = DEFAULTS["HOME_LON_E7"] * 1e-7
HOME_ALT = DEFAULTS["HOME_ALT"]
#: A 2 m square at 1 m above home, corners (east, north) [m], flown after home 1 m up.
SQUARE = [(1.0, -1.0), (1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0)]
#: 2 m east, then straight back west to 5 cm from home: the spline's tangent vanishes.
REVERSAL = [(2.0, 0.0), (0.05, 0.0)]
# wp list: "CMD FRAME LAT LON ALT p1=.. p2=.. p3=.. p4=.. cur=C auto=A"
WP_LINE_RE = re.compile(rf"^(\d+) (\d+) {NUM} {NUM} {NUM} p1={NUM} p2={NUM} p3={NUM} p4={NUM} "
                        r"cur=(\d+) auto=(\d+)$")


def _mission_rows(corners: list[tuple[float, float]]) -> list[tuple[int, int, str, str, float]]:
    """QGC WPL rows (current, frame, lat, lon, alt): row 0 at home in MAV_FRAME_GLOBAL at
    HOME_ALT + 1 (MAVProxy uploads it as item 0), then the corners 1 m above home in
    MAV_FRAME_GLOBAL_RELATIVE_ALT; lat/lon as the file's text."""
    rows = [(1, M.MAV_FRAME_GLOBAL, f"{HOME_LAT:.10f}", f"{HOME_LON:.10f}", HOME_ALT + 1.0)]
    for e, n in corners:
        lat, lon, _ = enu_to_geodetic(e, n, 1.0, HOME_LAT, HOME_LON, 0.0)
        rows.append((0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, f"{lat:.10f}", f"{lon:.10f}", 1.0))
    return rows


def _write_wpl(path: Path, rows) -> Path:
    lines = ["QGC WPL 110"]
    for seq, (cur, frame, lat, lon, alt) in enumerate(rows):
        lines.append(f"{seq}\t{cur}\t{frame}\t{M.MAV_CMD_NAV_WAYPOINT}\t0\t0\t0\t0\t{lat}\t{lon}"
                     f"\t{alt}\t1")
    path.write_text("\n".join(lines) + "\n")
    return path


def _e7(text: str) -> int:
    """What MAVProxy sends for a lat/lon from a file: int(deg * 1e7), truncated."""
    return int(float(text) * 1.0e7)


def _expected_items(rows) -> list[MissionItem]:
    """The MISSION_ITEM_INTs MAVProxy uploads for ``rows``."""
    return [MissionItem(seq, frame, M.MAV_CMD_NAV_WAYPOINT, cur, 1, 0.0, 0.0, 0.0, 0.0,
                        _e7(lat), _e7(lon), alt)
            for seq, (cur, frame, lat, lon, alt) in enumerate(rows)]


def _download_ours(sitl: Sitl) -> list[MissionItem]:
    """The firmware's mission via our own ground-station client on the API port."""
    with VehicleClient("127.0.0.1", sitl.api_port) as vc:
        return download_mission(vc)


def _status_fields(mp: MAVProxy, pattern: str, timeout: float = 5.0) -> tuple[int, dict]:
    """``status TYPE``: (count, {field: text}) of the newest TYPE MAVProxy has."""
    mp.send(f"status {pattern}")
    m = mp.expect(rf"^(\d+): {pattern} \{{(.*)\}}$", timeout)
    return int(m.group(1)), dict(kv.split(" : ", 1) for kv in m.group(2).split(", "))


@pytest.fixture(scope="module")
def square(work):
    rows = _mission_rows(SQUARE)
    return _write_wpl(work / "square.waypoints", rows), rows


# -- tests ----------------------------------------------------------------------------------
def test_sees_vehicle_and_px4_mode(mp, sitl):
    try:
        mp.expect(r"^Detected vehicle 1:1 on link 0$", 15, since=0)
        mp.expect(r"^online system 1$", 5, since=0)
        # HEARTBEAT: MAV_AUTOPILOT_PX4, custom mode AUTO (4) / sub mode LOITER (3)
        mp.expect(r"^Mode LOITER$", 5, since=0)
    except AssertionError as e:
        raise AssertionError(f"{e}\n{sitl.stderr()}") from None


def test_message_interval_via_mavproxy(mp):
    # Lockstep runs several times faster than real time and the streams run on its clock, so
    # MAVProxy would get ~1000 messages per wall second; on a loaded 2-CPU machine it then falls
    # behind and the kernel drops datagrams at its socket (one-shot COMMAND_ACKs and STATUSTEXTs
    # with them). Keep only what the tests use, LOCAL_POSITION_NED at 10 Hz of firmware time.
    for mid, interval_us in [*((mid, -1) for mid in UNUSED_STREAMS.values()), (32, 100000)]:
        mp.send(f"long SET_MESSAGE_INTERVAL {mid} {interval_us}")  # MAV_CMD_SET_MESSAGE_INTERVAL
        mp.expect(r"^Got COMMAND_ACK: SET_MESSAGE_INTERVAL: ACCEPTED$", 5)
    # 'status TYPE' prints "COUNT: TYPE {...}" for the newest message of that type
    time.sleep(0.3)
    counts = []
    for _ in range(2):
        mp.send("status ATTITUDE")
        counts.append(int(mp.expect(r"^(\d+): ATTITUDE \{", 5).group(1)))
        time.sleep(0.5)
    assert counts[0] == counts[1], "ATTITUDE still streams after SET_MESSAGE_INTERVAL -1"


def test_lists_parameters(mp):
    mp.send("param fetch")
    mp.expect(r"^Requested parameter list$", 5)
    mp.expect(rf"^Received {len(P.PARAMS)} parameters$", 15)
    assert float(_show(mp, "MAN_C1")) == f32(0.25)
    # INT32 sent bytewise (PX4): MAVProxy decodes it because the autopilot is PX4; read as a
    # plain float it would show 1.401298464324817e-45
    assert _show(mp, "SPD_MODE") == "1"


def test_set_parameter(mp, client, sitl):
    mp.send("param set MAN_C2 0.9")  # prints nothing when the echoed PARAM_VALUE matches
    m = wait_for(lambda: (v := client.read_param("MAN_C2")).param_value == f32(0.9) and v)
    assert m, f"MAN_C2 never became 0.9 on the firmware\n{mp.tail()}"
    assert m.param_type == M.MAV_PARAM_TYPE_REAL32
    e = wait_for(lambda: (x := _file_entry(sitl, "MAN_C2")) and x.value == f32(0.9) and x)
    assert e and e.type == MAV_PARAM_TYPE_REAL32, sitl.params_file.read_text()
    assert re.search(r"^1\t1\tMAN_C2\t0\.8999999761581421\t9$", sitl.params_file.read_text(),
                     re.M)
    assert float(_show(mp, "MAN_C2")) == f32(0.9)  # MAVProxy's cache, from the echo


def test_set_int32_parameter_bytewise(mp, client, sitl):
    # 0 and 1 as int32 bytes; 1.0 sent as a plain float would decode to 1065353216 (refused)
    for value in (0, 1):
        mp.send(f"param set SPD_MODE {value}")
        m = wait_for(lambda v=value: wire_to_int32(client.read_param("SPD_MODE").param_value)
                     == v)
        assert m, f"SPD_MODE never became {value}\n{mp.tail()}\n{sitl.stderr()}"
        m = client.read_param("SPD_MODE")
        assert m.param_type == M.MAV_PARAM_TYPE_INT32
        assert m.param_value == int32_to_wire(value)
        e = wait_for(lambda v=value: (x := _file_entry(sitl, "SPD_MODE")) and x.value == v and x)
        assert e and e.type == MAV_PARAM_TYPE_INT32
        assert _show(mp, "SPD_MODE") == str(value)
    assert "AP: SPD_MODE" not in "\n".join(mp.transcript)


def test_refused_set_reports_statustext(mp, client, sitl):
    start = mp.mark()
    mp.send("param set MAN_C1 999")
    mp.expect(r"^AP: MAN_C1: 999 is outside \[0\.001, 50\]$", 5)
    assert client.read_param("MAN_C1").param_value == f32(0.25)
    assert _file_entry(sitl, "MAN_C1").value == f32(0.25)  # the store was written by the sets
    # MAVProxy retries the set twice (1 s apart), then gives up
    mp.expect(r"^Failed to set MAN_C1 to 999 \(invalid returned value 0\.25\)$", 8, since=start)
    assert float(_show(mp, "MAN_C1")) == 0.25
    assert client.read_param("MAN_C1").param_value == f32(0.25)


def test_mavproxy_on_api_port(sitl, client, work):
    other = MAVProxy(f"udpin:127.0.0.1:{sitl.api_remote}", work / "mavproxy_api")
    try:
        other.expect(r"^Detected vehicle 1:1 on link 0$", 15)
        other.expect(r"^online system 1$", 5)
        other.expect(r"^Mode LOITER$", 5)
        other.expect(rf"^Received {len(P.PARAMS)} parameters$", 15)  # fetched on connect
        # the same table as the GCS link changed, read by our client on the same port
        for name in ("MAN_C1", "MAN_C2"):
            assert float(_show(other, name)) == client.read_param(name).param_value
        assert _show(other, "SPD_MODE") == "1"
    finally:
        assert other.close() == 1  # mavproxy.py always exits 1
    assert "Unloading module param" in other.transcript


def test_flight_position_agrees(mp, client, sitl):
    gcs_client = Client(sitl.gcs_port, sysid=251)  # same link as MAVProxy: the same stream
    try:
        before = client.position()
        mp.send("arm throttle")  # MAV_CMD_COMPONENT_ARM_DISARM, param1 1
        mp.expect(r"^Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED$", 5)
        mp.expect(r"^ARMED$", 5)
        mp.send("long MISSION_START")  # MAV_CMD_MISSION_START (300)
        mp.expect(r"^Got COMMAND_ACK: MISSION_START: ACCEPTED$", 5)
        mp.expect(r"^Mode MISSION$", 5)
        mp.expect(r"^AP: maneuver started$", 5, since=0)

        # flying: MAVProxy's last LOCAL_POSITION_NED is exactly what the firmware sent at that
        # time_boot_ms (the plant moves faster than wall time, so compare the same sample)
        moved = wait_for(lambda: abs(client.position().z - before.z) > 0.05, 10)
        assert moved, "the vehicle did not move after arm + mission start"
        seen = _status_position(mp)
        t = int(seen["time_boot_ms"])
        ref = wait_for(lambda: gcs_client.positions.get(t), 2)
        assert ref is not None, f"our client never got LOCAL_POSITION_NED at {t} ms"
        for k in ("x", "y", "z", "vx", "vy", "vz"):
            assert seen[k] == getattr(ref, k), k

        mp.send("disarm")
        mp.expect(r"^Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED$", 5)
        mp.expect(r"^DISARMED$", 5)
        mp.expect(r"^Mode LOITER$", 5)
        mp.expect(r"^AP: disarmed: maneuver stopped$", 5, since=0)

        # disarmed: the bridge holds the state, so every later sample is the same state
        time.sleep(0.3)
        t0 = client.position().time_boot_ms

        def mavproxy_after_t0():
            pos = _status_position(mp)
            return pos if pos["time_boot_ms"] > t0 else time.sleep(0.1)
        seen = wait_for(mavproxy_after_t0, 5)
        assert seen, f"MAVProxy got no LOCAL_POSITION_NED after {t0} ms\n{mp.tail()}"
        held = client.position(after_ms=int(seen["time_boot_ms"]))
        for k in ("x", "y", "z", "vx", "vy", "vz"):
            assert seen[k] == getattr(held, k), k
    finally:
        gcs_client.close()


def test_mission_upload(mp, sitl, square):
    path, rows = square
    start = mp.mark()
    mp.send(f"wp load {path}")
    n = len(rows)
    mp.expect(rf"^Loaded {n} waypoints from {re.escape(str(path))}$", 5)
    mp.expect(rf"^Loaded {n} waypoints in [\d.]+s$", 10, since=start)  # last item requested
    mp.expect(rf"^Sent all {n} waypoints$", 5, since=start)
    m = mp.expect(rf"^AP: mission: {n} waypoints, ([\d.]+) m of path; flown from the next "
                  r"start$", 5, since=start)
    mp.expect(r"^Got MISSION_ACK: TYPE_MISSION: ACCEPTED$", 5, since=start)
    # chord length: home -> first corner sqrt(2) m, then three 2 m sides
    assert abs(float(m.group(1)) - (math.sqrt(2.0) + 6.0)) < 0.1, m.group(0)
    assert not any("refused" in line for line in mp.transcript[start:]), mp.tail()


def test_mission_download(mp, sitl, square):
    path, rows = square
    start = mp.mark()
    mp.send("wp list")
    mp.expect(rf"^Requesting {len(rows)} waypoints t=", 5)
    mp.expect(rf"^Saved {len(rows)} waypoints to ", 10, since=start)
    listed = [m for line in mp.transcript[start:] if (m := WP_LINE_RE.match(line))]
    assert len(listed) == len(rows), mp.tail()
    ours = _download_ours(sitl)
    assert ours == _expected_items(rows), "\n".join(map(str, ours))
    for m, (cur, frame, lat, lon, alt), item in zip(listed, rows, ours):
        assert (int(m.group(1)), int(m.group(2))) == (M.MAV_CMD_NAV_WAYPOINT, frame), m.group(0)
        assert abs(float(m.group(3)) - float(lat)) <= 1.0001e-7, (m.group(0), lat)
        assert abs(float(m.group(4)) - float(lon)) <= 1.0001e-7, (m.group(0), lon)
        assert float(m.group(5)) == alt
        assert [float(m.group(i)) for i in range(6, 10)] == [0.0] * 4
        assert (int(m.group(10)), int(m.group(11))) == (cur, 1)
        # MAVProxy shows exactly what the firmware stores (degrees * 1e7 ints)
        assert m.group(3) == f"{item.x * 1e-7:.10f}" and m.group(4) == f"{item.y * 1e-7:.10f}"


def test_mission_refused_keeps_old(mp, sitl, square, work):
    rows = _mission_rows(REVERSAL)
    path = _write_wpl(work / "reversal.waypoints", rows)
    start = mp.mark()
    mp.send(f"wp load {path}")
    mp.expect(rf"^Loaded {len(rows)} waypoints from ", 5)
    mp.expect(r"^Got MISSION_ACK: TYPE_MISSION: INVALID$", 10, since=start)
    # a STATUSTEXT longer than 50 characters, sent in chunks and reassembled by MAVProxy
    # (fcu.modules.navigator.mission.build_plan's reason; its exact wording is not MAVProxy's
    # business)
    mp.expect(r"^AP: mission refused: the spline's tangent \|r_d\^rho\| falls to .* turn back "
              r"too sharply$", 5, since=start)
    assert not any(line.startswith("AP: mission: ") for line in mp.transcript[start:])
    # the square stays, for our client and for MAVProxy
    assert _download_ours(sitl) == _expected_items(square[1])
    mp.send("wp list")
    mp.expect(rf"^Requesting {len(square[1])} waypoints t=", 5)
    mp.expect(rf"^Saved {len(square[1])} waypoints to ", 10)


def test_mission_flight_progress(mp, client, sitl, square):
    n = len(square[1])
    start = mp.mark()
    mp.send("arm throttle")
    mp.expect(r"^Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED$", 5)
    mp.expect(r"^ARMED$", 5, since=start)
    try:
        start = mp.mark()
        mp.send("long MISSION_START")
        mp.expect(r"^Got COMMAND_ACK: MISSION_START: ACCEPTED$", 5)
        mp.expect(r"^AP: maneuver started$", 5, since=start)
        # MISSION_CURRENT's seq moving on is MAVProxy's "waypoint SEQ"; our STATUSTEXT names
        # the waypoint reached (MISSION_ITEM_REACHED itself prints nothing in MAVProxy)
        mp.expect(r"^AP: reached waypoint 0 \(item 0\)$", 10, since=start)
        mp.expect(r"^waypoint 1$", 10, since=start)
        mp.expect(r"^AP: reached waypoint 1 \(item 1\)$", 20, since=start)
        mp.expect(r"^waypoint 2$", 10, since=start)
        mp.expect(r"^Mode MISSION$", 5, since=start)
        _, reached = _status_fields(mp, "MISSION_ITEM_REACHED")
        assert int(reached["seq"]) >= 1, reached

        mp.expect(r"^AP: mission complete: holding at the last waypoint$", 60, since=start)
        waypoints = [int(m.group(1)) for line in mp.transcript[start:]
                     if (m := re.match(r"^waypoint (\d+)$", line))]
        assert waypoints == list(range(1, n)), waypoints
        for i in range(n):
            mp.expect(rf"^AP: reached waypoint {i} \(item {i}\)$", 5, since=start)

        def complete():
            cur = _status_fields(mp, "MISSION_CURRENT")[1]
            return cur if int(cur["mission_state"]) == M.MISSION_STATE_COMPLETE else None
        cur = wait_for(complete, 5, 0.2)
        assert cur, mp.tail()
        assert (int(cur["seq"]), int(cur["total"])) == (n - 1, n), cur
        assert int(_status_fields(mp, "MISSION_ITEM_REACHED")[1]["seq"]) == n - 1
        # holding near the last corner (east -1, north -1, up 1; NED x = north, y = east):
        # "reached" is rho within MIS_REACH of the knot, plus the tracking error
        pos = _status_position(mp)
        e, nn = SQUARE[-1]
        assert abs(pos["x"] - nn) < 0.25 and abs(pos["y"] - e) < 0.25 \
            and abs(pos["z"] + 1.0) < 0.25, pos
    except BaseException:
        mp.send("disarm")  # the next test (telemetry while holding, then disarm) cannot run
        raise


def _status_all(mp: MAVProxy, pattern: str, n: int, timeout: float = 2.0) -> list[dict]:
    """``status PATTERN``: the fields of every ``COUNT: TYPE {...}`` line printed (waits for
    ``n`` lines at most ``timeout`` s; MAVProxy prints nothing for a type it has not seen)."""
    start = mp.mark()
    mp.send(f"status {pattern}")
    rx = re.compile(r"^\d+: [A-Z_0-9]+ \{(.*)\}$")

    def lines():
        got = [m for line in mp.transcript[start:] if (m := rx.match(line))]
        return got if len(got) >= n else None
    wait_for(lines, timeout)
    return [dict(kv.split(" : ", 1) for kv in m.group(1).split(", "))
            for line in mp.transcript[start:] if (m := rx.match(line))]


def test_telemetry_in_status(mp, client, sitl):
    # holding at the end of the mission (the maneuver still runs: NAMED_VALUE_FLOAT is only
    # sent while it does). ATTITUDE (30) and NAMED_VALUE_FLOAT (251) were switched off on
    # this link: on at 10 Hz of firmware time for this test, off again after it.
    try:
        t0 = client.position().time_boot_ms
        for mid in (30, 251):
            mp.send(f"long SET_MESSAGE_INTERVAL {mid} 100000")
            mp.expect(r"^Got COMMAND_ACK: SET_MESSAGE_INTERVAL: ACCEPTED$", 5)

        def fresh_attitude():
            got = _status_all(mp, "ATTITUDE", 1, 1.0)
            return got[0] if got and int(got[0]["time_boot_ms"]) > t0 else time.sleep(0.1)
        att = wait_for(fresh_attitude, 10)
        assert att, f"no ATTITUDE after {t0} ms in MAVProxy\n{mp.tail()}"
        assert set(att) == {"time_boot_ms", "roll", "pitch", "yaw", "rollspeed", "pitchspeed",
                            "yawspeed"}, att
        v = {k: float(x) for k, x in att.items()}
        assert all(math.isfinite(x) for x in v.values()), att
        assert abs(v["roll"]) < 0.2 and abs(v["pitch"]) < 0.2, att  # holding: near level
        assert abs(v["yaw"]) <= math.pi, att
        assert max(abs(v[k]) for k in ("rollspeed", "pitchspeed", "yawspeed")) < 1.0, att

        names = ("m_hat", "rho", "w_s", "v_s")

        def fresh_named():  # one line per name (NAMED_VALUE_FLOAT[name]) with the pattern's *
            got = {f["name"]: f for f in _status_all(mp, "NAMED_VALUE_FLOAT*", len(names))}
            ok = all(k in got and int(got[k]["time_boot_ms"]) > t0 for k in names)
            return got if ok else time.sleep(0.1)
        named = wait_for(fresh_named, 10)
        assert named, f"no NAMED_VALUE_FLOAT {names} after {t0} ms\n{mp.tail()}"
        val = {k: float(named[k]["value"]) for k in names}
        assert all(math.isfinite(x) for x in val.values()), val
        assert 0.1 < val["m_hat"] < 100.0, val  # the mass estimate [kg]
        # every waypoint reached: rho is within MIS_REACH of the last knot (the path's length)
        length = math.sqrt(2.0) + 6.0
        assert length - 0.2 < val["rho"] < length + 0.1, val
        assert 0.0 <= val["v_s"] < 0.1, val  # holding: the speed assignment ramped to zero
    finally:
        for mid in (30, 251):
            mp.send(f"long SET_MESSAGE_INTERVAL {mid} -1")
            mp.expect(r"^Got COMMAND_ACK: SET_MESSAGE_INTERVAL: ACCEPTED$", 5)
        start = mp.mark()
        mp.send("disarm")
        mp.expect(r"^Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED$", 5)
        mp.expect(r"^DISARMED$", 5, since=start)
        mp.expect(r"^Mode LOITER$", 5, since=start)


def test_link_sequence_numbers(mp, client):
    seqs = []
    for _ in range(3):
        m = client.position(after_ms=client.position().time_boot_ms)
        seqs.append(m.get_seq())
    mp.send("link")  # MAVProxy counts gaps in the sequence numbers as lost packets
    loss = float(mp.expect(r"^link 1 \w+ \(\d+ packets, .*, ([\d.]+)% loss", 5).group(1))
    assert len(set(seqs)) == len(seqs), f"LOCAL_POSITION_NED sequence numbers {seqs}"
    assert loss < 50.0, f"MAVProxy reports {loss}% link loss"


def test_clean_shutdown(mp, client, sitl):
    assert mp.close() == 1  # EOF on stdin: a clean quit, but mavproxy.py always exits 1
    assert "Unloading module param" in mp.transcript
    client.close()
    rc_fcu, rc_bridge = sitl.stop()
    err = sitl.stderr()
    assert rc_fcu == 0 and rc_bridge == 0, err
    assert "non-finite 0" in sitl.fcu_err.read_text(), err
