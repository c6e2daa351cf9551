"""The mission protocol server wired to the navigator: uploads become flight plans, the
flight's progress becomes MISSION_CURRENT and MISSION_ITEM_REACHED.

An upload is validated by fcu.modules.navigator.mission.build_plan (the plan or the reason it
cannot be flown; a refused or failed upload leaves the stored mission, and what flies, as they
were). A committed upload is the navigator's stored mission; if a mission is flying, the
vehicle stops where it is and flies the new one from its first item (FirmwareCore.set_mission),
otherwise it is flown from the next start. As the vehicle flies, the items the navigator has
reached are reported on the stored mission while it is the flying one (a clear during the
flight leaves the plan flying but the store empty).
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
        if not items:
            self._plan = None
            return None
        plan = build_plan(items, core.values)
        if isinstance(plan, str):
            return plan
        self._plan = plan
        return None

    def _committed(self, items: list[MissionItem]) -> None:
        plan = self._plan if items else None
        flying = self._core().set_mission(plan)
        if plan is not None:
            for note in plan.notes:
                self.statustext(note, Severity.NOTICE)
            when = "flying it from here" if flying else "flown from the next start"
            self.statustext(f"mission: {plan.describe()}; {when}", Severity.INFO)
        else:
            self.statustext("mission cleared: the PTH_ path is flown", Severity.INFO)

    def report_progress(self) -> None:
        """Report the items the navigator reached since the last call."""
        nav = self._core().navigator
        plan = nav.flying
        if not nav.reached or plan is None:
            return
        stored = tuple(self.server.items) == plan.items
        for seq in nav.reached:
            if stored:
                self.server.reached(seq)
            if seq in plan.waypoint_seqs:
                text = f"reached waypoint {plan.waypoint_seqs.index(seq)} (item {seq})"
            else:
                text = f"reached item {seq}"
            self.statustext(text, Severity.INFO)
        nav.reached.clear()
        current = nav.current_seq
        if current is not None:
            if stored:
                self.server.set_current(current, M.MISSION_STATE_ACTIVE)
        else:
            if stored:
                self.server.set_state(M.MISSION_STATE_COMPLETE)
            last = plan.steps[-1].kind if plan.steps else "waypoints"
            self.statustext("mission complete" + (": holding at the last waypoint"
                                                  if last in ("waypoints", "wait") else ""),
                            Severity.INFO)
