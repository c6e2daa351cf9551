"""A crash of the firmware process mid-flight: kill -9 while flying with the plant bridge, restart
on the same ``--params`` file (the bridge switches to the new firmware's address): every
parameter set before the kill is back, and the vehicle flies again. Kills during saves:
tests/integration/test_crash.py."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as M

from fcu.mavlink.params_file import read_params
from groundstation.client.vehicle import VehicleClient, wire_value
from tests.harness.stack import STORE, flying_stack, kill9, maneuver_row, running, store_warnings

pytestmark = pytest.mark.usefixtures("no_process_left")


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
            maneuver_row(c, 1.0, timeout=20.0)  # flying
            for name, value in IN_FLIGHT.items():  # parameters the maneuver does not lock
                assert c.param_set(name, value)[0], name
            maneuver_row(c, 2.0, timeout=20.0)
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
            maneuver_row(c, 1.0, timeout=20.0)  # it flies again
            track = positions(c, 0.5)
            assert len(track) > 1 and track[0] != track[-1], "the vehicle does not move"
            assert c.disarm() == ok
