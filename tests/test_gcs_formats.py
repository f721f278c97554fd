"""Ground-station file formats in memory (groundstation/formats.py, the scenario
reader in uqh_sitl/scenarios/scenario.py): every round trip loses nothing or fails loudly, a
refusal writes nothing, scenarios are placed about the vehicle's home or refused."""
import json
import math

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from tools.examples import n_examples

from autopilot.common.frames import GeoOrigin
from autopilot.mavlink.items import FENCE, FENCE_INC_CIRCLE, FRAME_REL_INT, Item, scenario_mission_items
from groundstation.client import same_items
from groundstation.formats import (NAV_RALLY_POINT, RALLY, FormatError, Plan, check_home, from_scenario, read_plan,
                                   scenario_dict, write_plan)
from uqh_sitl.scenarios.scenario import ScenarioError, bundled_scenario_names, load_scenario, parse_scenario

NANCY = (48.6656, 6.1557, 200.0)
ZURICH = (47.3769, 8.5417, 408.0)
O = GeoOrigin(*NANCY)


def _ll(x, y):
    la, lo = O.to_latlon(x, y)
    return f"{la:.7f}\t{lo:.7f}"


def wpl(rows):
    return "QGC WPL 110\n" + "\n".join(rows) + "\n"


# -- the scenario format and its errors ---------------------------------------------------------
def test_range_errors_name_the_range():
    for key, val, want in (("speed", 100, "speed: 100 is out of range (0 < value <= 20)"),
                           ("altitude", 0.1, "altitude: 0.1 is out of range (0.5 to 500)"),
                           ("duration", -1, "duration: -1 is out of range (0 < value <= 36000)")):
        with pytest.raises(ScenarioError) as e:
            parse_scenario({"start": [0, 0], "path": [[10, 0]], key: val})
        assert str(e.value) == want
    with pytest.raises(ScenarioError, match=r"path\[1\]\.speed: 30 is out of range \(0 < value <= 20\)"):
        parse_scenario({"start": [0, 0], "path": [[10, 0], {"xy": [20, 0], "speed": 30}]})
    with pytest.raises(ScenarioError, match=r"path\[0\]\[2\]: 900 is out of range \(0.5 to 500\)"):
        parse_scenario({"start": [0, 0], "path": [[10, 0, 900]]})


def test_a_missing_bundled_name_lists_the_bundled_ones():
    names = bundled_scenario_names()
    assert {"paper-1", "paper-2", "paper-1-noisy", "paper-2-noisy"} <= set(names)
    with pytest.raises(ScenarioError) as e:
        load_scenario("paper-3")
    assert str(e.value) == f"paper-3: no such file (bundled scenarios: {', '.join(names)})"
    with pytest.raises(FormatError, match="bundled scenarios: paper-1"):
        read_plan("paper-3")
    with pytest.raises(ScenarioError) as e:
        load_scenario("/nowhere/x.yaml")
    assert "bundled" not in str(e.value)


def test_path_entries_in_three_forms_and_the_mission_they_make():
    scn = parse_scenario({"start": [5, 20], "altitude": 12, "speed": 8,
                          "path": [[0, 0], [100, 0, 20], {"xy": [100, 100], "speed": 4},
                                   {"xy": [0, 100], "alt": 15, "speed": 12}, [0, 0]]})
    assert scn.path == [(0, 0), (100, 0), (100, 100), (0, 100), (0, 0)]
    assert [scn.waypoint_alt(i) for i in range(5)] == [12, 20, 12, 15, 12]
    assert [scn.waypoint_speed(i) for i in range(5)] == [8, 8, 4, 12, 8]
    items = scenario_mission_items(scn, O)
    seq = [(it.command, it.param2 if it.command == 178 else round(it.z, 3)) for it in items[1:]]
    assert seq == [(22, 12), (178, 8), (16, 12), (16, 20), (178, 4), (16, 12), (178, 12), (16, 15),
                   (178, 8), (16, 12), (21, 0)]
    assert [it.seq for it in items] == list(range(len(items)))


def test_without_per_waypoint_values_the_mission_is_the_classic_one():
    for name in bundled_scenario_names():
        scn = load_scenario(name)
        items = scenario_mission_items(scn, O)
        assert [it.command for it in items[1:]] == [22, 178] + [16] * len(scn.path) + [21]
        assert all(it.z == scn.altitude for it in items[1:] if it.command == 16)


