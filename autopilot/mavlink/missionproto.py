"""The MAVLink mission protocol (missions, fences, rally points) as sans-IO state
machines: messages and wall time in, messages out; no sockets. Both sides live here:
the vehicle's `MissionServer` and the ground station's `Uploader`, `Downloader` and
`Clearer` (docs/contract.md §4.5 describes the behaviour on the wire).

Timeouts and retries are the mission protocol's (mavlink.io, services/mission):
1.5 s by default, 250 ms for mission items, 5 retries. They are applied so that a
transfer survives a lossy link (tests/test_missionproto.py drives both ends through a
seeded channel that drops, duplicates and reorders):

- whoever waits for a mission item, or for the answer to an item, re-sends its
  request after 250 ms: the vehicle its MISSION_REQUEST_INT during an upload (every
  other re-send the legacy MISSION_REQUEST that ArduPilot sends, for clients that
  answer only that one; `_Receive.request`), the
  ground station its MISSION_REQUEST_LIST / MISSION_REQUEST_INT during a download and
  its last item while it waits for the final MISSION_ACK. These messages change
  nothing on the other side, so a duplicate costs one answer;
- the messages that change state (MISSION_COUNT, MISSION_CLEAR_ALL) and the ground
  station's re-send of an item the vehicle has not asked for again wait the default
  1.5 s;
- a transfer is abandoned after the time of a first try and 5 retries at the default
  timeout (9 s) without progress (a new item, a request for a new item), not after 5
  lost messages: at 30 % loss each way one request/answer exchange fails half of the
  time, and 5 retries per item would end a 100-item upload early in most attempts
  (0.51^6 = 1.8 % per item).

Out-of-sequence and duplicate items are dropped and the expected one is asked for
again, at most once per item timeout (re-asking for every duplicate would double the
traffic for the rest of the transfer). A MISSION_COUNT that is a network duplicate of
the one that opened the transfer (same MAVLink packet sequence number) is ignored.
"""
from __future__ import annotations

from .dialect import mav

from .items import Item

TIMEOUT_S = 1.5          # the protocol's default timeout
ITEM_TIMEOUT_S = 0.25    # the protocol's timeout for mission items
RETRIES = 5
GIVE_UP_S = TIMEOUT_S * (RETRIES + 1)   # no progress for this long (the first try and 5 retries): abandoned
DUPLICATE_S = 1.0        # a repeated MISSION_COUNT within this time can be the network's copy
MAX_ITEMS = 2000         # per mission type; larger uploads get MAV_MISSION_NO_SPACE

ACCEPTED = mav.MAV_MISSION_ACCEPTED
MISSION, FENCE, RALLY = (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_FENCE,
                         mav.MAV_MISSION_TYPE_RALLY)
TYPE_NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally points"}


def ack(tsys, tcomp, result, mission_type):
    return mav.MAVLink_mission_ack_message(tsys, tcomp, result, mission_type)


def packet_seq(m):
    """The MAVLink packet sequence number a received message came with (None for a
    message built in memory). A datagram duplicated by the network repeats it."""
    try:
        return m.get_seq()
    except AttributeError:
        return None


class _Receive:
    """One upload in progress towards the vehicle."""

    def __init__(self, peer, sysid, compid, count, mission_type, now, opened_by):
        self.peer, self.sysid, self.compid = peer, sysid, compid
        self.opened_at = now
        self.count = count
        self.mission_type = mission_type
        self.items: list[Item] = []
        self.progress = now       # last item accepted (or the start)
        self.asked = now          # last request sent
        self.opened_by = opened_by
        self.requests = 0
        self.asks = 0             # requests for the item now expected (0: none yet)

    def request(self, now):
        """The request for the next item: MISSION_REQUEST_INT, as the spec asks; its
        re-sends alternate with the legacy MISSION_REQUEST that ArduPilot always sends,
        since clients written for ArduPilot (dronekit) answer that one only (they get
        each item 250 ms later). No switch for good: a client that reads only
        MISSION_REQUEST_INT still gets one every 500 ms."""
        self.asked = now
        self.requests += 1
        self.asks += 1
        if self.asks % 2 == 0:
            return mav.MAVLink_mission_request_message(self.sysid, self.compid, len(self.items),
                                                       self.mission_type)
        return mav.MAVLink_mission_request_int_message(self.sysid, self.compid, len(self.items),
                                                       self.mission_type)

    def accepted(self, now):
        """The expected item arrived: the next one has not been asked for yet."""
        self.progress = now
        self.asks = 0


