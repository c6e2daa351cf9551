"""The ground station's parameter client in process: a vehicle (a UdpLink served by a thread)
whose list stream loses every third PARAM_VALUE. Against the real firmware process:
tests/integration/test_gcs_client.py and tests/e2e/test_gcs_client.py.
"""

from __future__ import annotations

from groundstation.client.vehicle import VehicleClient


def test_param_list_rerequests_missing_indices() -> None:
    """A vehicle whose list stream loses every third PARAM_VALUE: the client fills the gaps
    with PARAM_REQUEST_READ by index (as the parameter protocol recommends)."""
    import threading

    from pymavlink.dialects.v20 import common as mavlink

    from fcu.mavlink.link import UdpLink

    vehicle = UdpLink(("127.0.0.1", 0), sysid=1, compid=1)
    names = [f"P{i}" for i in range(30)]
    reads: list[int] = []
    done = threading.Event()

    def value(i: int) -> mavlink.MAVLink_param_value_message:
        return mavlink.MAVLink_param_value_message(names[i].encode(), float(i), 9, len(names), i)

    def serve() -> None:
        import select

        while not done.is_set():
            select.select([vehicle.sock], [], [], 0.02)
            for msg, addr in vehicle.recv():
                if msg.get_type() == "PARAM_REQUEST_LIST":
                    for i in range(len(names)):
                        if i % 3:
                            vehicle.send(value(i), addr)
                elif msg.get_type() == "PARAM_REQUEST_READ":
                    reads.append(msg.param_index)
                    vehicle.send(value(msg.param_index), addr)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        with VehicleClient("127.0.0.1", vehicle.address[1]) as c:
            got = c.param_list(3.0)
    finally:
        done.set()
        th.join(2)
        vehicle.close()
    assert got == {n: float(i) for i, n in enumerate(names)}
    assert sorted(reads) == list(range(0, len(names), 3))