# -- YAML download round trips -------------------------------------------------------------------
def _yaml_round_trip(scn, tmp_path):
    plan = from_scenario(scn)
    plan.start = scn.start
    f = tmp_path / "back.yaml"
    write_plan(plan, f)
    back = load_scenario(f)
    return plan, back


def test_bundled_scenarios_round_trip_exactly_through_yaml(tmp_path):
    for name in bundled_scenario_names():
        scn = load_scenario(name)
        plan, back = _yaml_round_trip(scn, tmp_path)
        assert back.start == scn.start and back.home == scn.home and back.path == scn.path
        assert back.altitude == scn.altitude and back.speed == scn.speed
        assert [type(o) for o in back.obstacles] == [type(o) for o in scn.obstacles]
        assert same_items(from_scenario(back).mission, plan.mission) and \
            same_items(from_scenario(back).fence, plan.fence)


coord = st.integers(-3000, 3000).map(lambda v: v / 10)


@settings(max_examples=n_examples(200), deadline=None)
@given(pts=st.lists(st.tuples(coord, coord), min_size=1, max_size=8),
       alts=st.lists(st.one_of(st.none(), st.integers(1, 400).map(float)), min_size=8, max_size=8),
       speeds=st.lists(st.one_of(st.none(), st.sampled_from([1.0, 2.5, 5.0, 12.0, 20.0])), min_size=8, max_size=8),
       altitude=st.sampled_from([5.0, 10.0, 37.5]), speed=st.sampled_from([3.0, 10.0, 15.5]))
def test_any_path_with_altitudes_and_speeds_round_trips(pts, alts, speeds, altitude, speed):
    path = []
    for (x, y), a, v in zip(pts, alts, speeds):
        if v is not None:
            path.append({"xy": [x, y], **({"alt": a} if a is not None else {}), "speed": v})
        elif a is not None:
            path.append([x, y, a])
        else:
            path.append([x, y])
    scn = parse_scenario({"start": [1, 2], "altitude": altitude, "speed": speed, "path": path})
    plan = from_scenario(scn)
    plan.start = scn.start
    d = scenario_dict(plan)
    back = parse_scenario(yaml.safe_load(yaml.safe_dump(d)))
    assert back.path == scn.path
    assert [back.waypoint_alt(i) for i in range(len(path))] == [scn.waypoint_alt(i) for i in range(len(path))]
    assert [back.waypoint_speed(i) for i in range(len(path))] == [scn.waypoint_speed(i) for i in range(len(path))]
    assert same_items(from_scenario(back).mission, plan.mission)


@pytest.mark.parametrize("change,needle", [
    (lambda p: p.fence.append(Item(len(p.fence), 5, FENCE_INC_CIRCLE, 80.0, 0, 0, 0, *_deg7(0, 0), 0.0,
                                   mission_type=FENCE)), "inclusion circle"),
    (lambda p: p.rally.append(Item(0, 6, NAV_RALLY_POINT, 0, 0, 0, 0, *_deg7(10, 10), 20.0, mission_type=RALLY)),
     "rally points"),
    (lambda p: p.mission.insert(4, Item(4, 6, 19, 5.0, 0, 0, 0, *_deg7(30, 30), 10.0)), "NAV_LOITER_TIME"),
    (lambda p: p.mission.__setitem__(3, Item(**{**p.mission[3].__dict__, "param2": 3.0})), "acceptance radius 3"),
    (lambda p: p.mission.__setitem__(3, Item(**{**p.mission[3].__dict__, "param1": 2.0})), "hold time 2"),
    (lambda p: p.mission.pop(), "NAV_LAND"),
])
def test_yaml_refuses_what_a_scenario_cannot_hold_and_writes_nothing(tmp_path, change, needle):
    plan = from_scenario(load_scenario("paper-2"))
    plan.mission = list(plan.mission)
    change(plan)
    f = tmp_path / "x.yaml"
    with pytest.raises(FormatError, match=needle):
        write_plan(plan, f)
    assert list(tmp_path.iterdir()) == []


def _deg7(x, y):
    la, lo = O.to_latlon(x, y)
    return int(round(la * 1e7)), int(round(lo * 1e7))


