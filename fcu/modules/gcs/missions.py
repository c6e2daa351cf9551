"""The mission protocol server wired to the navigator: uploads become flight plans, the
flight's progress becomes MISSION_CURRENT and MISSION_ITEM_REACHED.

An upload is validated by fcu.modules.navigator.mission.build_plan (the plan or the reason it
cannot be flown) and refused while a maneuver runs (the flying plan's items and progress stay
what they are); a committed upload is the navigator's stored mission from the next start. As
the vehicle flies, the waypoints the navigator has reached are reported on the stored mission
while it is the flying one (a clear during the flight leaves the plan flying but the store
empty).
"""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from fcu.contracts import Severity
from fcu.mavlink.mission_item import MissionItem
from fcu.modules.core import FirmwareCore
from fcu.modules.gcs.mission_server import MissionServer, SendFn, Verdict
from fcu.modules.navigator.mission import MissionPlan, build_plan

M = mavlink


class Missions:
    """The mission server of one vehicle and its link to the navigator."""

    def __init__(self, sysid: int, core: Callable[[], FirmwareCore], send: SendFn,
                 broadcast: Callable[[M.MAVLink_message], None],
                 statustext: Callable[..., None]) -> None:
        self._core = core  # the core is replaced on reboot; the mission store survives
        self.statustext = statustext
        self._plan: MissionPlan | None = None  # validated for the upload being committed
        self.server = MissionServer(sysid, 1, send=send, validate=self._validate,
                                    on_commit=self._committed, broadcast=broadcast)

    def _validate(self, items: list[MissionItem]) -> Verdict:
        core = self._core()
        if core.running:
            return (M.MAV_MISSION_DENIED, "mission upload refused while the maneuver runs: "
                    "disarm first (the flying path is kept)")
        if not items:
            self._plan = None
            return None
        plan = build_plan(items, core.values)
        if isinstance(plan, str):
            return plan
        self._plan = plan
        return None

    def _committed(self, items: list[MissionItem]) -> None:
        self._core().set_mission(self._plan if items else None)
        if items and self._plan is not None:
            p = self._plan.path
            self.statustext(f"mission: {len(p.knots)} waypoints, {p.length:.1f} m of path; "
                            "flown from the next start", Severity.INFO)
        else:
            self.statustext("mission cleared: the PTH_ path is flown", Severity.INFO)

    def report_progress(self) -> None:
        """Report the waypoints the navigator reached since the last call."""
        nav = self._core().navigator
        plan = nav.flying
        if not nav.reached or plan is None:
            return
        stored = tuple(self.server.items) == plan.items
        for seq in nav.reached:
            if stored:
                self.server.reached(seq)
            self.statustext(f"reached waypoint {plan.waypoint_seqs.index(seq)} (item {seq})",
                            Severity.INFO)
        nav.reached.clear()
        if nav.next_wp < len(plan.waypoint_seqs):
            if stored:
                self.server.set_current(plan.waypoint_seqs[nav.next_wp], M.MISSION_STATE_ACTIVE)
        else:
            if stored:
                self.server.set_state(M.MISSION_STATE_COMPLETE)
            self.statustext("mission complete: holding at the last waypoint", Severity.INFO)
