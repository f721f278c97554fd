"""MAVLink mission, fence and rally items: the one conversion to and from the flight
stack's ENU items, obstacles and rally points, and the validation that picks the
MISSION_ACK error (docs/contract.md §4.5).

Items travel as `Item` (the fields of MISSION_ITEM_INT). ArduPilot conventions: item 0
of a mission is home (ignored on upload; a mission of only item 0 is empty), so the
core's item index i is MAVLink seq i + 1: `seq_of` and `index_of` are the only places
that convert (DO_JUMP's target seq too).

Validation follows AP_Mission::mavlink_int_to_mission_cmd: every MAVLink mission
command is stored (the sequencer skips at run time what it cannot fly); commands that
carry a location need a global frame and a valid latitude, longitude and altitude;
infinite parameters are refused (NaN means "default", as uqh always accepted); a few
commands have parameter ranges checked (hold times, radii, jump targets, speeds).
Nothing here raises on strange input: every conversion from the wire or from storage
either gives a valid Item or an error result.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

from .dialect import mav

from ..common.frames import GeoOrigin
from ..common.geometry import Circle, Polygon, is_simple_polygon
from ..common.mission import (CONDITION_DELAY, CONDITION_DISTANCE, CONDITION_YAW, DO_CHANGE_SPEED,
                              DO_FENCE_ENABLE, DO_JUMP, DO_LAND_START, DO_SET_HOME, DO_SET_ROI,
                              DO_SET_ROI_LOCATION, NAV_DELAY, NAV_LAND, NAV_LOITER_TIME, NAV_LOITER_TURNS,
                              NAV_LOITER_UNLIM, NAV_RETURN_TO_LAUNCH, NAV_SPLINE_WAYPOINT, NAV_TAKEOFF,
                              NAV_WAYPOINT, NAV_ARC_WAYPOINT, SUPPORTED_COMMANDS, MissionItem,  # noqa: F401
                              RallyPoint)
from ..common.curves import ARC_MAX_DEG

MISSION, FENCE = mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_FENCE
RALLY = mav.MAV_MISSION_TYPE_RALLY
FRAME_GLOBAL, FRAME_MISSION, FRAME_REL = 0, 2, 3
FRAME_GLOBAL_INT, FRAME_REL_INT = 5, 6
FRAME_TERRAIN, FRAME_TERRAIN_INT = 10, 11
GLOBAL_FRAMES = {FRAME_GLOBAL, FRAME_REL, FRAME_GLOBAL_INT, FRAME_REL_INT}
# frames uqh accepts for a command with a location (AP_Mission's, less terrain): MISSION
# and GLOBAL(_INT) are AMSL, GLOBAL_RELATIVE_ALT(_INT) above home. GLOBAL_TERRAIN_ALT(_INT)
# (above the terrain under the vehicle) needs a terrain model, which uqh has not: such an
# item is refused at upload (UNSUPPORTED_FRAME) rather than flown as if it were above home.
LOCATION_FRAMES = GLOBAL_FRAMES | {FRAME_MISSION}
TERRAIN_FRAMES = {FRAME_TERRAIN, FRAME_TERRAIN_INT}
ABSOLUTE_FRAMES = {FRAME_GLOBAL, FRAME_MISSION, FRAME_GLOBAL_INT}
RELATIVE_FRAMES = {FRAME_REL, FRAME_REL_INT}
N_FRAMES = 22                       # MAV_FRAME values 0..21

FENCE_RETURN = 5000
FENCE_INC_POLY, FENCE_EXC_POLY, FENCE_INC_CIRCLE, FENCE_EXC_CIRCLE = 5001, 5002, 5003, 5004
FENCE_COMMANDS = {FENCE_RETURN, FENCE_INC_POLY, FENCE_EXC_POLY, FENCE_INC_CIRCLE, FENCE_EXC_CIRCLE}
RALLY_POINT = 5100

# AP_Mission::stored_in_location, plus DO_SET_ROI_LOCATION: x, y, z are a location
LOCATION_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME, NAV_LAND,
                     NAV_TAKEOFF, 30, 31, NAV_SPLINE_WAYPOINT, 92, DO_SET_HOME, DO_LAND_START, 191,
                     DO_SET_ROI, DO_SET_ROI_LOCATION, 84, 85, 94, NAV_ARC_WAYPOINT}
# NAV commands whose altitude 0 means "keep" (ArduCopter's ModeAuto: loc_from_cmd's
# default_loc for waypoints and splines, the current altitude for loiters and circles):
# converted to the core's NaN, resolved by the sequencer when the item starts
KEEP_ALT_COMMANDS = {NAV_WAYPOINT, NAV_SPLINE_WAYPOINT, NAV_ARC_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME,
                     NAV_LOITER_TURNS}
# NAV commands whose altitude is a destination the vehicle flies to: never below the ground
FLOWN_ALT_COMMANDS = KEEP_ALT_COMMANDS | {NAV_TAKEOFF}
ALT_ZERO_M = 0.01       # AP_Mission stores whole centimetres: less than 1 cm is altitude 0
# commands whose x/y are not latitude/longitude (AP_Mission's MISSION_ITEM exceptions)
RAW_XY_COMMANDS = {203, 202, 42703, 1000}
# every MAV_CMD of the dialect may stand in a mission, except the fence and rally ones
MISSION_COMMANDS = {k for k, e in mav.enums["MAV_CMD"].items()
                    if not e.name.endswith("ENUM_END")} - FENCE_COMMANDS - {RALLY_POINT}

INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1
LAT_MAX, LON_MAX = 90 * 10 ** 7, 180 * 10 ** 7
ALT_MIN_M, ALT_MAX_M = -1000.0, 10000.0


@dataclass(frozen=True)
class Item:
    """A mission/fence/rally item, as MISSION_ITEM_INT carries it (x, y in degE7)."""
    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    current: int = 0
    autocontinue: int = 1
    mission_type: int = MISSION

    @property
    def lat(self) -> float:
        return self.x * 1e-7

    @property
    def lon(self) -> float:
        return self.y * 1e-7

    @property
    def has_location(self) -> bool:
        return (self.x, self.y) != (0, 0)

    def to_msg(self, target_system: int, target_component: int, legacy: bool = False):
        if legacy:
            raw = self.command in RAW_XY_COMMANDS
            return mav.MAVLink_mission_item_message(
                target_system, target_component, self.seq, self.frame, self.command,
                self.current, self.autocontinue, self.param1, self.param2, self.param3,
                self.param4, float(self.x) if raw else self.x * 1e-7,
                float(self.y) if raw else self.y * 1e-7, self.z, self.mission_type)
        return mav.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x,
            self.y, self.z, self.mission_type)

    @classmethod
    def from_msg(cls, m) -> "Item":
        """MISSION_ITEM_INT or legacy MISSION_ITEM (float degrees). Never raises: a
        latitude/longitude that is not a finite number in range becomes a value that
        validation refuses (INVALID_PARAM5_X / 6_Y)."""
        if m.get_type() == "MISSION_ITEM":
            scale = 1.0 if int(m.command) in RAW_XY_COMMANDS else 1e7
            x, y = _to_int32(m.x * scale if math.isfinite(m.x) else m.x), \
                _to_int32(m.y * scale if math.isfinite(m.y) else m.y)
        else:
            x, y = int(m.x), int(m.y)
        return cls(int(m.seq), int(m.frame), int(m.command), float(m.param1), float(m.param2),
                   float(m.param3), float(m.param4), x, y, float(m.z), int(m.current),
                   int(m.autocontinue), int(getattr(m, "mission_type", 0)))

    def to_json(self) -> dict:
        d = asdict(self)
        for k in ("param1", "param2", "param3", "param4", "z"):
            if isinstance(d[k], float) and not math.isfinite(d[k]):
                d[k] = "nan" if math.isnan(d[k]) else ("inf" if d[k] > 0 else "-inf")
        return d

    @classmethod
    def from_json(cls, d: dict) -> "Item":
        """-> an Item whose fields all fit MISSION_ITEM_INT; ValueError otherwise (a
        stored file that was edited or damaged)."""
        if not isinstance(d, dict):
            raise ValueError("an item must be a mapping")
        d = dict(d)
        floats = ("param1", "param2", "param3", "param4", "z")
        ints = {"seq": (0, 65535), "frame": (0, 255), "command": (0, 65535), "x": (INT32_MIN, INT32_MAX),
                "y": (INT32_MIN, INT32_MAX), "current": (0, 255), "autocontinue": (0, 255),
                "mission_type": (0, 255)}
        unknown = set(d) - set(floats) - set(ints)
        if unknown:
            raise ValueError(f"unknown item fields {sorted(unknown)}")
        for k in floats:
            v = d.get(k, 0.0)
            v = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}.get(v, v)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"item field {k}: {v!r} is not a number")
            d[k] = float(v)
        for k, (lo, hi) in ints.items():
            if k not in d and k not in ("current", "autocontinue", "mission_type", "x", "y"):
                raise ValueError(f"item field {k} missing")
            v = d.get(k, {"autocontinue": 1}.get(k, 0))
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"item field {k}: {v!r} outside [{lo}, {hi}]")
            d[k] = v
        return cls(**d)


def _to_int32(v: float) -> int:
    """A float (degE7) -> int32; NaN, infinities and overflow -> INT32_MAX (out of every
    coordinate range, so validation refuses it)."""
    if not math.isfinite(v) or not INT32_MIN <= v <= INT32_MAX:
        return INT32_MAX
    return int(round(v))


def _nan(v: float) -> float:
    return math.nan if v is None else v


# -- validation: (MAV_MISSION_RESULT, reason) ------------------------------------------
_PARAM_ERR = (mav.MAV_MISSION_INVALID_PARAM1, mav.MAV_MISSION_INVALID_PARAM2,
              mav.MAV_MISSION_INVALID_PARAM3, mav.MAV_MISSION_INVALID_PARAM4)


def _condition_yaw_error(it: Item) -> tuple[int, str] | None:
    """CONDITION_YAW's parameters: any finite angle (AP_Mission stores it unchecked and
    ArduCopter's set_fixed_yaw wraps it: 640 deg absolute is heading 280)."""
    p1, p2, p3, p4 = it.param1, it.param2, it.param3, it.param4
    if _bad(p1, math.isfinite):
        return mav.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: yaw angle {p1}"
    if _bad(p2, lambda v: v >= 0):
        return mav.MAV_MISSION_INVALID_PARAM2, f"item {it.seq}: yaw rate {p2}"
    if _bad(p3, lambda v: -1 <= v <= 1):
        return mav.MAV_MISSION_INVALID_PARAM3, f"item {it.seq}: yaw direction {p3}"
    if _bad(p4, math.isfinite):             # any other value: relative if it truncates to non-zero
        return mav.MAV_MISSION_INVALID_PARAM4, f"item {it.seq}: relative flag {p4}"
    return None