# -- WPL: one kind per file, the rest beside ---------------------------------------------------------
def test_wpl_mission_with_fence_and_rally_writes_them_beside(tmp_path):
    plan = from_scenario(load_scenario("paper-2"))
    plan.rally = [Item(0, FRAME_REL_INT, NAV_RALLY_POINT, 0, 0, 0, 0, *_deg7(10, 10), 30.0, mission_type=RALLY)]
    written = write_plan(plan, tmp_path / "m.waypoints")
    assert [(k, n, f.name) for k, n, f in written] == [("mission", 5, "m.waypoints"), ("fence", 12, "m.fence.waypoints"),
                                                         ("rally", 1, "m.rally.waypoints")]
    back_m, back_f, back_r = (read_plan(tmp_path / n) for n in ("m.waypoints", "m.fence.waypoints", "m.rally.waypoints"))
    assert same_items(back_m.mission, plan.mission) and back_m.fence == [] and back_m.rally == []
    assert same_items(back_f.fence, plan.fence) and back_f.mission == []
    assert same_items(back_r.rally, plan.rally) and back_r.mission == [] and back_r.fence == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.fence.waypoints", "m.rally.waypoints", "m.waypoints"]
    # one kind asked for: that kind at the path, nothing beside
    w2 = write_plan(plan, tmp_path / "f.txt", what="fence")
    assert [(k, f.name) for k, _, f in w2] == [("fence", "f.txt")]


def test_wpl_rally_file_reads_as_rally_with_or_without_a_home_line(tmp_path):
    home = f"0\t1\t0\t16\t0\t0\t0\t0\t{_ll(0, 0)}\t200.000000\t1"
    r1 = f"0\t0\t3\t5100\t0\t0\t0\t0\t{_ll(40, 40)}\t30.000000\t0"
    r2 = f"1\t0\t3\t5100\t0\t0\t0\t0\t{_ll(-40, 10)}\t25.000000\t0"
    for rows in ([r1, r2], [home, r1, r2]):
        (tmp_path / "r.rally").write_text(wpl(rows))
        p = read_plan(tmp_path / "r.rally")
        assert p.mission == [] and p.fence == [] and len(p.rally) == 2
        assert [it.seq for it in p.rally] == [0, 1] and all(it.mission_type == RALLY for it in p.rally)
        assert round(p.rally[1].z, 3) == 25.0


def test_wpl_mixing_kinds_is_refused(tmp_path):
    home = f"0\t1\t0\t16\t0\t0\t0\t0\t{_ll(0, 0)}\t200.000000\t1"
    wp = f"1\t0\t3\t16\t0\t0\t0\t0\t{_ll(40, 40)}\t30.000000\t1"
    fence = f"2\t0\t5\t5004\t8\t0\t0\t0\t{_ll(90, 60)}\t0\t1"
    rally = f"3\t0\t3\t5100\t0\t0\t0\t0\t{_ll(40, 40)}\t30.000000\t0"
    for rows, needle in (([home, wp, fence], "line 4: a fence item"), ([home, fence, rally], "both fence items and rally"),
                         ([home, wp, rally], "line 4: a rally item")):
        (tmp_path / "x.waypoints").write_text(wpl(rows))
        with pytest.raises(FormatError, match=needle):
            read_plan(tmp_path / "x.waypoints")


def test_wpl_bad_coordinates_are_refused(tmp_path):
    (tmp_path / "x.waypoints").write_text(wpl(["0\t1\t0\t16\t0\t0\t0\t0\t95.0\t6.0\t200\t1"]))
    with pytest.raises(FormatError, match="line 2: latitude/longitude 95.0, 6.0 out of range"):
        read_plan(tmp_path / "x.waypoints")
    (tmp_path / "y.waypoints").write_text(wpl(["0\t1\t0\t16\t0\t0\t0\t0\tnan\t6.0\t200\t1"]))
    with pytest.raises(FormatError, match="out of range"):
        read_plan(tmp_path / "y.waypoints")


