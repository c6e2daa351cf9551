"""A simulator speaking PX4's simulator MAVLink API, for the firmware's PX4 plant link: a TCP
server on 127.0.0.1 (as jMAVSim, Gazebo Classic and RotorPy listen on 4560) that sends
HIL_STATE_QUATERNION and HIL_SENSOR frames built from ENU/FLU states and reads
HIL_ACTUATOR_CONTROLS, with pymavlink."""

from __future__ import annotations

import select
import socket
import time

from pymavlink.dialects.v20 import common as M

from fcu import frames

LAT0, LON0, ALT0 = 40.0, -74.3, 10.0  # where the fake simulator puts its origin


class FakePx4Sim:
    """The simulator end: ``accept`` the firmware, then ``frame`` / ``controls`` in turn."""

    def __init__(self, port: int = 0) -> None:
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(("127.0.0.1", port))
        self.server.listen(1)
        self.port = self.server.getsockname()[1]
        self.conn: socket.socket | None = None
        self.mav = M.MAVLink(None, srcSystem=1, srcComponent=51)
        self.rx = M.MAVLink(None)
        self.rx.robust_parsing = True
        self.received: list[M.MAVLink_message] = []

    def accept(self, timeout: float = 10.0) -> M.MAVLink_message:
        """Take the firmware's connection; returns its first message (PX4 sends HEARTBEAT)."""
        self.server.settimeout(timeout)
        self.conn, _ = self.server.accept()
        self.rx = M.MAVLink(None)
        self.rx.robust_parsing = True
        self.received = []
        return self.wait(lambda m: True, timeout)

    def drop(self) -> None:
        """Close the firmware's connection (a simulator that quit)."""
        if self.conn is not None:
            self.conn.close()
            self.conn = None

    def close(self) -> None:
        self.drop()
        self.server.close()

    def send(self, *msgs: M.MAVLink_message) -> None:
        data = b""
        for m in msgs:
            data += m.pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256
        self.conn.sendall(data)

    def raw(self, data: bytes) -> None:
        self.conn.sendall(data)

    def _pump(self, timeout: float) -> None:
        r, _, _ = select.select([self.conn], [], [], timeout)
        if r:
            data = self.conn.recv(65536)
            if not data:
                raise ConnectionError("the firmware closed the connection")
            for m in self.rx.parse_buffer(data) or []:
                if not isinstance(m, M.MAVLink_bad_data):
                    self.received.append(m)

    def wait(self, match, timeout: float = 2.0) -> M.MAVLink_message:
        """The first message received (and not yet taken) that ``match``es."""
        t_end = time.monotonic() + timeout
        while True:
            for i, m in enumerate(self.received):
                if match(m):
                    return self.received.pop(i)
            left = t_end - time.monotonic()
            if left <= 0:
                raise AssertionError("no matching message from the firmware")
            self._pump(left)

    def controls(self, timeout: float = 2.0) -> M.MAVLink_hil_actuator_controls_message:
        return self.wait(lambda m: m.get_type() == "HIL_ACTUATOR_CONTROLS", timeout)

    def no_controls(self, wait: float = 0.3) -> bool:
        """True if no HIL_ACTUATOR_CONTROLS arrives within ``wait`` [s] (one that does is
        taken)."""
        try:
            self.controls(wait)
        except AssertionError:
            return True
        return False

    @staticmethod
    def state_msg(t_usec: int, r=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), eta=(0.0, 0.0, 0.0),
                  omega=(0.0, 0.0, 0.0)) -> M.MAVLink_hil_state_quaternion_message:
        """HIL_STATE_QUATERNION of an ENU/FLU state about (LAT0, LON0, ALT0)."""
        lat, lon, alt = frames.enu_to_geodetic(*r, LAT0, LON0, ALT0)
        q = frames.quat_enu_flu_to_ned_frd(frames.quat_from_euler(*eta))
        vn = frames.enu_to_ned(v)
        p, qq, rr = frames.flu_to_frd(omega)
        return M.MAVLink_hil_state_quaternion_message(
            t_usec, list(q), p, qq, rr, int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round(alt * 1000)), *(int(round(x * 100)) for x in vn), 0, 0, 0, 0, -1000)

    @staticmethod
    def sensor_msg(t_usec: int, omega=(0.0, 0.0, 0.0), imu: int = 0,
                   fields: int = 0b111111) -> M.MAVLink_hil_sensor_message:
        """HIL_SENSOR with the FLU body rates as an FRD gyro (and a level accelerometer)."""
        g = frames.flu_to_frd(omega)
        return M.MAVLink_hil_sensor_message(t_usec, 0.0, 0.0, -9.81, *g, 0.0, 0.0, 0.0, 0.0,
                                            0.0, 0.0, 25.0, fields, imu)

    def frame(self, t_usec: int, r=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), eta=(0.0, 0.0, 0.0),
              omega=(0.0, 0.0, 0.0), sensor_first: bool = False) -> None:
        """One lockstep frame: ground truth then the IMU (RotorPy's order), or the reverse."""
        msgs = [self.state_msg(t_usec, r, v, eta, omega), self.sensor_msg(t_usec, omega)]
        self.send(*(msgs[::-1] if sensor_first else msgs))
