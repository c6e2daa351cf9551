"""The firmware's side of the MAVLink mission protocol, as PX4 implements it
(https://mavlink.io/en/services/mission.html), for flight plans (MAV_MISSION_TYPE_MISSION) only;
requests for another mission type are answered MISSION_ACK MAV_MISSION_UNSUPPORTED.

* Upload (GCS -> vehicle): MISSION_COUNT opens a transaction with that ground station (its
  address and MAVLink identity); items 0..count-1 are requested in order with
  MISSION_REQUEST_INT (MISSION_REQUEST once the GCS answers with the legacy float MISSION_ITEM).
  An item not arriving within ``item_timeout`` is re-requested, up to ``retries`` times; then the
  upload is cancelled (MISSION_ACK MAV_MISSION_OPERATION_CANCELLED plus a STATUSTEXT). An item
  with another seq than the one requested is dropped and the expected one re-requested (a
  duplicate of the previous item, which a retry provokes, is dropped silently). When every
  item has arrived, ``validate(items)`` decides: a reason refuses the mission (MISSION_ACK
  MAV_MISSION_INVALID, or the code validate gives, plus a STATUSTEXT with the reason); None
  commits it: the stored mission is replaced in one assignment, ``on_commit(items)`` is called
  and MISSION_ACK MAV_MISSION_ACCEPTED sent. The old mission stays whenever an upload fails.
  MISSION_COUNT 0 and MISSION_CLEAR_ALL clear the mission. A new MISSION_COUNT from the same
  GCS restarts its transaction; one from another GCS meanwhile is DENIED. Counts above
  ``max_items`` are refused with MAV_MISSION_NO_SPACE.
* Download (vehicle -> GCS): MISSION_REQUEST_LIST is answered with MISSION_COUNT and takes a
  snapshot of the mission for that GCS; each MISSION_REQUEST_INT or legacy MISSION_REQUEST
  (seq) is answered with the MISSION_ITEM_INT of that snapshot, in any order and any number at
  once (MAVProxy requests every item in one burst); the GCS's MISSION_ACK ends it. A seq out of
  range is answered MISSION_ACK MAV_MISSION_INVALID_SEQUENCE.
* Progress: ``set_current`` / ``set_state`` broadcast MISSION_CURRENT (seq, total, mission_state)
  and ``reached`` broadcasts MISSION_ITEM_REACHED; ``mission_current()`` is the message for the
  firmware's 1 Hz stream.

Positions of local-frame items travel as the MISSION_ITEM_INT spec says: x and y as int32
metres * 1e4, z as a float32 in metres (``MissionItem.enu`` decodes MAV_FRAME_LOCAL_ENU and
MAV_FRAME_LOCAL_NED; global frames are converted by fcu.modules.navigator.mission about the home
point).

``handle`` never raises on what arrives: messages for another target (not our sysid/compid and
not 0), fields out of range and decoder oddities are answered or dropped, never propagated.
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from fcu.mavlink.mission_item import (
    MISSION_TYPE,
    UINT16_MAX,
    MissionItem,
    result_name,
)
from fcu.mavlink.text import statustext_messages
from fcu.modules.navigator.mission import MAX_MISSION_ITEMS

M = mavlink
Addr = Any  # whatever the link's send() takes as a destination, e.g. (host, port)
Message = mavlink.MAVLink_message
SendFn = Callable[[Message, Addr], Any]
BroadcastFn = Callable[[Message], Any]
#: ``validate``'s answer: None (accepted), a reason (MAV_MISSION_INVALID) or (MAV_MISSION_*, reason)
Verdict = str | tuple[int, str] | None
ValidateFn = Callable[[list["MissionItem"]], Verdict]

MAX_ITEMS = MAX_MISSION_ITEMS  # default cap on MISSION_COUNT
DOWNLOAD_LINGER = 10.0  # [s] a download snapshot is kept after the GCS's last request
_MAX_DOWNLOADS = 16  # download snapshots kept at once (oldest dropped)
_NOTICES = 50  # reasons kept in ``MissionServer.notices``

_MISSION_TYPES = frozenset({"MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT",
                            "MISSION_REQUEST", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK",
                            "MISSION_CLEAR_ALL"})


# -- the server ------------------------------------------------------------------------------
Peer = tuple[Any, int, int]  # (address, sysid, compid) of a ground station


@dataclass
class _Upload:
    """One upload transaction."""

    peer: Peer
    count: int
    items: list[MissionItem]
    deadline: float
    tries: int = 0  # re-requests of the expected item so far
    use_int: bool = True  # request with MISSION_REQUEST_INT (False: legacy MISSION_REQUEST)

    @property
    def expected(self) -> int:
        return len(self.items)


class MissionServer:
    """The flight plan of one MAVLink component, served over the mission protocol (see the
    module docstring).

    ``send(msg, addr)`` sends one message to a ground station; ``broadcast(msg)`` to every one
    (MISSION_CURRENT, MISSION_ITEM_REACHED; None: those are not sent). ``validate(items)`` is
    asked about every complete upload: None accepts, a reason refuses (MAV_MISSION_INVALID), a
    tuple ``(MAV_MISSION_*, reason)`` refuses with that code. ``on_commit(items)`` is called with
    every accepted mission (``[]`` when cleared). ``notify(text)`` reports why an operation
    failed (default: a STATUSTEXT warning to the ground station concerned, via ``send``).
    ``item_timeout`` [s] / ``retries``: re-request a missing item after that long, that many
    times, before the upload is cancelled. ``max_items``: larger MISSION_COUNTs are refused.

    ``notices``: the latest reasons given (newest last).
    """

    def __init__(self, sysid: int, compid: int, send: SendFn, validate: ValidateFn,
                 on_commit: Callable[[list[MissionItem]], Any],
                 notify: Callable[[str], Any] | None = None,
                 broadcast: BroadcastFn | None = None, item_timeout: float = 0.25,
                 retries: int = 5, max_items: int = MAX_ITEMS) -> None:
        self.sysid = sysid
        self.compid = compid
        self.send = send
        self.validate = validate
        self.on_commit = on_commit
        self.notify = notify
        self.broadcast = broadcast
        self.item_timeout = float(item_timeout)
        self.retries = max(0, int(retries))
        self.max_items = max(0, min(int(max_items), UINT16_MAX))
        self.notices: deque[str] = deque(maxlen=_NOTICES)
        self._items: tuple[MissionItem, ...] = ()
        self._current = 0
        self._state = M.MISSION_STATE_NO_MISSION
        self._upload: _Upload | None = None
        self._finished: tuple[Peer, int, int] | None = None  # (peer, count, result) of the last
        self._downloads: dict[Peer, tuple[tuple[MissionItem, ...], float]] = {}
        self._text_ids = itertools.cycle(range(1, 65536))

    # -- the mission ---------------------------------------------------------------------
    @property
    def items(self) -> list[MissionItem]:
        """A copy of the committed mission."""
        return list(self._items)

    @property
    def count(self) -> int:
        """Number of items of the committed mission."""
        return len(self._items)

    @property
    def current(self) -> int:
        """Sequence number of the current mission item."""
        return self._current

    @property
    def state(self) -> int:
        """The MISSION_STATE_* of the mission."""
        return self._state

    def uploading(self) -> bool:
        """True while an upload transaction is open."""
        return self._upload is not None

    def mission_current(self) -> mavlink.MAVLink_mission_current_message:
        """The MISSION_CURRENT message of the present state (``total`` is UINT16_MAX when there
        is no mission, as the spec says)."""
        total = len(self._items) if self._items else UINT16_MAX
        return M.MAVLink_mission_current_message(self._current, total, self._state)

    def set_current(self, seq: int, state: int | None = None) -> bool:
        """Make ``seq`` the current item (and ``state`` the MISSION_STATE_* if given), then
        broadcast MISSION_CURRENT. A seq outside the mission is refused with a notice (the spec's
        STATUSTEXT) and False."""
        if not 0 <= seq < len(self._items):
            self._notify(f"mission: cannot set current item {seq}, the mission has "
                         f"{len(self._items)} items", None)
            return False
        self._current = int(seq)
        if state is not None:
            self._state = int(state)
        self._broadcast(self.mission_current())
        return True

    def set_state(self, state: int) -> None:
        """Set the MISSION_STATE_* (e.g. ACTIVE when the mission starts, PAUSED) and broadcast
        MISSION_CURRENT."""
        self._state = int(state)
        self._broadcast(self.mission_current())

    def reached(self, seq: int) -> bool:
        """Broadcast MISSION_ITEM_REACHED(seq); when ``seq`` is the last item the mission is
        complete (MISSION_STATE_COMPLETE, broadcast in MISSION_CURRENT). False (nothing sent)
        for a seq outside the mission."""
        if not 0 <= seq < len(self._items):
            return False
        self._broadcast(M.MAVLink_mission_item_reached_message(int(seq)))
        if seq == len(self._items) - 1:
            self.set_state(M.MISSION_STATE_COMPLETE)
        return True

    def _commit(self, items: list[MissionItem], peer: Peer | None) -> int:
        """Replace the mission (one assignment) and tell ``on_commit``; the MAV_MISSION_RESULT.
        If on_commit raises, the old mission is restored and the result is an error."""
        old = (self._items, self._current, self._state)
        self._items = tuple(items)
        self._current = next((i.seq for i in items if i.current), 0)
        self._state = M.MISSION_STATE_NOT_STARTED if items else M.MISSION_STATE_NO_MISSION
        try:
            self.on_commit(list(items))
        except Exception as e:  # noqa: BLE001 - the firmware refused it after all
            self._items, self._current, self._state = old
            self._notify(f"mission not stored: {type(e).__name__}: {e}", peer)
            return M.MAV_MISSION_ERROR
        self._broadcast(self.mission_current())
        return M.MAV_MISSION_ACCEPTED

    # -- sending -------------------------------------------------------------------------
    def _broadcast(self, msg: Message) -> None:
        if self.broadcast is not None:
            self.broadcast(msg)

    def _notify(self, text: str, peer: Peer | None) -> None:
        self.notices.append(text)
        if self.notify is not None:
            self.notify(text)
            return
        msgs = statustext_messages(M.MAV_SEVERITY_WARNING, text, next(self._text_ids))
        for m in msgs:
            if peer is not None:
                self.send(m, peer[0])
            else:
                self._broadcast(m)

    def _ack(self, peer: Peer, result: int, mission_type: int = MISSION_TYPE) -> None:
        self.send(M.MAVLink_mission_ack_message(peer[1], peer[2], result, mission_type),
                  peer[0])

    def _request(self, up: _Upload) -> None:
        cls = (M.MAVLink_mission_request_int_message if up.use_int
               else M.MAVLink_mission_request_message)
        self.send(cls(up.peer[1], up.peer[2], up.expected, MISSION_TYPE), up.peer[0])

    # -- receiving -----------------------------------------------------------------------
    def _for_us(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", None)
        tc = getattr(msg, "target_component", None)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    @staticmethod
    def _peer(msg: Any, addr: Addr) -> Peer:
        try:
            return (addr, int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        except Exception:  # noqa: BLE001 - a message built in memory has no header
            return (addr, 0, 0)

    def handle(self, msg: Any, addr: Addr, now: float = 0.0) -> bool:
        """Handle one received message from ``addr`` at time ``now`` [s, the clock of
        ``tick``]; True if it was a mission-protocol message for this component. Never raises
        on what it is sent."""
        try:
            t = msg.get_type()
        except Exception:  # noqa: BLE001
            return False
        if t not in _MISSION_TYPES:
            return False
        try:
            if not self._for_us(msg):
                return False
            peer = self._peer(msg, addr)
            mission_type = int(getattr(msg, "mission_type", MISSION_TYPE) or 0)
            if mission_type != MISSION_TYPE:
                self._other_type(t, peer, mission_type)
                return True
            self._dispatch(t, msg, peer, now)
        except Exception as e:  # noqa: BLE001 - a malformed message must not stop the firmware
            self.notices.append(f"{t} from {addr} not handled: {type(e).__name__}: {e}")
            return False
        return True

    def _dispatch(self, t: str, msg: Any, peer: Peer, now: float) -> None:
        """One mission-protocol message of the flight-plan type, by its type."""
        if t == "MISSION_COUNT":
            self._handle_count(int(msg.count), peer, now)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._handle_item(msg, t == "MISSION_ITEM_INT", peer, now)
        elif t == "MISSION_REQUEST_LIST":
            self._handle_list(peer, now)
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._handle_request(int(msg.seq), peer, now)
        elif t == "MISSION_ACK":
            self._handle_ack(int(msg.type), peer)
        else:  # MISSION_CLEAR_ALL
            self._handle_clear(peer, MISSION_TYPE)

    def _other_type(self, t: str, peer: Peer, mission_type: int) -> None:
        if t == "MISSION_CLEAR_ALL" and mission_type == M.MAV_MISSION_TYPE_ALL:
            self._handle_clear(peer, mission_type)  # "all types": the only one we have
        elif t != "MISSION_ACK":  # an ACK needs no answer
            self._ack(peer, M.MAV_MISSION_UNSUPPORTED, mission_type)

    def _handle_count(self, count: int, peer: Peer, now: float) -> None:
        up = self._upload
        if up is not None and up.peer != peer:
            self._notify(f"mission upload denied: another ground station is uploading "
                         f"({up.expected} of {up.count} items received)", peer)
            self._ack(peer, M.MAV_MISSION_DENIED)
            return
        self._upload = None
        self._finished = None
        if count > self.max_items:
            self._notify(f"mission of {count} items refused: at most {self.max_items} items",
                         peer)
            self._finish(peer, count, M.MAV_MISSION_NO_SPACE)
            return
        if count == 0:
            self._finish(peer, 0, self._commit([], peer))
            return
        self._upload = _Upload(peer, count, [], now + self.item_timeout)
        self._request(self._upload)

    def _finish(self, peer: Peer, count: int, result: int) -> None:
        """End an upload with MISSION_ACK ``result`` (remembered to answer a repeat)."""
        self._upload = None
        self._finished = (peer, count, result)
        self._ack(peer, result)

    def _handle_item(self, msg: Any, is_int: bool, peer: Peer, now: float) -> None:
        up = self._upload
        seq = int(msg.seq)
        if up is None or up.peer != peer:
            done = self._finished
            if done is not None and done[0] == peer and seq == done[1] - 1:
                self._ack(peer, done[2])  # the last item again: our ACK was lost
            return
        if seq != up.expected:
            if seq != up.expected - 1:  # (a duplicate of the previous item needs nothing)
                self._request(up)
            return
        try:
            item = (MissionItem.from_msg(msg) if is_int else MissionItem.from_float_msg(msg))
        except (ValueError, TypeError, OverflowError) as e:
            code = (M.MAV_MISSION_INVALID_PARAM5_X if " x=" in str(e)
                    else M.MAV_MISSION_INVALID_PARAM6_Y if " y=" in str(e)
                    else M.MAV_MISSION_INVALID)
            self._notify(f"mission item {seq} refused: {e}", peer)
            self._finish(peer, up.count, code)
            return
        up.use_int = is_int
        up.items.append(item)
        up.tries = 0
        up.deadline = now + self.item_timeout
        if up.expected < up.count:
            self._request(up)
            return
        self._upload = None
        self._finish(peer, up.count, self._check_and_commit(up.items, peer))

    def _check_and_commit(self, items: list[MissionItem], peer: Peer) -> int:
        try:
            verdict = self.validate(list(items))
        except Exception as e:  # noqa: BLE001 - a validator bug refuses, it does not crash
            self._notify(f"mission refused: validation failed: {type(e).__name__}: {e}", peer)
            return M.MAV_MISSION_ERROR
        if verdict is None:
            return self._commit(items, peer)
        if isinstance(verdict, tuple):
            code, reason = int(verdict[0]), str(verdict[1])
            if code == M.MAV_MISSION_ACCEPTED:
                code = M.MAV_MISSION_INVALID
        else:
            code, reason = M.MAV_MISSION_INVALID, str(verdict)
        self._notify(f"mission refused: {reason}", peer)
        return code

    def _handle_list(self, peer: Peer, now: float) -> None:
        self._downloads.pop(peer, None)
        self._downloads[peer] = (self._items, now)
        while len(self._downloads) > _MAX_DOWNLOADS:
            del self._downloads[next(iter(self._downloads))]
        self.send(M.MAVLink_mission_count_message(peer[1], peer[2], len(self._items),
                                                  MISSION_TYPE), peer[0])

    def _handle_request(self, seq: int, peer: Peer, now: float) -> None:
        snapshot = self._downloads.get(peer, (self._items, now))[0]
        if not 0 <= seq < len(snapshot):
            self._downloads.pop(peer, None)
            self._ack(peer, M.MAV_MISSION_INVALID_SEQUENCE)
            return
        if peer in self._downloads:
            self._downloads[peer] = (snapshot, now)
        self.send(snapshot[seq].to_msg(peer[1], peer[2]), peer[0])

    def _handle_ack(self, result: int, peer: Peer) -> None:
        self._downloads.pop(peer, None)  # the end of a download (or its cancellation)
        up = self._upload
        if up is not None and up.peer == peer:  # the GCS cancels its own upload
            self._upload = None
            self._notify(f"mission upload cancelled by the ground station "
                         f"({result_name(result)}); mission unchanged", peer)

    def _handle_clear(self, peer: Peer, mission_type: int) -> None:
        up = self._upload
        if up is not None and up.peer != peer:
            self._notify("mission clear denied: another ground station is uploading", peer)
            self._ack(peer, M.MAV_MISSION_DENIED, mission_type)
            return
        self._upload = None
        self._ack(peer, self._commit([], peer), mission_type)

    # -- time ----------------------------------------------------------------------------
    def tick(self, now: float) -> None:
        """Re-request a missing upload item after ``item_timeout`` (``retries`` times, then
        cancel the upload: MISSION_ACK MAV_MISSION_OPERATION_CANCELLED and a notice) and drop
        download snapshots idle for DOWNLOAD_LINGER s. ``now`` in seconds (monotonic)."""
        up = self._upload
        if up is not None and now >= up.deadline:
            if up.tries >= self.retries:
                self._notify(f"mission upload timed out: no item {up.expected} of {up.count} "
                             f"after {up.tries + 1} requests; mission unchanged", up.peer)
                self._finish(up.peer, up.count, M.MAV_MISSION_OPERATION_CANCELLED)
                self._finished = None  # a late item must not be acknowledged
            else:
                up.tries += 1
                up.deadline = now + self.item_timeout
                self._request(up)
        for peer, (_, seen) in list(self._downloads.items()):
            if now - seen > DOWNLOAD_LINGER:
                del self._downloads[peer]