def _arc_angle_ok(v: float) -> bool:
    """NAV_ARC_WAYPOINT's param1: an arc of at most a full turn either way (docs/contract.md §4.5)."""
    return abs(v) <= ARC_MAX_DEG


def _bad(v: float, ok) -> bool:
    """A parameter given (not NaN) and not acceptable."""
    return not math.isnan(v) and not ok(v)


def _check_location(it: Item, what: str) -> tuple[int, str] | None:
    if it.frame in TERRAIN_FRAMES:
        return (mav.MAV_MISSION_UNSUPPORTED_FRAME,
                f"{what} {it.seq}: frame {it.frame} (terrain altitude) unsupported: no terrain model")
    if it.frame not in LOCATION_FRAMES:
        return mav.MAV_MISSION_UNSUPPORTED_FRAME, f"{what} {it.seq}: frame {it.frame} unsupported"
    if not -LAT_MAX <= it.x <= LAT_MAX:
        return mav.MAV_MISSION_INVALID_PARAM5_X, f"{what} {it.seq}: latitude {it.lat}"
    if not -LON_MAX <= it.y <= LON_MAX:
        return mav.MAV_MISSION_INVALID_PARAM6_Y, f"{what} {it.seq}: longitude {it.lon}"
    if not math.isnan(it.z) and not ALT_MIN_M <= it.z <= ALT_MAX_M:
        return mav.MAV_MISSION_INVALID_PARAM7, f"{what} {it.seq}: altitude {it.z}"
    return None


