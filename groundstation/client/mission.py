"""The ground station's side of the MAVLink mission protocol
(https://mavlink.io/en/services/mission.html) for flight plans (MAV_MISSION_TYPE_MISSION), on a
connected ``groundstation.client.vehicle.VehicleClient``; the vehicle side is
``fcu.modules.gcs.mission_server``.

* ``upload_mission``: MISSION_COUNT, then every MISSION_REQUEST_INT (or legacy MISSION_REQUEST)
  is answered with the MISSION_ITEM_INT asked for, until the vehicle's MISSION_ACK. MISSION_COUNT
  is resent when nothing answers it within ``timeout``; the last item is resent when no next
  request (or ACK) follows it within ``item_timeout`` (the last one: ``timeout``, the vehicle
  validates then); ``retries`` times each.
* ``download_mission``: MISSION_REQUEST_LIST (resent after ``timeout``), then each item in turn
  with MISSION_REQUEST_INT (re-requested after ``item_timeout``), then MISSION_ACK ACCEPTED.
* ``clear_mission``: MISSION_CLEAR_ALL until its MISSION_ACK.

Every failure raises ``ClientError``: no answer after the retries, or a MISSION_ACK refusing the
operation; a refusal's message names the MAV_MISSION_RESULT and the vehicle's STATUSTEXT
reason, e.g. ``mission upload refused: MAV_MISSION_INVALID: mission refused: ...``.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from fcu.mavlink.mission_item import MISSION_TYPE, MissionItem, result_name
from groundstation.client.vehicle import REASON_LINGER, ClientError, Message, VehicleClient

M = mavlink

__all__ = ["ClientError", "MissionItem", "clear_mission", "download_mission", "upload_mission"]


_TRANSACTION = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK",
                          "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM"})
_BACKLOG = 1000  # unmatched transaction messages kept by an _Inbox


# -- helpers ---------------------------------------------------------------------------------
class _Inbox:
    """The messages of one mission operation. Unlike ``VehicleClient._wait_for`` (which parks
    every other message of the batch it found its match in where no later wait looks), every
    mission-transaction message received is looked at by the following waits, in order, so a
    burst (a re-request and the next request in one read) loses nothing. Other messages go to
    the client's ``recv`` queue."""

    def __init__(self, client: VehicleClient) -> None:
        self.client = client
        self.backlog: deque[Message] = deque(maxlen=_BACKLOG)

    def _take(self, match: Callable[[Message], bool]) -> Message | None:
        for i, m in enumerate(self.backlog):
            if match(m):
                del self.backlog[i]
                return m
        return None

    def wait(self, match: Callable[[Message], bool], timeout: float) -> Message | None:
        """The first message (in arrival order) ``match``ing within ``timeout`` s, or None."""
        deadline = time.monotonic() + timeout
        while True:
            found = self._take(match)
            if found is not None:
                return found
            now = time.monotonic()
            if now >= deadline:
                return None
            for m in self.client._pump(deadline - now):
                if m.get_type() in _TRANSACTION:
                    self.backlog.append(m)
                else:
                    self.client._pending.append(m)


def _ours(client: VehicleClient, msg: Message, *types: str) -> bool:
    """True for a flight-plan mission message of one of ``types`` from the target component,
    addressed to us (or to everyone)."""
    if msg.get_type() not in types or msg.get_srcComponent() != client.target_component:
        return False
    ts = getattr(msg, "target_system", 0)
    if ts not in (0, client.link.mav.srcSystem):
        return False
    return int(getattr(msg, "mission_type", MISSION_TYPE) or 0) == MISSION_TYPE


def _ack(client: VehicleClient, result: int) -> None:
    client.send(M.MAVLink_mission_ack_message(client.target_system, client.target_component,
                                              result, MISSION_TYPE))


def _refusal(client: VehicleClient, what: str, result: int) -> ClientError:
    """The ClientError for a MISSION_ACK ``result`` refusing ``what``, with the STATUSTEXT
    reason(s) seen meanwhile (waiting up to REASON_LINGER s for one)."""
    texts = client._take_texts()
    deadline = time.monotonic() + REASON_LINGER
    while not texts and time.monotonic() < deadline:
        client._pending.extend(client._pump(deadline - time.monotonic()))
        texts = client._take_texts()
    reason = f": {'; '.join(texts)}" if texts else ""
    return ClientError(f"{what} refused: {result_name(result)}{reason}")


def _items(items: Iterable[Any]) -> list[MissionItem]:
    out = []
    for i, item in enumerate(items):
        try:
            out.append(MissionItem.coerce(item, seq=i))
        except ValueError as e:
            raise ValueError(f"mission item {i}: {e}") from None
    if len(out) > 65535:
        raise ValueError(f"a mission has at most 65535 items, got {len(out)}")
    return out


