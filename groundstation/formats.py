"""Mission files <-> MAVLink items, in one place: scenario YAML (docs/contract.md §6),
QGroundControl .plan JSON, QGC WPL 110 (MAVProxy's `wp`, `fence` and `rally` files).

`read_plan(path)` -> Plan(mission items with item 0 = home, fence items, rally items,
home); `write_plan(plan, path)` picks the format from the extension and writes every
part of the plan, or raises FormatError naming what the format cannot hold: nothing
is dropped silently (docs/contract.md §6.3).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import yaml

from autopilot.common.frames import GeoOrigin
from autopilot.common.geometry import Circle, Polygon
from autopilot.common.mission import DO_CHANGE_SPEED, NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT
from autopilot.mavlink.items import (FENCE, FENCE_COMMANDS, FENCE_EXC_CIRCLE, FENCE_EXC_POLY, FENCE_INC_CIRCLE,
                                     FENCE_INC_POLY, FENCE_RETURN, FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_MISSION,
                                     FRAME_REL, FRAME_REL_INT, MISSION, Item, fence_groups, home_item,
                                     obstacles_fence_items, renumber, scenario_mission_items)
from autopilot.mavlink.dialect import mav
from uqh_sitl.api import DEFAULT_HOME, ScenarioError, load_scenario, parse_scenario

RALLY = mav.MAV_MISSION_TYPE_RALLY
NAV_RALLY_POINT = mav.MAV_CMD_NAV_RALLY_POINT      # 5100
COMMAND_NAMES = {v: k[8:] for k, v in vars(mav).items() if k.startswith("MAV_CMD_") and isinstance(v, int)}


class FormatError(ValueError):
    pass


@dataclass
class Plan:
    mission: list = field(default_factory=list)   # item 0 = home
    fence: list = field(default_factory=list)
    home: tuple = DEFAULT_HOME                     # lat, lon, alt (AMSL)
    scenario: object = None                        # the Scenario when read from YAML
    rally: list = field(default_factory=list)      # NAV_RALLY_POINT items (MAV_MISSION_TYPE_RALLY)
    start: tuple | None = None                     # the vehicle's home in ENU about `home` (downloads)
    kind: str = ""                                 # what it was read from: scenario, plan or wpl


def detect(path: Path, text: str) -> str:
    ext = path.suffix.lower()
    if ext in (".yaml", ".yml"):
        return "scenario"
    if ext == ".plan":
        return "plan"
    if ext in (".waypoints", ".txt", ".wpl", ".fence", ".rally"):
        return "wpl"
    head = text.lstrip()[:20]
    if head.startswith("QGC WPL"):
        return "wpl"
    if head.startswith("{"):
        return "plan"
    return "scenario"


def read_plan(path) -> Plan:
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        if not p.suffix:   # a bundled scenario name
            try:
                return from_scenario(load_scenario(str(path)))
            except ScenarioError as e:
                raise FormatError(str(e)) from None
        raise FormatError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise FormatError(f"{path}: cannot read ({e.__class__.__name__})") from None
    kind = detect(p, text)
    if kind == "scenario":
        try:
            plan = from_scenario(load_scenario(p))
        except ScenarioError as e:
            raise FormatError(str(e)) from None
    elif kind == "plan":
        plan = _read_qgc_plan(p, text)
    else:
        plan = _read_wpl(p, text)
    plan.kind = kind
    return plan


# -- scenarios ---------------------------------------------------------------------------
def from_scenario(scn, home=None) -> Plan:
    """A scenario's mission and fence about its home, or about `home` (the scenario
    rebased: its ENU offsets kept, moved to that origin)."""
    if home is not None:
        scn = replace(scn, home=tuple(home))
    origin = GeoOrigin(*scn.home)
    return Plan(scenario_mission_items(scn, origin), obstacles_fence_items(scn.known_obstacles, origin), scn.home, scn,
                kind="scenario")


# -- QGroundControl .plan --------------------------------------------------------------
def _num(v, where):
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise FormatError(f"{where}: expected a number, got {v!r}")
    return float(v)


def _latlon(v, where):
    if not isinstance(v, (list, tuple)) or len(v) < 2:
        raise FormatError(f"{where}: expected [lat, lon]")
    lat, lon = _num(v[0], where), _num(v[1], where)
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise FormatError(f"{where}: [{lat}, {lon}] is not a latitude/longitude (-90..90, -180..180)")
    return lat, lon


def _read_qgc_plan(p: Path, text: str) -> Plan:
    try:
        return _read_qgc_plan_checked(p, text)
    except (TypeError, AttributeError, KeyError, IndexError, ValueError, OverflowError) as e:
        if isinstance(e, FormatError):
            raise
        raise FormatError(f"{p.name}: not a QGroundControl plan of the expected shape ({e.__class__.__name__})") from None


def _obj(v, kind, where):
    if v is None:
        return kind()
    if not isinstance(v, kind):
        raise FormatError(f"{where}: expected {'a mapping' if kind is dict else 'a list'}, got {type(v).__name__}")
    return v


def _read_qgc_plan_checked(p: Path, text: str) -> Plan:
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise FormatError(f"{p.name}: not valid JSON (line {e.lineno})") from None
    if not isinstance(d, dict) or d.get("fileType") != "Plan":
        raise FormatError(f"{p.name}: not a QGroundControl plan (fileType is not 'Plan')")
    mission = _obj(d.get("mission"), dict, f"{p.name}: mission")
    home = mission.get("plannedHomePosition")
    if not isinstance(home, list) or len(home) < 2:
        raise FormatError(f"{p.name}: mission.plannedHomePosition missing")
    home = (*_latlon(home, f"{p.name}: plannedHomePosition"),
            _num(home[2], "plannedHomePosition[2]") if len(home) > 2 else 0.0)
    origin = GeoOrigin(*home)
    items = [home_item(origin)]
    for i, it in enumerate(_obj(mission.get("items"), list, f"{p.name}: mission.items")):
        where = f"{p.name}: mission.items[{i}]"
        if not isinstance(it, dict) or it.get("type") != "SimpleItem":
            raise FormatError(f"{where}: only SimpleItem is supported, got {it.get('type') if isinstance(it, dict) else it!r}")
        params = it.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise FormatError(f"{where}.params: expected 7 values")
        ps = [_num(v, f"{where}.params[{k}]") for k, v in enumerate(params)]
        lat, lon, alt = ps[4], ps[5], ps[6]
        if not math.isnan(lat) and not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise FormatError(f"{where}: latitude/longitude {lat}, {lon} out of range")
        items.append(Item(len(items), int(it.get("frame", FRAME_REL_INT)), int(_num(it.get("command"), f"{where}.command")),
                          ps[0], ps[1], ps[2], ps[3],
                          0 if math.isnan(lat) else int(round(lat * 1e7)),
                          0 if math.isnan(lon) else int(round(lon * 1e7)),
                          0.0 if math.isnan(alt) else alt, 0, int(bool(it.get("autoContinue", True)))))
    fence = []
    gf = _obj(d.get("geoFence"), dict, f"{p.name}: geoFence")
    for i, poly in enumerate(_obj(gf.get("polygons"), list, f"{p.name}: geoFence.polygons")):
        verts = poly.get("polygon") if isinstance(poly, dict) else None
        if not isinstance(verts, list):
            raise FormatError(f"{p.name}: geoFence.polygons[{i}].polygon missing")
        cmd = FENCE_INC_POLY if poly.get("inclusion") else FENCE_EXC_POLY
        for v in verts:
            lat, lon = _latlon(v, f"{p.name}: geoFence.polygons[{i}]")
            fence.append(Item(len(fence), FRAME_GLOBAL_INT, cmd, float(len(verts)), 0, 0, 0,
                              int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0, mission_type=FENCE))
    for i, c in enumerate(_obj(gf.get("circles"), list, f"{p.name}: geoFence.circles")):
        circ = c.get("circle") if isinstance(c, dict) else None
        if not isinstance(circ, dict) or "center" not in circ or "radius" not in circ:
            raise FormatError(f"{p.name}: geoFence.circles[{i}] needs circle.center and circle.radius")
        cmd = FENCE_INC_CIRCLE if c.get("inclusion") else FENCE_EXC_CIRCLE
        lat, lon = _latlon(circ["center"], f"{p.name}: geoFence.circles[{i}].center")
        fence.append(Item(len(fence), FRAME_GLOBAL_INT, cmd, _num(circ["radius"], f"geoFence.circles[{i}].radius"),
                          0, 0, 0, int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0, mission_type=FENCE))
    br = gf.get("breachReturn")
    if isinstance(br, list) and len(br) >= 2:
        lat, lon = _latlon(br, f"{p.name}: geoFence.breachReturn")
        fence.append(Item(len(fence), FRAME_REL_INT, FENCE_RETURN, 0, 0, 0, 0, int(round(lat * 1e7)),
                          int(round(lon * 1e7)), _num(br[2], "breachReturn[2]") if len(br) > 2 else 0.0,
                          mission_type=FENCE))
    rally = []
    rp = _obj(d.get("rallyPoints"), dict, f"{p.name}: rallyPoints")
    for i, pt in enumerate(_obj(rp.get("points"), list, f"{p.name}: rallyPoints.points")):
        lat, lon = _latlon(pt, f"{p.name}: rallyPoints.points[{i}]")
        alt = _num(pt[2], f"rallyPoints.points[{i}][2]") if len(pt) > 2 else 0.0
        rally.append(Item(len(rally), FRAME_REL_INT, NAV_RALLY_POINT, 0, 0, 0, 0, int(round(lat * 1e7)),
                          int(round(lon * 1e7)), alt, mission_type=RALLY))
    return Plan(items, fence, home, rally=rally)


def plan_json(plan: Plan) -> dict:
    items = []
    for it in plan.mission[1:]:
        params = [None if math.isnan(v) else v for v in (it.param1, it.param2, it.param3, it.param4)]
        pos = [it.lat, it.lon, it.z] if (it.x, it.y) != (0, 0) else [0, 0, it.z]
        items.append({"type": "SimpleItem", "autoContinue": bool(it.autocontinue), "command": it.command,
                      "doJumpId": len(items) + 1, "frame": it.frame, "params": params + pos,
                      "AMSLAltAboveTerrain": None, "Altitude": it.z, "AltitudeMode": 1})
    polygons, circles, breach = [], [], None
    for cmd, group, n in fence_groups(plan.fence):
        if cmd in (FENCE_INC_POLY, FENCE_EXC_POLY):
            polygons.append({"inclusion": cmd == FENCE_INC_POLY, "version": 1,
                             "polygon": [[g.lat, g.lon] for g in group]})
        elif cmd in (FENCE_INC_CIRCLE, FENCE_EXC_CIRCLE):
            circles.append({"inclusion": cmd == FENCE_INC_CIRCLE, "version": 1,
                            "circle": {"center": [group[0].lat, group[0].lon], "radius": group[0].param1}})
        elif cmd == FENCE_RETURN:
            breach = [group[0].lat, group[0].lon, group[0].z]
    gf = {"version": 2, "polygons": polygons, "circles": circles}
    if breach is not None:
        gf["breachReturn"] = breach
    return {"fileType": "Plan", "version": 1, "groundStation": "uqh-gcs",
            "mission": {"version": 2, "firmwareType": 3, "vehicleType": 2, "cruiseSpeed": 10,
                        "hoverSpeed": 5, "items": items, "plannedHomePosition": list(plan.home)},
            "geoFence": gf,
            "rallyPoints": {"version": 2, "points": [[r.lat, r.lon, r.z] for r in plan.rally]}}


# -- QGC WPL 110 -----------------------------------------------------------------------------
def _read_wpl(p: Path, text: str) -> Plan:
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines or not lines[0].startswith("QGC WPL 110"):
        raise FormatError(f"{p.name}: not a QGC WPL 110 file (first line)")
    rows = []
    for n, ln in enumerate(lines[1:], start=2):
        f = ln.split()
        if len(f) != 12:
            raise FormatError(f"{p.name}: line {n}: expected 12 fields, got {len(f)}")
        try:
            seq, cur, frame, cmd = (int(v) for v in f[:4])
            p1, p2, p3, p4, lat, lon, alt = (float(v) for v in f[4:11])
            auto = int(f[11])
        except ValueError:
            raise FormatError(f"{p.name}: line {n}: not a number") from None
        if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
            raise FormatError(f"{p.name}: line {n}: latitude/longitude {lat}, {lon} out of range")
        rows.append((seq, cur, frame, cmd, p1, p2, p3, p4, lat, lon, alt, auto))
    if not rows:
        raise FormatError(f"{p.name}: no items")
    home = (rows[0][8], rows[0][9], rows[0][10])
    items = [Item(i, frame, cmd, p1, p2, p3, p4, int(round(lat * 1e7)), int(round(lon * 1e7)), alt, cur, auto)
             for i, (seq, cur, frame, cmd, p1, p2, p3, p4, lat, lon, alt, auto) in enumerate(rows)]
    fence = [it for it in items if it.command in FENCE_COMMANDS]
    rally = [it for it in items if it.command == NAV_RALLY_POINT]
    # a leading home line (some tools write one before fence or rally points) is not an item
    rest = [it for it in items if it.command not in FENCE_COMMANDS and it.command != NAV_RALLY_POINT]
    if (fence or rally) and rest[1:] == [] and (not rest or rest[0] is items[0]):
        kinds = [k for k, v in (("fence", fence), ("rally", rally)) if v]
        if len(kinds) > 1:
            raise FormatError(f"{p.name}: holds both fence items and rally points: one file per kind")
        if fence:
            return Plan([], renumber(fence, FENCE), home)
        return Plan([], [], home, rally=renumber(rally, RALLY))
    if fence or rally:
        first = (fence or rally)[0]
        raise FormatError(f"{p.name}: line {first.seq + 2}: a {'fence' if fence else 'rally'} item "
                          f"({first.command}) in a mission file: one file per kind")
    return Plan(items, [], home)


def wpl_text(items) -> str:
    """A mission (line 0 = home), fence or rally file (fence items or rally points only:
    MAVProxy's `fence load` / `rally load` upload every line they read)."""
    lines = ["QGC WPL 110"]
    rows = list(items)
    for i, it in enumerate(rows):
        lines.append("\t".join([str(i), str(it.current), str(it.frame), str(it.command)] +
                               [_g(v) for v in (it.param1, it.param2, it.param3, it.param4)] +
                               [f"{it.lat:.7f}", f"{it.lon:.7f}", _g(it.z), str(it.autocontinue)]))
    return "\n".join(lines) + "\n"


def _g(v: float) -> str:
    return "nan" if math.isnan(v) else f"{v:.6f}"


def beside(path: Path, kind: str) -> Path:
    """Where a WPL download writes the parts a mission file cannot hold:
    name.fence.waypoints, name.rally.waypoints (MAVProxy keeps one file per kind)."""
    return path.with_name(f"{path.stem}.{kind}{path.suffix}")


# -- scenario YAML from items -------------------------------------------------------------------
def _r(v, nd=3):
    v = round(float(v), nd)
    return int(v) if v == int(v) and abs(v) < 1e9 else v


def _enu(o: GeoOrigin, it: Item) -> list:
    """An item's position as ENU metres about o, with the fewest decimals that give its
    degE7 back (a scenario's (250, 150) comes back as 250, 150, not 250.002, 149.996)."""
    x, y = o.to_enu(it.lat, it.lon)
    for nd in range(5):
        xr, yr = round(x, nd), round(y, nd)
        lat, lon = o.to_latlon(xr, yr)
        if (int(round(lat * 1e7)), int(round(lon * 1e7))) == (it.x, it.y):
            return [_r(xr, nd), _r(yr, nd)]
    return [_r(x, 4), _r(y, 4)]


def roundest_origin(candidates, items):
    """Of the origins a vehicle's HOME_POSITION allows (a centimetre apart), the one
    about which the items' positions need the fewest decimals: a plan made from a
    scenario then reads back with the scenario's own numbers."""
    def cost(c):
        o = GeoOrigin(*c)
        total = 0
        for it in items:
            if (it.x, it.y) != (0, 0):
                xy = _enu(o, it)
                total += sum(len(repr(float(v)).split(".")[1].rstrip("0")) for v in xy)
        return total
    return min(candidates, key=cost) if len(candidates) > 1 else candidates[0]


def scenario_dict(plan: Plan, name: str = "downloaded") -> dict:
    """The scenario that flies exactly this plan, or FormatError naming the first
    thing a scenario cannot hold (then write a .plan). Home is the plan's home (the
    vehicle's local origin, as the scenario it came from), start = `plan.start`."""
    o = GeoOrigin(*plan.home)
    if plan.rally:
        raise FormatError(f"a scenario cannot hold rally points ({len(plan.rally)})")
    mission = plan.mission[1:]
    if not any(it.command == NAV_WAYPOINT for it in mission):
        raise FormatError("the mission has no waypoints: a scenario needs a path")
    takeoff = mission[0] if mission and mission[0].command == NAV_TAKEOFF else None
    alt = takeoff.z if takeoff is not None and takeoff.z > 0 else 10.0
    path, wp_alt, wp_speed, speed, current = [], [], [], None, None
    for it in mission:
        if it.command == DO_CHANGE_SPEED and it.param2 > 0:
            current = it.param2
            speed = speed if speed is not None else it.param2
        elif it.command == NAV_WAYPOINT:
            path.append(_enu(o, it))
            if abs(it.z) < 0.01:
                # altitude 0 keeps the previous destination's (ArduCopter, docs/contract.md §4.5)
                z = wp_alt[-1] if wp_alt else alt
            else:
                z = it.z - o.alt_m if it.frame in (FRAME_GLOBAL, FRAME_GLOBAL_INT) else it.z
            wp_alt.append(z)
            wp_speed.append(current)
    speed = speed if speed is not None else 10.0
    entries = []
    for xy, z, v in zip(path, wp_alt, wp_speed):
        v = speed if v is None else v
        if v != speed:
            entries.append({"xy": xy, **({"alt": _r(z)} if abs(z - alt) > 1e-3 else {}), "speed": _r(v)})
        elif abs(z - alt) > 1e-3:
            entries.append(xy + [_r(z)])
        else:
            entries.append(xy)
    obstacles = []
    for cmd, group, n in fence_groups(plan.fence):
        if cmd == FENCE_EXC_POLY:
            obstacles.append({"polygon": [_enu(o, g) for g in group]})
        elif cmd == FENCE_EXC_CIRCLE:
            obstacles.append({"circle": {"center": _enu(o, group[0]), "radius": _r(group[0].param1, 4)}})
        else:
            what = {FENCE_INC_POLY: "an inclusion polygon", FENCE_INC_CIRCLE: "an inclusion circle",
                    FENCE_RETURN: "a fence return point"}.get(cmd, f"fence command {cmd}")
            raise FormatError(f"a scenario cannot hold {what} (fence item {group[0].seq})")
    start = plan.start if plan.start is not None else (0.0, 0.0)
    d = {"name": name, "home": {"lat": round(plan.home[0], 7), "lon": round(plan.home[1], 7), "alt": _r(plan.home[2])},
         "start": [_r(start[0]), _r(start[1])], "altitude": _r(alt), "speed": _r(speed), "path": entries,
         "obstacles": obstacles}
    _check_scenario_holds(plan, d)
    return d


def _check_scenario_holds(plan: Plan, d: dict) -> None:
    """The scenario written must give back the plan's items: compare the mission it
    makes with the plan's and name the first item that differs."""
    try:
        scn = parse_scenario(d)
    except ScenarioError as e:
        raise FormatError(f"a scenario cannot hold this mission: {e}") from None
    back = from_scenario(scn)
    want, got = plan.mission[1:], back.mission[1:]
    home_alt = plan.home[2]
    dest = None            # the last destination's altitude above home: what altitude 0 keeps
    for i in range(max(len(want), len(got))):
        a = want[i] if i < len(want) else None
        b = got[i] if i < len(got) else None
        if a is not None and a.command in (NAV_WAYPOINT, NAV_TAKEOFF):
            if a.command == NAV_WAYPOINT and abs(a.z) < 0.01 and dest is not None:
                a = replace(a, z=dest + (home_alt if a.frame in _ABSOLUTE else 0.0))
            dest = a.z - home_alt if a.frame in _ABSOLUTE else a.z
        detail = "" if a is not None and b is not None else \
            ("not in a scenario's mission" if b is None else "the scenario's mission has it, the plan does not")
        if not detail:
            detail = _difference(a, b, home_alt)
        if detail:
            it = a or b
            name = COMMAND_NAMES.get(it.command, str(it.command))
            raise FormatError(f"a scenario cannot hold mission item {i + 1} ({name}: {detail})")
    if len(plan.fence) != len(back.fence) or any(_difference(a, b, home_alt) for a, b in zip(plan.fence, back.fence)):
        raise FormatError("a scenario cannot hold this fence exactly")


_ABSOLUTE = {FRAME_GLOBAL, FRAME_GLOBAL_INT}


def _difference(a: Item, b: Item, home_alt: float) -> str:
    """'' when item a (the plan's) flies as item b (the scenario's), else what differs."""
    if a.command != b.command:
        return f"a scenario's mission has {COMMAND_NAMES.get(b.command, b.command)} here"
    if a.command == DO_CHANGE_SPEED:                 # speed type and throttle: a copter flies them alike
        return "" if abs(a.param2 - b.param2) < 1e-4 else f"speed {a.param2:g}"
    names = {NAV_WAYPOINT: ("hold time", "acceptance radius", "pass radius", "yaw")}.get(
        a.command, ("param1", "param2", "param3", "param4"))
    for f, label in zip(("param1", "param2", "param3", "param4"), names):
        u, v = getattr(a, f), getattr(b, f)
        if a.mission_type == FENCE and f == "param1":
            continue                                 # vertex counts: compared through the vertices
        if not (u == v or (math.isnan(u) and v == 0) or abs(u - v) < 1e-4):
            return f"{label} {u:g}"
    if a.command != NAV_TAKEOFF and ((a.x, a.y) != (0, 0) or a.command == NAV_WAYPOINT):
        # (a copter takes off where it is: a take-off's position is not flown)
        if abs(a.x - b.x) > _TOL_DEG7 or abs(a.y - b.y) > _TOL_DEG7:
            return "position differs"
    if a.command in (NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND):
        za = a.z - home_alt if a.frame in _ABSOLUTE else a.z
        zb = b.z - home_alt if b.frame in _ABSOLUTE else b.z
        if abs(za - zb) > 1e-3 and not (a.command == NAV_LAND and a.frame in _ABSOLUTE):
            return f"altitude {a.z:g}"
    return ""


_TOL_DEG7 = 2      # the ENU metres written to the millimetre give the degE7 back within 2


def write_plan(plan: Plan, path, kind: str | None = None, what: str = "all") -> list[tuple[str, int, Path]]:
    """Write the plan; -> [(part, count, file)] of what was written. Everything is
    checked first and written under temporary names, then renamed: a refusal writes
    nothing. `what` is mission, fence, rally or all."""
    p = Path(path)
    kind = kind or detect(p, "")
    keep = {"mission", "fence", "rally"} if what == "all" else {what}
    home = plan.mission[:1] if plan.mission else [home_item(GeoOrigin(*plan.home))]
    part = replace(plan, mission=plan.mission if "mission" in keep else home,
                   fence=plan.fence if "fence" in keep else [], rally=plan.rally if "rally" in keep else [])
    n = {"mission": max(len(part.mission) - 1, 0), "fence": len(part.fence), "rally": len(part.rally)}
    files: list[tuple[str, Path, str]] = []          # (part, file, text)
    if kind == "plan":
        files.append((what, p, json.dumps(plan_json(part), indent=2) + "\n"))
    elif kind == "wpl":
        items = {"mission": part.mission if part.mission else home, "fence": part.fence, "rally": part.rally}
        main = "mission" if what == "all" else what
        files.append((main, p, wpl_text(items[main])))
        for other in ("fence", "rally"):
            if other != main and items[other]:
                files.append((other, beside(p, other), wpl_text(items[other])))
    else:
        files.append((what, p, yaml.safe_dump(scenario_dict(part, name=p.stem), sort_keys=False)))
    tmps = []
    try:
        for _, f, text in files:
            tmp = f.with_name(f".{f.name}.tmp")
            tmp.write_text(text)
            tmps.append((tmp, f))
        for tmp, f in tmps:
            os.replace(tmp, f)
    finally:
        for tmp, _ in tmps:
            if tmp.exists():
                tmp.unlink()
    out = []
    for which, f, _ in files:
        if which == "all":
            out += [(k, n[k], f) for k in ("mission", "fence", "rally") if k in keep]
        else:
            out.append((which, n[which], f))
    return out


def _distance(m: float) -> str:
    return f"{m / 1000:.1f} km" if m >= 1000 else f"{m:.1f} m"


HOME_TOLERANCE_M = 1.0


def check_home(plan: Plan, origin, rebase: bool, source: str) -> Plan:
    """A scenario is ENU metres about its home: against a vehicle whose local origin is
    elsewhere it is refused, or with `rebase` moved there (offsets kept). Other plans
    carry absolute positions and pass unchanged. origin: (lat, lon, alt) or None when
    the vehicle has none yet (then a rebase is impossible, and nothing is checked)."""
    scn = plan.scenario
    if scn is None:
        if rebase:
            raise FormatError(f"{source}: --rebase moves a scenario (ENU about its home); "
                              f"this plan holds absolute positions")
        return plan
    if origin is None:
        if rebase:
            raise FormatError(f"{source}: cannot rebase: the vehicle has no home yet (no position)")
        return plan
    e, n = GeoOrigin(*origin).to_enu(scn.home[0], scn.home[1])
    horiz, vert = math.hypot(e, n), scn.home[2] - origin[2]
    if horiz <= HOME_TOLERANCE_M and abs(vert) <= HOME_TOLERANCE_M:
        return plan
    if rebase:
        return from_scenario(scn, home=origin)
    where = _distance(horiz) + (f" and {vert:+.1f} m in altitude" if abs(vert) > HOME_TOLERANCE_M else "")
    raise FormatError(f"{source}: the scenario's home ({scn.home[0]:.6f}, {scn.home[1]:.6f}, {scn.home[2]:g} m) is "
                      f"{where} from the vehicle's ({origin[0]:.6f}, {origin[1]:.6f}, {origin[2]:g} m): "
                      f"pass --rebase to move the scenario there (its ENU offsets kept)")


def obstacles_of(plan: Plan):
    """Exclusion fences as ENU obstacles around the plan's home."""
    o = GeoOrigin(*plan.home)
    out = []
    for cmd, group, n in fence_groups(plan.fence):
        if cmd == FENCE_EXC_POLY:
            out.append(Polygon(tuple(o.to_enu(g.lat, g.lon) for g in group)))
        elif cmd == FENCE_EXC_CIRCLE:
            out.append(Circle(o.to_enu(group[0].lat, group[0].lon), group[0].param1))
    return out


_from_scenario = from_scenario   # the name it had