def is_keep_alt(it: Item) -> bool:
    """Altitude 0 in a NAV command that keeps the altitude (ArduCopter), in any frame."""
    return it.command in KEEP_ALT_COMMANDS and abs(it.z) < ALT_ZERO_M


def _below_ground(it: Item, home_amsl_m: float | None) -> str | None:
    """Why a destination's altitude is below home (None: it is not, or cannot be told).
    uqh's ground is flat at home's altitude: a target below it would be flown into the
    ground, so the upload is refused and the GCS shows which item (docs/contract.md §4.5)."""
    if it.command not in FLOWN_ALT_COMMANDS or math.isnan(it.z) or is_keep_alt(it):
        return None
    if it.frame in RELATIVE_FRAMES and it.z < 0:
        return f"altitude {it.z:.2f} m is below home"
    if it.frame in ABSOLUTE_FRAMES and home_amsl_m is not None and it.z < home_amsl_m and \
            not (it.command == NAV_TAKEOFF and abs(it.z) < ALT_ZERO_M):
        return f"altitude {it.z:.2f} m AMSL is {home_amsl_m - it.z:.2f} m below home ({home_amsl_m:.2f} m AMSL)"
    return None


def validate_mission_item(it: Item, n_items: int, home_amsl_m: float | None = None) -> tuple[int, str]:
    """One item of a mission of n_items (item 0 = home included). home_amsl_m: home's
    altitude (AMSL), when known, to refuse absolute altitudes below it."""
    c = it.command
    if c not in MISSION_COMMANDS:
        return mav.MAV_MISSION_UNSUPPORTED, f"item {it.seq}: command {c} is not a mission command"
    for k, p in enumerate((it.param1, it.param2, it.param3, it.param4)):
        if math.isinf(p):
            return _PARAM_ERR[k], f"item {it.seq}: param{k + 1} {p}"
    if not math.isfinite(it.z) and not math.isnan(it.z):
        return mav.MAV_MISSION_INVALID_PARAM7, f"item {it.seq}: altitude {it.z}"
    if c in LOCATION_COMMANDS:
        err = _check_location(it, "item")
        if err:
            return err
    elif not 0 <= it.frame < N_FRAMES:
        return mav.MAV_MISSION_UNSUPPORTED_FRAME, f"item {it.seq}: frame {it.frame} unsupported"
    p1, p2, p3, p4 = it.param1, it.param2, it.param3, it.param4
    if c in (NAV_WAYPOINT, NAV_SPLINE_WAYPOINT):
        if _bad(p1, lambda v: 0 <= v <= 65535):
            return mav.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: hold time {p1}"
        if c == NAV_WAYPOINT and _bad(p2, lambda v: v >= 0):
            return mav.MAV_MISSION_INVALID_PARAM2, f"item {it.seq}: acceptance radius {p2}"
    elif c == NAV_ARC_WAYPOINT and _bad(p1, _arc_angle_ok):
        return mav.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: arc angle {p1} (-360..360 deg)"
    elif c == NAV_LOITER_TIME and _bad(p1, lambda v: 0 <= v <= 65535):
        return mav.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: loiter time {p1}"
    elif c == NAV_LOITER_TURNS and _bad(p1, lambda v: 0 <= v <= 255):
        return mav.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: turns {p1}"
    elif c == NAV_DELAY and _bad(p1, lambda v: v >= -1):
        return mav.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: delay {p1}"
    elif c in (CONDITION_DELAY, CONDITION_DISTANCE) and _bad(p1, lambda v: v >= 0):
        return mav.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: {'delay' if c == CONDITION_DELAY else 'distance'} {p1}"
    elif c == CONDITION_YAW and _condition_yaw_error(it):
        return _condition_yaw_error(it)
    elif c == DO_JUMP:
        if math.isnan(p1) or not (1 <= p1 < n_items and float(p1).is_integer()):
            return mav.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: jump target {p1} (1..{n_items - 1})"
        if _bad(p2, lambda v: v >= -1 and float(v).is_integer()):
            return mav.MAV_MISSION_INVALID_PARAM2, f"item {it.seq}: repeat count {p2}"
    elif c == DO_CHANGE_SPEED and _bad(p2, lambda v: v in (-1, -2) or 0 < v <= 40):
        return mav.MAV_MISSION_INVALID_PARAM2, f"item {it.seq}: speed {p2}"
    elif c == DO_SET_HOME and _bad(p1, lambda v: v in (0, 1)):
        return mav.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: use-current flag {p1}"
    elif c == DO_FENCE_ENABLE and _bad(p1, lambda v: v in (0, 1, 2)):
        return mav.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: fence enable {p1}"
    if c == NAV_TAKEOFF and not math.isnan(it.z) and it.z < 0 and it.frame not in ABSOLUTE_FRAMES:
        return mav.MAV_MISSION_INVALID_PARAM7, f"item {it.seq}: take-off altitude {it.z}"
    why = _below_ground(it, home_amsl_m)
    if why:
        return mav.MAV_MISSION_INVALID_PARAM7, f"item {it.seq}: {why}"
    return mav.MAV_MISSION_ACCEPTED, ""