# -- operations ------------------------------------------------------------------------------
def upload_mission(client: VehicleClient, items: Iterable[Any], timeout: float = 1.5,
                   item_timeout: float = 0.25, retries: int = 5) -> None:
    """Upload ``items`` (MissionItems, dicts of their fields or objects with those attributes;
    numbered 0.. in list order whatever their own seq) as the vehicle's mission; returns when
    the vehicle acknowledges MAV_MISSION_ACCEPTED. An empty list clears the mission.

    ValueError for items that cannot be sent; ClientError if the vehicle refuses (the message
    names the MAV_MISSION_RESULT and the vehicle's reason) or stops answering."""
    mission = _items(items)
    n = len(mission)
    count_msg = M.MAVLink_mission_count_message(client.target_system, client.target_component,
                                                n, MISSION_TYPE)
    inbox = _Inbox(client)
    client._take_texts()
    client.send(count_msg)
    last: int | None = None  # seq of the last item sent
    silent = 0  # timeouts in a row
    while True:
        if last is None or last == n - 1:
            wait = timeout
        else:
            wait = item_timeout
        msg = inbox.wait(lambda m: _ours(client, m, "MISSION_REQUEST_INT", "MISSION_REQUEST",
                                         "MISSION_ACK"), wait)
        if msg is None:
            silent += 1
            if silent > retries:
                got = "no request" if last is None else f"nothing after item {last}"
                raise ClientError(f"mission upload to system {client.target_system} at "
                                  f"{client.where} failed: {got} within {wait:g} s, "
                                  f"{retries + 1} times")
            if last is None:
                client.send(count_msg)
            else:
                client.send(mission[last].to_msg(client.target_system, client.target_component))
            continue
        if msg.get_type() == "MISSION_ACK":
            result = int(msg.type)
            if result != M.MAV_MISSION_ACCEPTED:
                raise _refusal(client, "mission upload", result)
            if n == 0 or last == n - 1:
                return
            continue  # an ACCEPTED before all items were sent is stale (an earlier operation)
        seq = int(msg.seq)
        if not 0 <= seq < n:
            _ack(client, M.MAV_MISSION_INVALID_SEQUENCE)
            raise ClientError(f"mission upload failed: the vehicle asked for item {seq} of a "
                              f"{n}-item mission")
        client.send(mission[seq].to_msg(client.target_system, client.target_component))
        last = seq
        silent = 0


def download_mission(client: VehicleClient, timeout: float = 1.5, item_timeout: float = 0.25,
                     retries: int = 5) -> list[MissionItem]:
    """The vehicle's mission, item by item (MISSION_ITEM_INT; a legacy MISSION_ITEM is accepted
    too); ClientError if the vehicle refuses or stops answering."""
    ts, tc = client.target_system, client.target_component
    list_msg = M.MAVLink_mission_request_list_message(ts, tc, MISSION_TYPE)
    inbox = _Inbox(client)
    client._take_texts()
    for _ in range(retries + 1):
        client.send(list_msg)
        msg = inbox.wait(lambda m: _ours(client, m, "MISSION_COUNT", "MISSION_ACK"), timeout)
        if msg is not None:
            break
    else:
        raise ClientError(f"no MISSION_COUNT from system {ts} at {client.where} after "
                          f"{retries + 1} requests")
    if msg.get_type() == "MISSION_ACK":
        raise _refusal(client, "mission download", int(msg.type))
    count = int(msg.count)
    out: list[MissionItem] = []
    for seq in range(count):
        request = M.MAVLink_mission_request_int_message(ts, tc, seq, MISSION_TYPE)
        for _ in range(retries + 1):
            client.send(request)
            msg = inbox.wait(lambda m, s=seq: _ours(client, m, "MISSION_ACK") or (
                _ours(client, m, "MISSION_ITEM_INT", "MISSION_ITEM") and m.seq == s),
                item_timeout)
            if msg is not None:
                break
        else:
            _ack(client, M.MAV_MISSION_OPERATION_CANCELLED)
            raise ClientError(f"mission download from system {ts} at {client.where} failed: "
                              f"no item {seq} of {count} after {retries + 1} requests")
        if msg.get_type() == "MISSION_ACK":
            raise _refusal(client, "mission download", int(msg.type))
        try:
            item = (MissionItem.from_msg(msg) if msg.get_type() == "MISSION_ITEM_INT"
                    else MissionItem.from_float_msg(msg))
        except (ValueError, TypeError, OverflowError) as e:
            _ack(client, M.MAV_MISSION_INVALID)
            raise ClientError(f"mission download failed: item {seq} unusable: {e}") from None
        out.append(item)
    _ack(client, M.MAV_MISSION_ACCEPTED)
    return out


def clear_mission(client: VehicleClient, timeout: float = 1.5, retries: int = 5) -> None:
    """Clear the vehicle's mission (MISSION_CLEAR_ALL); ClientError if refused or unanswered."""
    msg_out = M.MAVLink_mission_clear_all_message(client.target_system, client.target_component,
                                                  MISSION_TYPE)
    inbox = _Inbox(client)
    client._take_texts()
    for _ in range(retries + 1):
        client.send(msg_out)
        ack = inbox.wait(lambda m: _ours(client, m, "MISSION_ACK"), timeout)
        if ack is None:
            continue
        if int(ack.type) != M.MAV_MISSION_ACCEPTED:
            raise _refusal(client, "mission clear", int(ack.type))
        return
    raise ClientError(f"no MISSION_ACK to MISSION_CLEAR_ALL from system {client.target_system} "
                      f"at {client.where} after {retries + 1} attempts")
