"""Waypoint missions flown through the real SITL stack: gcs sitl (progress messages in the tlog,
telemetry equal to gcs simulate), and the mission commands against a running firmware (gcs
upload / mission download|clear, a refused upload keeping the old mission, a flight reporting
MISSION_ITEM_REACHED). build_plan and the square flown in one process:
tests/unit/test_mission.py."""

from __future__ import annotations

import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from fcu.mavlink.mission_item import MissionItem
from groundstation.analysis.telemetry import COLUMNS, read_csv
from groundstation.client.mission import download_mission, upload_mission
from groundstation.client.vehicle import ClientError
from sim_bridge.scenario import load_scenario
from tests.harness.missions import BACKTRACK, SQUARE, mission, waypoint_seqs
from tests.harness.stack import flying_stack, free_ports, port_args, run_gcs


# -- gcs sitl square --------------------------------------------------------------------------
def test_gcs_sitl_square_reports_progress_and_matches_simulate(tmp_path):
    from pymavlink import mavutil

    sc = load_scenario("square")
    seqs = waypoint_seqs(sc.mission_items())
    assert seqs == [0, 1, 2, 4, 6]
    ports = free_ports(3)
    out = tmp_path / "sitl"
    r = run_gcs("sitl", "square", "--out", str(out), *port_args(ports), timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr

    mlog = mavutil.mavlink_connection(str(out / "flight.tlog"))
    reached, states, acks, texts = [], [], [], []
    while (m := mlog.recv_match()) is not None:
        if m.get_srcSystem() != 1:
            continue  # the ground station's own messages are in the tlog too
        ty = m.get_type()
        if ty == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
            texts.append(f"<reached {m.seq}>")
        elif ty == "MISSION_CURRENT":
            states.append((m.seq, getattr(m, "mission_state", None)))
        elif ty == "MISSION_ACK":
            acks.append((m.type, m.mission_type))
        elif ty == "STATUSTEXT":
            texts.append(m.text)
    assert reached == seqs
    assert acks == [(M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_MISSION)]
    assert states and states[-1][0] == seqs[-1]
    if states[-1][1] is not None:  # mission_state exists in this pymavlink
        assert states[-1][1] == M.MISSION_STATE_COMPLETE
        assert (0, M.MISSION_STATE_NOT_STARTED) in states  # after the upload
        assert any(s == M.MISSION_STATE_ACTIVE for _, s in states)
    joined = " | ".join(texts)
    for i, seq in enumerate(seqs):
        assert f"reached waypoint {i} (item {seq})" in joined, joined
    assert "mission complete" in joined
    assert joined.index("mission complete") > joined.index(f"<reached {seqs[-1]}>")

    sim = tmp_path / "sim"
    r = run_gcs("simulate", "square", "--out", str(sim))
    assert r.returncode == 0, r.stderr
    s_cols, l_cols = read_csv(sim / "telemetry.csv"), read_csv(out / "telemetry.csv")
    assert l_cols["t"] == s_cols["t"]  # same frames
    assert len(l_cols["t"]) == int(sc.duration * sc.rate) + 1
    for c in COLUMNS:
        d = np.max(np.abs(np.array(l_cols[c]) - np.array(s_cols[c])))
        assert d < 2e-5, f"{c}: sitl and simulate differ by {d}"


# -- commands against a running stack ---------------------------------------------------------
def _download_lines(fw) -> list[str]:
    r = fw.gcs("mission", "download")
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout.splitlines()


def _assert_square_listed(lines: list[str]) -> None:
    assert lines[0] == "7 items"
    wps = [ln.split() for ln in lines if "WAYPOINT" in ln]
    assert [int(w[0]) for w in wps] == [0, 1, 2, 4, 6]
    assert [(float(w[3]), float(w[5]), float(w[7])) for w in wps] == SQUARE
    assert all("(ENU m)" in ln for ln in lines if "WAYPOINT" in ln)
    speeds = [ln.split() for ln in lines if "CHANGE_SPEED" in ln]
    assert [(int(s[0]), s[2]) for s in speeds] == [(3, "0.8"), (5, "0.5")]


def test_mission_commands_on_a_running_stack(tmp_path):
    sc = load_scenario("square")
    with flying_stack(tmp_path, bridge_args=("square",)) as fw:
        r = fw.gcs("upload", "square")
        assert r.returncode == 0, r.stdout + r.stderr
        assert "uploaded a mission of 7 items (5 waypoints)" in r.stdout
        _assert_square_listed(_download_lines(fw))

        # a refused upload names the firmware's reason and keeps the square
        with fw.client() as c:
            with pytest.raises(ClientError) as e:
                upload_mission(c, mission(BACKTRACK))
            assert "MAV_MISSION_INVALID" in str(e.value)
            assert "turn back too sharply" in str(e.value)
            assert download_mission(c) == sc.mission_items()
        _assert_square_listed(_download_lines(fw))

        r = fw.gcs("mission", "clear")
        assert r.returncode == 0 and "mission cleared" in r.stdout, r.stdout + r.stderr
        assert _download_lines(fw) == ["0 items"]

        # a scenario without a mission clears the one the vehicle holds
        r = fw.gcs("upload", "square")
        assert r.returncode == 0, r.stdout + r.stderr
        assert _download_lines(fw)[0] == "7 items"
        r = fw.gcs("upload", "paper")
        assert r.returncode == 0, r.stdout + r.stderr
        assert _download_lines(fw) == ["0 items"]

        # arm + start with the square: it is flown, and reports the waypoints reached
        r = fw.gcs("upload", "square")
        assert r.returncode == 0, r.stdout + r.stderr
        with fw.client() as c:
            assert c.arm() == M.MAV_RESULT_ACCEPTED
            assert c.start() == M.MAV_RESULT_ACCEPTED, c.statustexts
            reached: list[int] = []
            end = time.monotonic() + 20.0
            # (the STATUSTEXT follows the MISSION_ITEM_REACHED; wait for both)
            while time.monotonic() < end and not (
                    1 in reached and "reached waypoint 1 (item 1)" in c.statustexts):
                reached += [m.seq for m in c.recv(0.05) if m.get_type() == "MISSION_ITEM_REACHED"]
            assert reached[:2] == [0, 1], (reached, c.statustexts)
            texts = " | ".join(c.statustexts)
            assert "maneuver started" in texts and "reached waypoint 1 (item 1)" in texts
            assert c.disarm() == M.MAV_RESULT_ACCEPTED


def test_upload_during_a_mission_flight_is_flown_and_progress_stays_consistent(tmp_path):
    """A mission uploaded while one flies replaces it: the vehicle stops where it is and flies
    the new one from its first item, its progress messages naming the new items; a clear in
    flight leaves the plan flying and the store empty, and progress messages stop naming items
    the store no longer has."""
    line = [MissionItem.waypoint(i, float(i), 2.0, 1.0) for i in range(3)]
    with flying_stack(tmp_path, bridge_args=("square",)) as fw:
        r = fw.gcs("upload", "square")
        assert r.returncode == 0, r.stdout + r.stderr
        with fw.client() as c:
            assert c.arm() == M.MAV_RESULT_ACCEPTED
            assert c.start() == M.MAV_RESULT_ACCEPTED, c.statustexts
            reached: list[int] = []
            end = time.monotonic() + 20.0
            while 1 not in reached and time.monotonic() < end:
                reached += [m.seq for m in c.recv(0.05) if m.get_type() == "MISSION_ITEM_REACHED"]
            assert 1 in reached, c.statustexts
            upload_mission(c, line)  # accepted in flight
            assert [it.seq for it in download_mission(c)] == [0, 1, 2]
            new: list[int] = []
            end = time.monotonic() + 60.0
            while time.monotonic() < end and "mission complete" not in " ".join(c.statustexts):
                new += [m.seq for m in c.recv(0.05) if m.get_type() == "MISSION_ITEM_REACHED"]
            assert new == [0, 1, 2], (new, c.statustexts)
            texts = " | ".join(c.statustexts)
            assert "mission: 3 waypoints" in texts and "flying it from here" in texts, texts
            assert "reached waypoint 2 (item 2)" in texts
            assert c.disarm() == M.MAV_RESULT_ACCEPTED
            # a clear during a flight: the plan keeps flying, nothing reported on the empty store
            assert c.arm() == M.MAV_RESULT_ACCEPTED
            assert c.start() == M.MAV_RESULT_ACCEPTED, c.statustexts
            r = fw.gcs("mission", "clear")
            assert r.returncode == 0, r.stderr
            # what the firmware sent before it took the clear (it acknowledged the clear, so
            # all of that is in this client's socket buffer by now) does not count
            while c.recv(0.0):
                pass
            n_texts = len(c.statustexts)
            after: list[int] = []
            end = time.monotonic() + 30.0
            while time.monotonic() < end and "mission complete" not in " ".join(
                    c.statustexts[n_texts:]):
                after += [m.seq for m in c.recv(0.05) if m.get_type() == "MISSION_ITEM_REACHED"]
            texts = c.statustexts[n_texts:]
            assert c.disarm() == M.MAV_RESULT_ACCEPTED
    assert "mission complete" in " ".join(texts), texts  # the line was flown to its end
    assert not [t for t in texts if "cannot set current item" in t], texts
    assert after == [], after  # no MISSION_ITEM_REACHED for items of an emptied store