def validate_mission(items, home_amsl_m: float | None = None) -> tuple[int, str]:
    """home_amsl_m: home's altitude AMSL when the vehicle knows it (absolute altitudes
    below it are refused); None: only relative altitudes are checked against home."""
    for it in items[1:]:            # item 0 is home, ignored
        res, text = validate_mission_item(it, len(items), home_amsl_m)
        if res != mav.MAV_MISSION_ACCEPTED:
            return res, text
    return mav.MAV_MISSION_ACCEPTED, ""


def fence_groups(items):
    """Split fence items into shapes: [(command, [items])] (polygons by vertex count)."""
    out = []
    i = 0
    while i < len(items):
        it = items[i]
        if it.command in (FENCE_INC_POLY, FENCE_EXC_POLY):
            n = int(it.param1) if math.isfinite(it.param1) and 0 <= it.param1 <= 65535 else 0
            out.append((it.command, list(items[i:i + max(n, 1)]), n))
            i += max(n, 1)
        else:
            out.append((it.command, [it], 1))
            i += 1
    return out


def validate_fence(items) -> tuple[int, str]:
    for it in items:
        if it.command not in FENCE_COMMANDS:
            return mav.MAV_MISSION_UNSUPPORTED, f"fence item {it.seq}: command {it.command} unsupported"
        if it.frame not in GLOBAL_FRAMES:
            return mav.MAV_MISSION_UNSUPPORTED_FRAME, f"fence item {it.seq}: frame {it.frame} unsupported"
        if not -LAT_MAX <= it.x <= LAT_MAX:
            return mav.MAV_MISSION_INVALID_PARAM5_X, f"fence item {it.seq}: latitude {it.lat}"
        if not -LON_MAX <= it.y <= LON_MAX:
            return mav.MAV_MISSION_INVALID_PARAM6_Y, f"fence item {it.seq}: longitude {it.lon}"
        for k, p in enumerate((it.param1, it.param2, it.param3, it.param4)):
            if math.isinf(p):
                return _PARAM_ERR[k], f"fence item {it.seq}: param{k + 1} {p}"
    origin = None
    for cmd, group, n in fence_groups(items):
        first = group[0]
        if cmd in (FENCE_INC_POLY, FENCE_EXC_POLY):
            if n < 3:
                return mav.MAV_MISSION_INVALID_PARAM1, f"fence item {first.seq}: polygon of {n} vertices"
            if len(group) < n or any(g.command != cmd or g.param1 != first.param1 for g in group):
                return mav.MAV_MISSION_INVALID_PARAM1, f"fence item {first.seq}: polygon vertex count mismatch"
            origin = origin or GeoOrigin(first.lat, first.lon)
            verts = [origin.to_enu(g.lat, g.lon) for g in group]
            if not is_simple_polygon(verts):
                return mav.MAV_MISSION_INVALID, f"fence item {first.seq}: polygon self-intersects"
        elif cmd in (FENCE_INC_CIRCLE, FENCE_EXC_CIRCLE):
            if not (math.isfinite(first.param1) and 0 < first.param1 <= 1e6):
                return mav.MAV_MISSION_INVALID_PARAM1, f"fence item {first.seq}: circle radius {first.param1}"
    return mav.MAV_MISSION_ACCEPTED, ""