# -- .plan holds everything ---------------------------------------------------------------------------
def test_plan_round_trips_mission_fences_both_kinds_return_point_and_rally(tmp_path):
    plan = from_scenario(load_scenario("paper-2"))
    inc = [Item(i, 5, 5001, 4.0, 0, 0, 0, *_deg7(x, y), 0.0, mission_type=FENCE)
           for i, (x, y) in enumerate(((-50, -50), (300, -50), (300, 200), (-50, 200)))]
    ret = Item(0, FRAME_REL_INT, 5000, 0, 0, 0, 0, *_deg7(5, 5), 15.0, mission_type=FENCE)
    plan.fence = [*(Item(**{**it.__dict__, "seq": i}) for i, it in enumerate(plan.fence + inc)), ret]
    plan.fence[-1] = Item(**{**ret.__dict__, "seq": len(plan.fence) - 1})
    plan.rally = [Item(0, FRAME_REL_INT, NAV_RALLY_POINT, 0, 0, 0, 0, *_deg7(10, 10), 30.0, mission_type=RALLY)]
    write_plan(plan, tmp_path / "a.plan")
    d = json.loads((tmp_path / "a.plan").read_text())
    assert d["geoFence"]["breachReturn"][2] == 15.0 and len(d["rallyPoints"]["points"]) == 1
    assert [p["inclusion"] for p in d["geoFence"]["polygons"]] == [False, False, False, True]
    back = read_plan(tmp_path / "a.plan")
    assert same_items(back.mission, plan.mission)
    assert same_items(back.fence, plan.fence) and same_items(back.rally, plan.rally)


# -- home: refused unless rebased ---------------------------------------------------------------------
def test_a_scenario_about_zurich_is_refused_on_a_vehicle_in_nancy_unless_rebased():
    scn = parse_scenario({"home": {"lat": ZURICH[0], "lon": ZURICH[1], "alt": ZURICH[2]}, "start": [5, 20],
                          "path": [[0, 0], [250, 150]],
                          "obstacles": [{"polygon": [[145, 65], [175, 65], [175, 95], [145, 95]]},
                                        {"circle": {"center": [95, 60], "radius": 8}}]})
    plan = from_scenario(scn)
    with pytest.raises(FormatError) as e:
        check_home(plan, NANCY, False, "z.yaml")
    msg = str(e.value)
    assert "z.yaml: the scenario's home (47.376900, 8.541700, 408 m) is " in msg and " km and +208.0 m in altitude" in msg
    assert "--rebase" in msg
    moved = check_home(plan, NANCY, True, "z.yaml")
    assert moved.home == NANCY and moved.scenario.home == NANCY
    # the ENU offsets kept: about the vehicle's home, the points are where the scenario puts them
    wps = [O.to_enu(it.lat, it.lon) for it in moved.mission if it.command == 16][1:]
    assert all(math.dist(a, b) < 0.02 for a, b in zip(wps, [(0, 0), (250, 150)]))
    c = [it for it in moved.fence if it.command == 5004][0]
    assert math.dist(O.to_enu(c.lat, c.lon), (95, 60)) < 0.02 and c.param1 == 8
    # the same home passes, a plan of absolute positions too, a vehicle without home checks nothing
    assert check_home(from_scenario(load_scenario("paper-1")), NANCY, False, "p") .home == NANCY
    assert check_home(plan, None, False, "z.yaml") is plan
    with pytest.raises(FormatError, match="no home yet"):
        check_home(plan, None, True, "z.yaml")
    with pytest.raises(FormatError, match="absolute positions"):
        check_home(Plan([], [], NANCY), NANCY, True, "x.plan")


def test_one_metre_is_the_tolerance():
    plan = from_scenario(load_scenario("paper-1"))
    near = (*O.to_latlon(0.7, 0.0), 200.5)
    assert check_home(plan, near, False, "p") is plan
    far = (*O.to_latlon(1.5, 0.0), 200.0)
    with pytest.raises(FormatError, match=r"is 1\.5 m from"):
        check_home(plan, far, False, "p")



# -- nonsense in, one clear error out -----------------------------------------------------------
_field = st.one_of(st.integers(-10**12, 10**12).map(str), st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.sampled_from(["nan", "inf", "-1", "0", "16", "5100", "5002", "x", "", "1e400"]))


@settings(max_examples=n_examples(300), deadline=None)
@given(rows=st.lists(st.lists(_field, min_size=0, max_size=14), max_size=8))
def test_any_wpl_text_reads_or_is_one_format_error(tmp_path_factory, rows):
    f = tmp_path_factory.mktemp("w") / "x.waypoints"
    f.write_text("QGC WPL 110\n" + "\n".join("\t".join(r) for r in rows) + "\n")
    try:
        p = read_plan(f)
    except FormatError as e:
        assert "\n" not in str(e) and str(e)
        return
    for it in p.mission + p.fence + p.rally:
        assert -90e7 <= it.x <= 90e7 and -180e7 <= it.y <= 180e7