class MissionServer:
    """Vehicle side, for several mission types. `store` is an object with
    `items_of(mission_type) -> list[Item]` and `commit(mission_type, items) -> (result, text)`;
    commit validates and replaces atomically (the old items stay on any error). A
    store may list the types it keeps in `mission_types`; an upload of another type is
    then refused with UNSUPPORTED at its MISSION_COUNT instead of at the end. A store
    may check each item as it arrives, `check_item(mission_type, item, count) ->
    (result, text)`: a refused item ends the upload with its MISSION_ACK at once, as
    ArduPilot's MissionItemProtocol does, so the ground station knows which item it was
    (a refusal at the end named the last item).

    `handle(msg, peer, now)` and `tick(now)` return [(peer, message)]; `events` collects
    what a STATUSTEXT should tell."""

    def __init__(self, store):
        self.store = store
        self.rx: dict[int, _Receive] = {}
        # the last finished upload per mission type: (peer, count, result, opened_by,
        # finished_at); a repeat of its last item means our MISSION_ACK was lost, and
        # gets it again
        self.done: dict[int, tuple] = {}
        self.events: list[str] = []

    def _known(self, mt) -> bool:
        types = getattr(self.store, "mission_types", None)
        return types is None or mt in types

    def handle(self, m, peer, now: float):
        t = m.get_type()
        mt = int(getattr(m, "mission_type", 0))
        src = (m.get_srcSystem(), m.get_srcComponent())
        if t == "MISSION_COUNT":
            return self._count(m, mt, src, peer, now)
        if t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._item(m, t, mt, src, peer, now)
        if t == "MISSION_REQUEST_LIST":
            if not self._known(mt):       # ArduPilot: no protocol for that type
                return [(peer, ack(*src, mav.MAV_MISSION_UNSUPPORTED, mt))]
            return [(peer, mav.MAVLink_mission_count_message(*src, len(self.store.items_of(mt)), mt))]
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            items = self.store.items_of(mt)
            if 0 <= m.seq < len(items):
                return [(peer, items[m.seq].to_msg(*src, legacy=(t == "MISSION_REQUEST")))]
            return [(peer, ack(*src, mav.MAV_MISSION_INVALID_SEQUENCE, mt))]
        if t == "MISSION_CLEAR_ALL":
            return self._clear(mt, src, peer, now)
        return []

    def _busy(self, mt, peer, now) -> bool:
        """Another peer's upload of this type is in progress."""
        cur = self.rx.get(mt)
        return cur is not None and cur.peer != peer and now - cur.progress < GIVE_UP_S

    def _count(self, m, mt, src, peer, now):
        count = int(m.count)
        opened_by = packet_seq(m)
        # the network's copy of the COUNT that opened the transfer: the same packet, soon
        # after (a new client on the same address may reuse a sequence number later)
        cur = self.rx.get(mt)
        if cur is not None and cur.peer == peer and cur.count == count and opened_by is not None \
                and cur.opened_by == opened_by and now - cur.opened_at < DUPLICATE_S:
            return []
        last = self.done.get(mt)
        if last is not None and last[0] == peer and last[1] == count and opened_by is not None \
                and last[3] == opened_by and now - last[4] < DUPLICATE_S:
            return []
        if self._busy(mt, peer, now):
            return [(peer, ack(*src, mav.MAV_MISSION_DENIED, mt))]
        if not self._known(mt):
            return [(peer, ack(*src, mav.MAV_MISSION_UNSUPPORTED, mt))]
        if count > MAX_ITEMS:
            return [(peer, ack(*src, mav.MAV_MISSION_NO_SPACE, mt))]
        self.rx.pop(mt, None)
        if count == 0:
            res, text = self.store.commit(mt, [])
            if res != ACCEPTED:
                self.events.append(f"upload rejected: {text}")
            self.done[mt] = (peer, 0, res, opened_by, now)
            return [(peer, ack(*src, res, mt))]
        r = _Receive(peer, *src, count, mt, now, opened_by)
        self.rx[mt] = r
        self.done.pop(mt, None)
        return [(peer, r.request(now))]

    def _item(self, m, t, mt, src, peer, now):
        r = self.rx.get(mt)
        if r is None or r.peer != peer:
            last = self.done.get(mt)
            if last is not None and last[0] == peer and m.seq == last[1] - 1:
                return [(peer, ack(*src, last[2], mt))]   # our final ACK was lost
            return []
        if m.seq != len(r.items):
            # a duplicate or an item out of order: ask for the expected one again, but
            # not more often than the item timeout
            return [(peer, r.request(now))] if now - r.asked >= ITEM_TIMEOUT_S else []
        it = Item.from_msg(m)                  # never raises; the store validates
        check = getattr(self.store, "check_item", None)
        if check is not None:
            res, text = check(mt, it, r.count)
            if res != ACCEPTED:
                del self.rx[mt]
                self.events.append(f"upload rejected: {text}")
                # a repeat of this item (our ACK lost) gets the refusal again
                self.done[mt] = (peer, m.seq + 1, res, r.opened_by, now)
                return [(peer, ack(r.sysid, r.compid, res, mt))]
        r.items.append(it)
        r.accepted(now)
        if len(r.items) < r.count:
            return [(peer, r.request(now))]
        del self.rx[mt]
        res, text = self.store.commit(mt, r.items)
        if res != ACCEPTED:
            self.events.append(f"upload rejected: {text}")
        self.done[mt] = (peer, r.count, res, r.opened_by, r.opened_at)
        return [(peer, ack(r.sysid, r.compid, res, mt))]

    def _clear(self, mt, src, peer, now):
        all_types = mt == mav.MAV_MISSION_TYPE_ALL
        types = [MISSION, FENCE, RALLY] if all_types else [mt]
        if any(self._busy(tt, peer, now) for tt in types):
            return [(peer, ack(*src, mav.MAV_MISSION_DENIED, mt))]
        res = ACCEPTED
        for tt in types:
            if not self._known(tt):
                if not all_types:
                    res = mav.MAV_MISSION_UNSUPPORTED
                continue
            self.rx.pop(tt, None)
            r, _ = self.store.commit(tt, [])
            if r == mav.MAV_MISSION_UNSUPPORTED and all_types and tt == RALLY:
                continue                               # "all" of a store without rally points
            res = r if r != ACCEPTED else res
        return [(peer, ack(*src, res, mt))]

    def tick(self, now: float):
        out = []
        for mt, r in list(self.rx.items()):
            if now - r.progress >= GIVE_UP_S:
                del self.rx[mt]
                self.events.append(f"{TYPE_NAMES.get(mt, 'upload')} upload timed out at item "
                                   f"{len(r.items)} of {r.count}: the previous items stay in force")
                out.append((r.peer, ack(r.sysid, r.compid, mav.MAV_MISSION_OPERATION_CANCELLED, mt)))
            elif now - r.asked >= ITEM_TIMEOUT_S:
                out.append((r.peer, r.request(now)))
        return out