def validate_rally(items) -> tuple[int, str]:
    """Rally points (MAV_CMD_NAV_RALLY_POINT in MAV_MISSION_TYPE_RALLY)."""
    for it in items:
        if it.command != RALLY_POINT:
            return mav.MAV_MISSION_UNSUPPORTED, f"rally item {it.seq}: command {it.command} unsupported"
        if math.isnan(it.z):
            return mav.MAV_MISSION_INVALID_PARAM7, f"rally item {it.seq}: altitude {it.z}"
        err = _check_location(it, "rally item")
        if err:
            return err
    return mav.MAV_MISSION_ACCEPTED, ""


def seq_of(index: int) -> int:
    """The core's mission item index -> MAVLink seq (item 0 is home)."""
    return index + 1


def index_of(seq: int) -> int:
    """MAVLink seq -> the core's mission item index."""
    return seq - 1


# -- to the flight stack -------------------------------------------------------------
def _alt_above_home(it: Item, origin: GeoOrigin) -> float:
    alt = it.z
    if it.frame in ABSOLUTE_FRAMES and not math.isnan(alt):
        alt = alt - origin.alt_m
    return alt


def mission_item_to_enu(it: Item, origin: GeoOrigin) -> MissionItem:
    """One uploaded item -> the core's item (ENU m, alt above home; DO_JUMP's target seq
    -> the core index)."""
    p = [_nan(it.param1), _nan(it.param2), _nan(it.param3), _nan(it.param4)]
    if it.command == DO_JUMP:
        p[0] = float(index_of(int(p[0]))) if math.isfinite(p[0]) else math.nan
    if it.command not in LOCATION_COMMANDS:
        return MissionItem(it.command, param1=p[0], param2=p[1], param3=p[2], param4=p[3])
    x = y = math.nan
    if it.has_location:
        x, y = origin.to_enu(it.lat, it.lon)
    alt = _alt_above_home(it, origin)
    if it.command == NAV_RETURN_TO_LAUNCH or is_keep_alt(it):
        alt = math.nan          # "keep": resolved by the sequencer when the item starts
    return MissionItem(it.command, x, y, alt, *p)