_json = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=False),
                               st.text(max_size=5)),
                     lambda c: st.one_of(st.lists(c, max_size=4), st.dictionaries(st.text(max_size=8), c, max_size=4)),
                     max_leaves=20)


@settings(max_examples=n_examples(300), deadline=None)
@given(mission=_json, fence=_json, rally=_json, home=st.one_of(_json, st.just([48.6, 6.1, 200])))
def test_any_plan_json_reads_or_is_one_format_error(tmp_path_factory, mission, fence, rally, home):
    d = {"fileType": "Plan", "mission": {"plannedHomePosition": home, "items": mission}, "geoFence": fence,
         "rallyPoints": rally}
    f = tmp_path_factory.mktemp("p") / "x.plan"
    f.write_text(json.dumps(d))
    try:
        read_plan(f)
    except FormatError as e:
        assert "\n" not in str(e) and str(e)


def test_the_kind_comes_from_the_content_when_the_extension_says_nothing(tmp_path):
    plan = from_scenario(load_scenario("paper-2"))
    write_plan(plan, tmp_path / "a.plan")
    (tmp_path / "a.json").write_text((tmp_path / "a.plan").read_text())
    back = read_plan(tmp_path / "a.json")
    assert back.kind == "plan" and len(back.fence) == 12 and len(back.mission) == 6
    write_plan(plan, tmp_path / "m.waypoints", what="fence")
    (tmp_path / "m.dat").write_text((tmp_path / "m.waypoints").read_text())
    assert read_plan(tmp_path / "m.dat").kind == "wpl"


# -- STATUSTEXT chunks (MAVLink 2 id / chunk_seq) ------------------------------------------------
def test_chunked_statustext_is_joined_as_the_vehicle_chunks_it():
    """The vehicle's own chunking (VehicleServer.statustext) joined back by the ground
    station's joiner, for lengths around the 50-character boundaries, interleaved with
    a short text; a lost middle chunk shows as '...'."""
    from pymavlink.dialects.v20 import ardupilotmega as mav
    from autopilot.endpoint.server import VehicleServer
    from groundstation.statustext import StatusTextJoiner

    srv = VehicleServer.__new__(VehicleServer)
    srv._statustext_id = 0
    j = StatusTextJoiner()
    for n in (1, 49, 50, 51, 99, 100, 101, 150, 199):
        text = "".join(chr(97 + i % 26) for i in range(n))
        chunks = srv.statustext(6, text)
        got = [j.feed(m, "v") for m in chunks[:-1]]
        assert got == [None] * (len(chunks) - 1)
        assert j.feed(mav.MAVLink_statustext_message(6, b"short", 0, 0), "v") == "short"
        assert j.feed(chunks[-1], "v") == text, n
    chunks = srv.statustext(4, "x" * 120)
    assert j.feed(chunks[0], "v") is None and j.feed(chunks[2], "v") == "x" * 50 + "..." + "x" * 20


def test_a_downloaded_waypoint_at_altitude_0_keeps_the_last_destinations_altitude(tmp_path):
    # ArduCopter's autotest missions and QGC plans carry alt 0 = keep (docs/contract.md §4.5):
    # the scenario must fly what the vehicle flies, not 0 m
    rows = ["0\t1\t0\t16\t0\t0\t0\t0\t48.6656\t6.1557\t200\t1",
            f"1\t0\t3\t22\t0\t0\t0\t0\t{_ll(0, 0)}\t15\t1",
            "2\t0\t3\t178\t0\t10\t-1\t0\t0\t0\t0\t1",
            f"3\t0\t3\t16\t0\t0\t0\t0\t{_ll(100, 0)}\t0\t1",
            f"4\t0\t3\t16\t0\t0\t0\t0\t{_ll(100, 100)}\t25\t1",
            f"5\t0\t3\t16\t0\t0\t0\t0\t{_ll(0, 100)}\t0\t1",
            f"6\t0\t3\t21\t0\t0\t0\t0\t{_ll(0, 100)}\t0\t1"]
    p = tmp_path / "m.waypoints"
    p.write_text(wpl(rows))
    d = scenario_dict(read_plan(p))
    scn = parse_scenario(d)
    assert [scn.waypoint_alt(i) for i in range(len(scn.path))] == [15, 25, 25]