# -- ground-station side ------------------------------------------------------------------
class _Client:
    """Common retry logic: `start(now)`, `handle(msg, now)`, `tick(now)` -> [messages];
    `done` and `result` (MAV_MISSION_RESULT, or None when the vehicle stopped answering)
    and `error` (one line) when finished."""

    def __init__(self, target_system=1, target_component=1, mission_type=MISSION):
        self.ts, self.tc, self.mt = target_system, target_component, mission_type
        self.done = False
        self.result = None
        self.error = ""
        self.sent = 0                 # messages sent, re-sends included
        self.resent = 0
        self._progress = 0.0
        self._sent_at = 0.0
        self._timeout = TIMEOUT_S
        self._resend = []

    def _send(self, msgs, now, timeout, progress=True):
        self._sent_at = now
        if progress:
            self._progress = now
        self._timeout = timeout
        self._resend = list(msgs)
        self.sent += len(msgs)
        return list(msgs)

    def _finish(self, result, error=""):
        self.done, self.result, self.error = True, result, error
        self._resend = []

    def where(self) -> str:
        return ""

    def tick(self, now):
        if self.done:
            return []
        if now - self._progress >= GIVE_UP_S:
            what = TYPE_NAMES.get(self.mt, f"type {self.mt}")
            self._finish(None, f"{what} transfer abandoned: no answer from the vehicle for {GIVE_UP_S:g} s"
                               f"{self.where()} ({self.resent} re-sends; the link may be losing most messages)")
            return []
        if now - self._sent_at >= self._timeout and self._resend:
            self._sent_at = now
            self.resent += 1
            self.sent += len(self._resend)
            return list(self._resend)
        return []

    def _ours(self, m):
        return int(getattr(m, "mission_type", 0)) == self.mt


