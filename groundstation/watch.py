"""``gcs watch``: a live view of one vehicle (rich in a terminal, one plain line per second
otherwise): state and PX4 mode, position against r_d, tracking errors, m_hat, rho and the speed
assignment, thrust, mission progress, link health and the last STATUSTEXT."""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

from fcu.frames import euler_from_quat, ned_to_enu
from fcu.mavlink import px4_modes
from fcu.mavlink.text import c_string
from groundstation.link_options import common_options, connect

MAV_MODE_FLAG_SAFETY_ARMED = 128


class WatchState:
    """What ``gcs watch`` shows, updated message by message."""

    def __init__(self) -> None:
        self.armed: bool | None = None
        self.mode = "?"
        self.r: tuple[float, float, float] | None = None
        self.r_d: tuple[float, float, float] | None = None
        self.named: dict[str, float] = {}
        self.thrust: float | None = None
        self.drop_pct: float | None = None
        self.att: tuple[float, float, float] | None = None  # NED Euler angles [rad]
        self.att_d: tuple[float, float, float] | None = None
        self.mission: tuple[int, int, int] | None = None  # (seq, total, mission_state)
        self.reached: int | None = None
        self.last_hb = -math.inf
        self._stamps: list[float] = []

    def update(self, msg: Any, now: float) -> None:
        """Take one message received at ``now`` (time.monotonic)."""
        self._stamps.append(now)
        t = msg.get_type()
        if t == "HEARTBEAT":
            self.armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = px4_modes.name(msg.custom_mode)
            self.last_hb = now
        elif t == "LOCAL_POSITION_NED":
            self.r = tuple(ned_to_enu((msg.x, msg.y, msg.z)))
        elif t == "POSITION_TARGET_LOCAL_NED":
            self.r_d = tuple(ned_to_enu((msg.x, msg.y, msg.z)))
        elif t == "NAMED_VALUE_FLOAT":
            self.named[c_string(msg.name)] = float(msg.value)
        elif t == "ATTITUDE_TARGET":
            self.thrust = float(msg.thrust)
            self.att_d = euler_from_quat(msg.q)
        elif t == "ATTITUDE":
            self.att = (msg.roll, msg.pitch, msg.yaw)
        elif t == "MISSION_CURRENT":
            self.mission = (msg.seq, getattr(msg, "total", 0), getattr(msg, "mission_state", 0))
        elif t == "MISSION_ITEM_REACHED":
            self.reached = msg.seq
        elif t == "SYS_STATUS":
            self.drop_pct = msg.drop_rate_comm / 100.0 if msg.drop_rate_comm >= 0 else None

    def rate(self, now: float) -> float:
        """Messages per second over the last second."""
        self._stamps = [s for s in self._stamps if now - s <= 1.0]
        return float(len(self._stamps))

    def fields(self, now: float, last_text: str | None) -> list[tuple[str, str]]:
        """(label, text) pairs of everything shown."""
        def num(x: float | None, fmt: str = ".3f") -> str:
            return "-" if x is None else format(x, fmt)

        def vec(v: tuple[float, float, float] | None) -> str:
            return "-" if v is None else f"({v[0]:+.3f}, {v[1]:+.3f}, {v[2]:+.3f})"

        err = None
        if self.r is not None and self.r_d is not None:
            err = math.dist(self.r, self.r_d)
        n = self.named
        rho_dot = n["v_s"] - n["w_s"] if "v_s" in n and "w_s" in n else None
        att_err = None
        if self.att is not None and self.att_d is not None:
            d = [a - b for a, b in zip(self.att, self.att_d)]
            d[2] = (d[2] + math.pi) % (2 * math.pi) - math.pi
            att_err = math.sqrt(sum(x * x for x in d))
        states = {1: "not started", 2: "active", 3: "paused", 4: "complete"}
        if self.mission is None or self.mission[1] in (0, 65535):
            mission = "none"  # (the PTH_ path, or a mode: the state says which)
        else:
            seq, total, st = self.mission
            mission = f"item {seq} of {total}, {states.get(st, '-')}"
            if self.reached is not None:
                mission += f", reached {self.reached}"
        since = now - self.last_hb
        armed = "-" if self.armed is None else ("ARMED" if self.armed else "disarmed")
        return [
            ("state", f"{armed} {self.mode}"),
            ("r (ENU) [m]", vec(self.r)),
            ("r_d [m]", vec(self.r_d)),
            ("|r - r_d| [m]", num(err, ".4f")),
            ("|eta - eta_d| [rad]", num(att_err, ".4f")),
            ("m_hat [kg]", num(n.get("m_hat"), ".4f")),
            ("rho", num(n.get("rho"), ".4f")),
            ("w_s / v_s [1/s]", f"{num(n.get('w_s'), '.4f')} / {num(n.get('v_s'), '.4f')}"),
            ("rho_dot [1/s]", num(rho_dot, ".4f")),
            ("thrust [0..1]", num(self.thrust)),
            ("mission", mission),
            ("link", f"heartbeat {'-' if math.isinf(since) else f'{since:.1f} s'} ago, "
                     f"{self.rate(now):.0f} msg/s, drops "
                     f"{'-' if self.drop_pct is None else f'{self.drop_pct:.2f} %'}"),
            ("statustext", last_text or "-"),
        ]

    def line(self, now: float, last_text: str | None) -> str:
        """One plain line (when stdout is not a terminal)."""
        return " | ".join(f"{k} {v}" for k, v in self.fields(now, last_text))


def cmd_watch(args: argparse.Namespace) -> int:
    """``gcs watch``: a live view of the vehicle (plain lines when stdout is not a terminal)."""
    state = WatchState()
    end = time.monotonic() + args.duration if args.duration else math.inf
    with connect(args) as client:
        def pump(slice_s: float) -> float:
            msgs = client.recv(slice_s)
            now = time.monotonic()
            for m in msgs:
                state.update(m, now)
            return now

        def last_text() -> str | None:
            return client.statustexts[-1] if client.statustexts else None

        try:
            if sys.stdout.isatty():
                _watch_live(state, pump, last_text, end, client.where)
            else:
                next_line = time.monotonic() + 1.0
                while (now := pump(min(0.05, max(0.0, end - time.monotonic())))) < end:
                    if now >= next_line:
                        print(state.line(now, last_text()), flush=True)
                        next_line += 1.0
                print(state.line(time.monotonic(), last_text()), flush=True)
        except KeyboardInterrupt:
            pass
    return 0


def _watch_live(state: WatchState, pump: Any, last_text: Any, end: float, where: str) -> None:
    from rich.live import Live
    from rich.table import Table
    from rich.text import Text

    def render(now: float) -> Table:
        table = Table(title=f"vehicle at {where}", show_header=False, expand=False)
        table.add_column(style="bold")
        table.add_column()
        for k, v in state.fields(now, last_text()):
            table.add_row(Text(k), Text(v))  # Text: "[m]" is a unit, not rich markup
        return table

    with Live(render(time.monotonic()), refresh_per_second=4, transient=False) as live:
        next_draw = time.monotonic()
        while (now := pump(min(0.05, max(0.0, end - time.monotonic())))) < end:
            if now >= next_draw:
                live.update(render(now))
                next_draw = now + 0.25


def add_parser(sub: Any) -> None:
    """Register ``gcs watch`` on an argparse subparsers object."""
    from fcu.platform.argtypes import positive

    wp = sub.add_parser("watch", parents=[common_options()], help="a live view of the vehicle")
    wp.add_argument("--duration", type=positive("--duration"), metavar="S",
                    help="seconds to watch (default: until Ctrl-C)")
    wp.set_defaults(func=cmd_watch)