def mission_to_enu(items, origin: GeoOrigin) -> list[MissionItem]:
    """Uploaded items (0 = home, skipped) -> ENU mission items (alt above home)."""
    return [mission_item_to_enu(it, origin) for it in items[1:]]


def fence_to_obstacles(items, origin: GeoOrigin):
    """Fence items -> (exclusion obstacles, inclusion shapes), ENU."""
    exc, inc = [], []
    for cmd, group, n in fence_groups(items):
        if cmd in (FENCE_INC_POLY, FENCE_EXC_POLY):
            shape = Polygon(tuple(origin.to_enu(g.lat, g.lon) for g in group))
        elif cmd in (FENCE_INC_CIRCLE, FENCE_EXC_CIRCLE):
            shape = Circle(origin.to_enu(group[0].lat, group[0].lon), group[0].param1)
        else:
            continue
        (exc if cmd in (FENCE_EXC_POLY, FENCE_EXC_CIRCLE) else inc).append(shape)
    return exc, inc


def rally_to_enu(items, origin: GeoOrigin) -> list[RallyPoint]:
    out = []
    for it in items:
        x, y = origin.to_enu(it.lat, it.lon)
        out.append(RallyPoint(x, y, _alt_above_home(it, origin)))
    return out


# -- from ENU (scenarios, ground station) --------------------------------------------
def _deg7(v: float) -> int:
    return int(round(v * 1e7))


def home_item(origin: GeoOrigin, lat=None, lon=None, alt=None) -> Item:
    """Item 0 of a mission: home, marked current (as QGC, MAVProxy and MAVSDK expect), in
    frame GLOBAL (0, AMSL) even in MISSION_ITEM_INT, as ArduPilot sends it."""
    return Item(0, FRAME_GLOBAL, NAV_WAYPOINT, 0, 0, 0, 0,
                _deg7(origin.lat_deg if lat is None else lat),
                _deg7(origin.lon_deg if lon is None else lon),
                origin.alt_m if alt is None else alt, current=1)