class Uploader(_Client):
    """MISSION_COUNT, then every requested item, until the vehicle's MISSION_ACK."""

    def __init__(self, items, **kw):
        super().__init__(**kw)
        self.items = list(items)
        self._asked = -1              # the seq of the last request received
        self._highest = -1            # the highest seq requested so far

    def where(self):
        n = len(self.items)
        # the item's seq, as the vehicle's reason and ground stations number it (0 = home
        # in a mission)
        return f" at item {self._highest} (items 0..{n - 1})" if self._highest >= 0 else " (MISSION_COUNT unanswered)"

    def start(self, now):
        return self._send([mav.MAVLink_mission_count_message(self.ts, self.tc, len(self.items), self.mt)],
                          now, TIMEOUT_S)

    def handle(self, m, now):
        if self.done or not self._ours(m):
            return []
        t = m.get_type()
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and 0 <= m.seq < len(self.items):
            seq = int(m.seq)
            progress = seq != self._asked       # a vehicle stuck on one item is no progress
            self._asked = seq
            self._highest = max(self._highest, seq)
            # MISSION_ITEM_INT (1e-7 degrees) whichever request came, as MAVSDK and MAVProxy
            # answer ArduPilot's legacy MISSION_REQUEST: a legacy MISSION_ITEM's float32
            # degrees would move a point by up to ~1 m
            answer = self.items[seq].to_msg(self.ts, self.tc)
            # what a re-send repeats is the furthest item asked for, not a late copy of an
            # older request; the last one is re-sent at the item timeout: only that can
            # bring back a lost final ACK
            last = self._highest == len(self.items) - 1
            self._send([self.items[self._highest].to_msg(self.ts, self.tc)], now,
                       ITEM_TIMEOUT_S if last else TIMEOUT_S, progress=progress)
            return [answer]
        if t == "MISSION_ACK":
            if m.type == ACCEPTED:
                # a stale ACK (of an earlier transfer) cannot end this one early
                if self._highest == len(self.items) - 1 or not self.items:
                    self._finish(ACCEPTED)
            elif m.type != mav.MAV_MISSION_INVALID_SEQUENCE:   # ArduPilot's "not that item": retry
                self._finish(m.type, f"vehicle refused the {TYPE_NAMES.get(self.mt, 'upload')}: "
                                     f"{result_name(m.type)}{self.where() if self._highest >= 0 else ''}")
        return []


class Downloader(_Client):
    """MISSION_REQUEST_LIST, MISSION_COUNT, then each item in order; the final ACK."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.count = None
        self.items: list[Item] = []

    def where(self):
        return f" at item {len(self.items)} of {self.count}" if self.count is not None \
            else " (MISSION_REQUEST_LIST unanswered)"

    def start(self, now):
        return self._send([mav.MAVLink_mission_request_list_message(self.ts, self.tc, self.mt)], now,
                          ITEM_TIMEOUT_S)

    def _req(self):
        return mav.MAVLink_mission_request_int_message(self.ts, self.tc, len(self.items), self.mt)

    def _end(self):
        self._finish(ACCEPTED)
        return [mav.MAVLink_mission_ack_message(self.ts, self.tc, ACCEPTED, self.mt)]

    def handle(self, m, now):
        if self.done or not self._ours(m):
            return []
        t = m.get_type()
        if t == "MISSION_COUNT":
            if self.count is not None:
                return []                         # a repeat: we asked twice, or the network did
            self.count = int(m.count)
            if self.count == 0:
                return self._end()
            return self._send([self._req()], now, ITEM_TIMEOUT_S)
        if t in ("MISSION_ITEM_INT", "MISSION_ITEM") and self.count is not None and m.seq == len(self.items):
            try:
                self.items.append(Item.from_msg(m))
            except (ValueError, OverflowError):
                self._finish(mav.MAV_MISSION_ERROR, f"the vehicle sent an invalid item {m.seq}")
                return [mav.MAVLink_mission_ack_message(self.ts, self.tc, mav.MAV_MISSION_ERROR, self.mt)]
            if len(self.items) == self.count:
                return self._end()
            return self._send([self._req()], now, ITEM_TIMEOUT_S)
        if t == "MISSION_ACK" and m.type not in (ACCEPTED, mav.MAV_MISSION_INVALID_SEQUENCE):
            self._finish(m.type, f"vehicle refused the {TYPE_NAMES.get(self.mt, '')} download: "
                                 f"{result_name(m.type)}")
        return []


class Clearer(_Client):
    """MISSION_CLEAR_ALL until the vehicle's MISSION_ACK."""

    def start(self, now):
        return self._send([mav.MAVLink_mission_clear_all_message(self.ts, self.tc, self.mt)], now, TIMEOUT_S)

    def handle(self, m, now):
        if not self.done and m.get_type() == "MISSION_ACK" and self._ours(m):
            self._finish(m.type, "" if m.type == ACCEPTED else
                         f"vehicle refused to clear the {TYPE_NAMES.get(self.mt, 'items')}: {result_name(m.type)}")
        return []


def result_name(code: int) -> str:
    e = mav.enums["MAV_MISSION_RESULT"].get(code)
    return e.name if e else str(code)


_result_name = result_name   # the name it had
