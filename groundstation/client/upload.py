"""Uploading a scenario to a vehicle: its parameters (the ones that differ, every echo checked)
and then its waypoint mission, or a cleared mission when the scenario flies its [path]. One
function for every caller: ``gcs upload``, ``gcs param load``, ``gcs sitl`` and ``gcs bench``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from groundstation.client.mission import clear_mission, upload_mission
from groundstation.client.vehicle import VehicleClient, wire_value
from sim_bridge.scenario import Scenario

PASSES = 3  # refused sets are retried while a pass makes progress (order dependencies)


@dataclass
class ParamUpload:
    """What setting a set of parameters did."""

    changed: int = 0  # accepted sets
    unchanged: int = 0  # already the wanted value
    refused: dict[str, tuple[float, str | None]] = field(default_factory=dict)  # value kept, why
    unknown: list[str] = field(default_factory=list)  # names the vehicle does not have
    store_error: str | None = None  # the vehicle took the values but could not store them

    @property
    def ok(self) -> bool:
        return not self.refused and not self.unknown and self.store_error is None

    def refusals(self) -> str:
        """The refusals in one line."""
        return "; ".join([f"{n}: {why or f'echo {kept!r}'}"
                          for n, (kept, why) in self.refused.items()]
                         + [f"{n}: the vehicle has no such parameter" for n in self.unknown]
                         + ([self.store_error] if self.store_error else []))


def set_parameters(client: VehicleClient, wanted: Mapping[str, float],
                   current: Mapping[str, float], timeout: float = 1.0,
                   alive: Callable[[], None] | None = None) -> ParamUpload:
    """Set every parameter of ``wanted`` whose value differs from ``current`` (both as the
    vehicle holds them: fcu.params table types, float32). Refused sets are retried in later
    passes while a pass makes progress (a change can depend on another, e.g. LIM_KHAT_MIN <
    LIM_KHAT_MAX). ``timeout`` [s] per attempt; ``alive()`` is called before every set (it
    raises to stop the upload, e.g. when a launcher's process died)."""
    res = ParamUpload(unknown=[n for n in wanted if n not in current])
    todo = [n for n in wanted if n in current and current[n] != wanted[n]]
    res.unchanged = len(wanted) - len(todo) - len(res.unknown)
    for _ in range(PASSES):
        res.refused = {}
        for name in todo:
            if alive is not None:
                alive()
            ok, echoed, reason = client.param_set(name, wanted[name], timeout=timeout)
            if ok and client.store_error:
                res.store_error = client.store_error
            if ok:
                res.changed += 1
            else:
                res.refused[name] = (echoed, reason)
        if not res.refused or len(res.refused) == len(todo):
            break
        todo = list(res.refused)
    return res


def upload_scenario(client: VehicleClient, sc: Scenario, timeout: float = 1.0,
                    list_timeout: float = 5.0, alive: Callable[[], None] | None = None
                    ) -> tuple[ParamUpload, int]:
    """Make the vehicle's parameters the scenario's, then (only if every parameter was taken)
    upload its mission, or clear the vehicle's mission when the scenario flies its [path].
    Returns (what the parameter upload did, mission items uploaded). ``alive`` as in
    ``set_parameters``, also called before the mission."""
    wanted = {n: wire_value(n, v) for n, v in sc.params.items()}
    res = set_parameters(client, wanted, client.param_list(list_timeout), timeout, alive)
    if not res.ok:
        return res, 0
    if alive is not None:
        alive()
    if sc.waypoints:  # the mission needs the MIS_ parameters first
        items = sc.mission_items()
        upload_mission(client, items)
        return res, len(items)
    clear_mission(client)  # the file's [path] is to be flown: no mission left over
    return res, 0