def scenario_mission_items(scn, origin: GeoOrigin) -> list[Item]:
    """The mission a scenario flies (docs/contract.md §6): home, take-off, the path
    waypoints, land at the last one. Each waypoint at its own altitude (else the
    scenario's), and a DO_CHANGE_SPEED before each waypoint whose leg speed differs
    from the previous leg's. scn: anything with `path` [(x, y)] (ENU m), `altitude` (m)
    and `speed` (m/s), and optionally `path_alt` / `path_speed` (per waypoint, None =
    the scenario's). `uqh-sitl run` and `uqh-gcs` both build missions here."""
    items = [home_item(origin)]
    alts = list(getattr(scn, "path_alt", None) or [])
    speeds = list(getattr(scn, "path_speed", None) or [])

    def add(cmd, x=None, y=None, z=0.0, p1=0.0, p2=0.0, frame=FRAME_REL_INT):
        lat, lon = (0.0, 0.0) if x is None else origin.to_latlon(x, y)
        items.append(Item(len(items), frame, cmd, p1, p2, 0.0, 0.0,
                          0 if x is None else _deg7(lat), 0 if x is None else _deg7(lon), z))
    add(NAV_TAKEOFF, z=scn.altitude)
    add(DO_CHANGE_SPEED, p1=1.0, p2=scn.speed, frame=FRAME_MISSION)
    current = scn.speed
    for k, (x, y) in enumerate(scn.path):
        v = speeds[k] if k < len(speeds) and speeds[k] is not None else scn.speed
        if v != current:
            add(DO_CHANGE_SPEED, p1=1.0, p2=v, frame=FRAME_MISSION)
            current = v
        z = alts[k] if k < len(alts) and alts[k] is not None else scn.altitude
        add(NAV_WAYPOINT, x, y, z)
    add(NAV_LAND, *scn.path[-1], 0.0)
    return items


def obstacles_fence_items(obstacles, origin: GeoOrigin) -> list[Item]:
    items = []
    for o in obstacles:
        if isinstance(o, Circle):
            lat, lon = origin.to_latlon(*o.center)
            items.append(Item(len(items), FRAME_GLOBAL_INT, FENCE_EXC_CIRCLE, o.radius, 0, 0, 0,
                              _deg7(lat), _deg7(lon), 0.0, mission_type=FENCE))
        else:
            n = len(o.vertices)
            for vx, vy in o.vertices:
                lat, lon = origin.to_latlon(vx, vy)
                items.append(Item(len(items), FRAME_GLOBAL_INT, FENCE_EXC_POLY, float(n), 0, 0, 0,
                                  _deg7(lat), _deg7(lon), 0.0, mission_type=FENCE))
    return items


def inclusion_fence_items(shapes, origin: GeoOrigin, start_seq: int = 0) -> list[Item]:
    """Inclusion polygons / circles (ENU) -> fence items 5001 / 5003."""
    items = []
    for o in shapes:
        if isinstance(o, Circle):
            lat, lon = origin.to_latlon(*o.center)
            items.append(Item(start_seq + len(items), FRAME_GLOBAL_INT, FENCE_INC_CIRCLE, o.radius, 0, 0, 0,
                              _deg7(lat), _deg7(lon), 0.0, mission_type=FENCE))
        else:
            n = len(o.vertices)
            for vx, vy in o.vertices:
                lat, lon = origin.to_latlon(vx, vy)
                items.append(Item(start_seq + len(items), FRAME_GLOBAL_INT, FENCE_INC_POLY, float(n), 0, 0, 0,
                                  _deg7(lat), _deg7(lon), 0.0, mission_type=FENCE))
    return items


def rally_items(points, origin: GeoOrigin) -> list[Item]:
    """Rally points (x, y, alt above home) ENU -> MAV_CMD_NAV_RALLY_POINT items."""
    items = []
    for x, y, alt in points:
        lat, lon = origin.to_latlon(x, y)
        items.append(Item(len(items), FRAME_REL_INT, RALLY_POINT, 0, 0, 0, 0, _deg7(lat), _deg7(lon),
                          float(alt), mission_type=RALLY))
    return items


def renumber(items, mission_type: int) -> list[Item]:
    return [replace(it, seq=i, mission_type=mission_type) for i, it in enumerate(items)]

