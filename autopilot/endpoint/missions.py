"""The mission, fence and rally store behind the mission protocol (docs/contract.md §4.5):
the uploaded items validated, persisted, converted to the core's mission, fence shapes
and rally points, and served back (item 0 of a mission is home, where the vehicle
armed). Stored files are validated on load: a file that does not hold valid items is
moved aside (NAME.bad-N, storage.load_checked) with a STATUSTEXT, and the vehicle boots
with the rest."""
from __future__ import annotations

from ..common.events import Severity, StatusText
from ..common.frames import GeoOrigin
from ..mavlink.dialect import mav
from ..mavlink.items import (FENCE, MISSION, RALLY, Item, fence_to_obstacles, home_item, index_of,
                             mission_to_enu, rally_to_enu, validate_fence, validate_mission, validate_mission_item,
                             validate_rally)
from ..mavlink.missionproto import ACCEPTED, MissionServer

FILES = {MISSION: "mission.json", FENCE: "fence.json", RALLY: "rally.json"}
NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}
MAX_RALLY = 100          # more is NO_SPACE (ArduPilot: RALLY_TOTAL up to a few dozen)


def _validate(mission_type: int, items, home_amsl_m=None):
    if mission_type == MISSION:
        return validate_mission(items, home_amsl_m)
    if mission_type == FENCE:
        return validate_fence(items)
    return validate_rally(items)


class MissionStore:
    """The `store` of MissionServer: items(mission_type) and commit(mission_type, items)."""

    # the types this store keeps: an upload of another type is refused at its MISSION_COUNT
    # (as ArduPilot), not after every item has been sent
    mission_types = tuple(FILES)

    def __init__(self, vs):
        self.vs = vs
        self.items = {MISSION: [], FENCE: [], RALLY: []}
        self.server = MissionServer(self)

    def load(self, storage) -> None:
        """The stored lists, each checked as an upload would be (a file that is not
        valid is moved aside by storage.load_checked, docs/contract.md §4.7)."""
        for mt, name in FILES.items():
            def check(data, mt=mt):
                if not isinstance(data, list):
                    return "not a list of items"
                items = [Item.from_json(d) for d in data]
                res, text = _validate(mt, items) if mt != MISSION or len(items) > 1 else (ACCEPTED, "")
                return None if res == ACCEPTED else text
            data, problem = storage.load_checked(name, [], check)
            if problem:
                self.vs.emit(StatusText(f"{name}: {problem}; moved aside, not loaded", Severity.ERROR))
            self.items[mt] = [Item.from_json(d) for d in data] if not problem else []

    def commit(self, mission_type: int, items):
        items = list(items)
        if mission_type not in FILES:
            return mav.MAV_MISSION_UNSUPPORTED, f"mission type {mission_type}"
        if mission_type == MISSION and len(items) <= 1:
            items = []     # only item 0 (home) means empty (ArduPilot, MAVSDK clear)
        if mission_type == RALLY and len(items) > MAX_RALLY:
            return mav.MAV_MISSION_NO_SPACE, f"{len(items)} rally points (at most {MAX_RALLY})"
        res, text = _validate(mission_type, items, self._home_amsl_m())
        if res != ACCEPTED:
            return res, text
        items = [Item(**{**it.__dict__, "seq": i, "mission_type": mission_type}) for i, it in enumerate(items)]
        self.items[mission_type] = items
        self.vs.storage.save(FILES[mission_type], [it.to_json() for it in items])
        self.apply(mission_type)
        what = NAMES[mission_type]
        n = max(len(items) - 1, 0) if mission_type == MISSION else len(items)
        self.vs.emit(StatusText(f"{what} received: {n} items" if items else f"{what} cleared"))
        return ACCEPTED, ""

    def check_item(self, mission_type: int, item, count: int):
        """One mission item as it arrives (MissionServer): refused at once with its
        reason, as ArduPilot checks each MISSION_ITEM_INT. Item 0 (home) and the fence
        and rally items, whose checks need their neighbours, wait for the commit."""
        if mission_type != MISSION or item.seq == 0:
            return ACCEPTED, ""
        return validate_mission_item(item, count, self._home_amsl_m())

    def _home_amsl_m(self):
        """Home's altitude AMSL (None before the origin is known): absolute mission
        altitudes below it are refused at upload."""
        o = self.vs.origin
        return None if o is None else o.alt_m + self.vs.flight.status().nav.home[2]

    def items_of(self, mission_type: int):
        if mission_type == MISSION:
            return [self._home_item()] + self.items[MISSION][1:] if self.items[MISSION] else [self._home_item()]
        return self.items.get(mission_type, [])

    def _home_item(self) -> Item:
        o = self.vs.origin or GeoOrigin(0, 0, 0)
        hx, hy, hz = self.vs.flight.status().nav.home
        lat, lon = o.to_latlon(hx, hy)
        return home_item(o, lat, lon, o.alt_m + hz)

    def apply(self, mission_type: int) -> None:
        """The stored items -> the flight stack (needs the origin). The rally points go
        with the mission (the endpoint applies mission and fence when the origin comes)."""
        vs = self.vs
        if vs.origin is None:
            return
        if mission_type == MISSION:
            vs.flight.set_mission(mission_to_enu(self.items[MISSION], vs.origin) if self.items[MISSION] else [])
            self.apply(RALLY)
        elif mission_type == FENCE:
            exclusion, inclusion = fence_to_obstacles(self.items[FENCE], vs.origin)
            vs.flight.set_fence(exclusion, inclusion)
        elif mission_type == RALLY:
            vs.flight.set_rally(rally_to_enu(self.items[RALLY], vs.origin))

    def set_current(self, m):
        """MISSION_SET_CURRENT -> [MISSION_CURRENT]; a seq that is no item gets a
        STATUSTEXT and the current one back."""
        nav = self.vs.flight.commands
        seq = int(m.seq)
        if not nav.set_current(index_of(max(seq, 1))):
            n = self.vs.flight.status().nav.mission_count
            nav.refuse(f"Mission: no item {seq} (1..{n})" if n else "Mission: no mission")
        return [self.vs.streams.mission_current()]
