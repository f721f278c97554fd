"""Whole flights in one process: the paper's scenarios, baselines, random obstacle fields."""
import math

import numpy as np
import pytest

from autopilot.common.geometry import inflate_obstacle
from autopilot.params import Params
from autopilot.avoidance.zones import SafetyZones
from autopilot.avoidance.visgraph import VisibilityGraph
from uqh_sitl.evaluation.report import path_xtrack, summarize
from uqh_sitl.missions.fields import random_field
from uqh_sitl.runner.run import run_scenario
from uqh_sitl.scenarios.scenario import load_scenario, parse_scenario

pytestmark = pytest.mark.flight

PAPER = ["paper-1", "paper-2", "paper-1-noisy", "paper-2-noisy"]
_cache = {}


def flight(name, seed=0):
    key = (name, seed)
    if key not in _cache:
        scn = load_scenario(name)
        res = run_scenario(scn, seed=seed)
        _cache[key] = (scn, res, summarize(res))
    return _cache[key]


@pytest.mark.parametrize("name", PAPER)
def test_paper_scenario_reaches_goal_with_clearance(name):
    scn, res, s = flight(name)
    assert s["outcome"] == "goal_reached" and s["reached_goal"] and not s["collided"]
    assert s["min_clearance_m"] >= 4.0
    # landed at the goal
    last = res.rows[-1]
    assert math.hypot(last[1] - scn.goal[0], last[2] - scn.goal[1]) < 1.0 and last[3] < 0.2


@pytest.mark.parametrize("name", PAPER)
def test_path_rejoined_after_each_obstacle(name):
    scn, res, s = flight(name)
    engaged = [t for t, e in res.events if e.startswith("avoidance engaged")]
    cleared = [t for t, e in res.events if e.startswith("avoidance cleared")]
    assert engaged and len(engaged) == len(cleared)
    assert all(c > e for e, c in zip(engaged, cleared))
    a = np.array([r[:12] for r in res.rows])
    after = (a[:, 0] > cleared[-1]) & (a[:, 0] < res.goal_t)
    assert np.min(np.abs(path_xtrack(scn.path, a[after, 1], a[after, 2]))) < 0.1


@pytest.mark.parametrize("name,limit", [("paper-1", 0.05), ("paper-2", 0.05),
                                        ("paper-1-noisy", 0.3), ("paper-2-noisy", 0.3)])
def test_steady_cross_track_rms_last_50m(name, limit):
    _, _, s = flight(name)
    assert s["xtrack_rms_last50_m"] <= limit


def test_paper2_no_slowing_at_vertices():
    """From the first horizontal motion to within 5 m of the goal in at most
    1.15 x (straight remaining path / 10 m/s) + 3 s."""
    scn, res, s = flight("paper-2")
    i = round(res.move_t * 250) - 1
    x0, y0 = res.xs[i], res.ys[i]
    straight = math.hypot(scn.goal[0] - x0, scn.goal[1] - y0) - 5.0
    assert s["time_to_goal_s"] <= 1.15 * straight / 10.0 + 3.0


@pytest.mark.parametrize("name", ["paper-1-noisy", "paper-2-noisy"])
def test_ekf_prediction_beats_raw_kinematic_prediction(name):
    _, _, s = flight(name)
    assert s["xtrack_pred_rms_ekf_m"] < s["xtrack_pred_rms_raw_m"]


def test_joins_the_leg_ahead_without_flying_back():
    scn, res, _ = flight("paper-1")
    d0 = min(math.hypot(x, y) for x, y in zip(res.xs, res.ys))
    assert d0 > 15.0      # never went back to (0, 0); the start is 20.6 m from it


def test_same_seed_same_flight_other_seed_other_noise():
    scn = load_scenario("paper-2-noisy")
    a = run_scenario(scn, seed=7)
    b = run_scenario(scn, seed=7)
    c = run_scenario(scn, seed=8)
    assert a.rows == b.rows
    assert a.rows != c.rows


@pytest.mark.parametrize("law", [1, 2])
def test_baseline_laws_fly_paper_1(law):
    scn = load_scenario("paper-1")
    res = run_scenario(scn, params=Params({"GD_LAW": law}))
    s = summarize(res)
    assert s["outcome"] == "goal_reached" and s["min_clearance_m"] >= 4.0
    assert s["guidance_law"] == {1: "proportional", 2: "l1"}[law]


def test_no_obstacles_straight_leg():
    scn = parse_scenario({"start": [0, 0], "path": [[0, 0], [300, 0]], "duration": 60})
    s = summarize(run_scenario(scn))
    assert s["outcome"] == "goal_reached"
    assert s["xtrack_rms_last50_m"] < 0.02


@pytest.mark.parametrize("seed", range(50))
def test_random_obstacle_field(seed):
    scn = random_field(seed)
    obstacles = scn.obstacles
    res = run_scenario(scn, seed=seed)
    s = summarize(res)
    assert not s["collided"]
    zones = [inflate_obstacle(o, 5.0) for o in obstacles]
    reachable = SafetyZones(obstacles, 5.0, 4.0).graph.shortest_path((0, 0), (200, 0)) is not None
    assert s["outcome"] == ("goal_reached" if reachable else "no_path")


def test_walled_in_goal_is_no_path():
    ring = []
    for k in range(12):
        a = 2 * math.pi * k / 12
        cx, cy = 200 + 25 * math.cos(a), 25 * math.sin(a)
        ring.append([[cx - 7, cy - 7], [cx + 7, cy - 7], [cx + 7, cy + 7], [cx - 7, cy + 7]])
    scn = parse_scenario({"start": [0, 0], "path": [[0, 0], [200, 0]], "duration": 90,
                          "obstacles": [{"polygon": r} for r in ring]})
    res = run_scenario(scn)
    s = summarize(res)
    assert s["outcome"] == "no_path" and not s["collided"]
    assert any("no path" in e for e in s["events"])
    assert s["min_clearance_m"] > 4.0


def test_each_leg_flies_at_its_waypoint_altitude():
    from autopilot.common.modes import Mode
    from autopilot.flight import FlightStack
    from autopilot.common.mission import NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, MissionItem
    from autopilot.mavlink.simlink import wire
    from uqh_sitl.model.plant import Plant
    from uqh_sitl.world.sensors import Sensors
    from uqh_sitl.model.vehicle import load_vehicle
    mission = [MissionItem(NAV_TAKEOFF, alt=10), MissionItem(NAV_WAYPOINT, 0, 0, 10),
               MissionItem(NAV_WAYPOINT, 100, 0, 10), MissionItem(NAV_WAYPOINT, 200, 0, 20),
               MissionItem(NAV_LAND, 200, 0, 0)]
    fs = FlightStack(mission=mission)
    plant, sensors = Plant(load_vehicle()), Sensors()
    fs.step(wire(sensors.measure(plant.s, 0.0)))
    fs.nav.set_mode(Mode.AUTO)
    fs.nav.arm()
    z_at = {}
    for k in range(1, 250 * 40):
        t = k * 4000 / 1e6
        plant.step(fs.step(wire(sensors.measure(plant.s, t))), t + 0.004)
        if 40 < plant.s[0] < 60:
            z_at.setdefault("leg1", plant.s[2])
        if plant.s[0] > 195:
            z_at.setdefault("leg2", plant.s[2])
            break
    assert abs(z_at["leg1"] - 10) < 0.5 and abs(z_at["leg2"] - 20) < 1.0


def test_goal_inside_a_safety_zone_is_passed_at_its_nearest_safe_point():
    # the goal (200, 0) is 3 m from the square: inside its 5 m zone, outside the obstacle
    scn = parse_scenario({"start": [0, 0], "path": [[0, 0], [200, 0]], "duration": 90,
                          "obstacles": [{"polygon": [[203, -10], [223, -10], [223, 10], [203, 10]]}]})
    res = run_scenario(scn)
    s = summarize(res)
    assert s["outcome"] == "goal_reached" and not s["collided"]
    assert any("inside an obstacle zone" in e for e in s["events"])
    last = res.rows[-1]
    assert last[3] < 0.2 and abs(last[1] - 198.0) < 1.0 and abs(last[2]) < 1.0   # landed at the zone edge
    assert s["min_clearance_m"] > 4.5


# -- multi-leg missions: corners, reversals, pockets, safe points, fences (issue 8) --------
def _fly(d, seed=0, params=None):
    """Fly a scenario dict -> (Scenario, RunResult, Verdict); res.reached: the mission
    items reported reached (ItemReached, 0-based), in order."""
    from autopilot.common.events import ItemReached
    from autopilot.flight import FlightStack
    from uqh_sitl.evaluation.judge import judge_run
    scn = parse_scenario(d)
    reached = []
    take = FlightStack.take_events

    def recording(self):
        evs = take(self)
        reached.extend(e.index for e in evs if isinstance(e, ItemReached))
        return evs
    FlightStack.take_events = recording
    try:
        res = run_scenario(scn, seed=seed, params=params)
    finally:
        FlightStack.take_events = take
    res.reached = reached
    return scn, res, judge_run(res)


def _reached(res):
    """Item numbers reported reached (1-based, as in 'Reached command #N')."""
    return [k + 1 for k in res.reached]


def test_square_mission_passes_every_corner_within_the_radius_without_loops():
    scn, res, v = _fly({"start": [0, 0], "path": [[0, 0], [80, 0], [80, 80], [0, 80], [0, 10]], "duration": 120})
    assert res.outcome == "goal_reached" and v.passed, v.reasons
    assert all(w.closest_m <= 1.5 for w in v.waypoints)          # within WPNAV_RADIUS (2 m), margin
    assert v.length_ratio <= 1.02 and v.time_ratio_kin <= 1.2
    # every waypoint reported reached, in order (items: take-off 1, speed 2, waypoints 3..7, land 8)
    wp = [k for k in _reached(res) if 3 <= k <= 7]
    assert wp == sorted(wp) and set(wp) == {3, 4, 5, 6, 7}
    # no loop: the flight stays within 2.5 m of the legs
    a = np.array([r[:3] for r in res.rows])
    assert np.max(np.abs(path_xtrack(scn.path, a[:, 1], a[:, 2]))) < 2.5


@pytest.mark.parametrize("seed,noisy", [(0, False), (3, True)])
def test_reversals_and_short_legs_are_flown_without_loops(seed, noisy):
    d = {"start": [0, 0], "path": [[0, 0], [60, 0], [20, 0], [20, 10], [30, 10], [30, -40]], "duration": 120}
    if noisy:
        d["noise"] = {"position": 0.2, "velocity": 0.2, "heading_deg": 2.0, "attitude_deg": 0.5, "rate_dps": 2.0}
        d["wind"] = {"mean": [2.0, -1.0], "gust_std": 1.0, "gust_tau": 2.0}
    scn, res, v = _fly(d, seed)
    assert res.outcome == "goal_reached" and v.all_waypoints_in_order and v.goal_reached, v.reasons
    assert max(w.closest_m for w in v.waypoints) <= 1.5
    assert v.time_ratio_kin <= 1.3 and v.length_ratio <= 1.1
    a = np.array([r[:3] for r in res.rows])
    assert np.max(np.abs(path_xtrack(scn.path, a[:, 1], a[:, 2]))) < 2.5


def test_an_obstacle_inside_a_corner_is_respected_through_the_turn():
    # a square 6.4 m from the corner, inside the turn: the waypoint is outside its zone,
    # but an arc at cruise would cut through the zone
    scn, res, v = _fly({"start": [0, 0], "path": [[0, 0], [100, 0], [100, 100]], "duration": 90,
                        "obstacles": [{"polygon": [[85, 4], [95, 4], [95, 14], [85, 14]]}]})
    assert res.outcome == "goal_reached" and v.passed, v.reasons
    assert v.waypoints[0].closest_m <= 1.5 and v.min_clearance_m >= 4.0


def test_a_waypoint_in_the_pocket_of_a_u_is_reached():
    # the hull of the U would cover the waypoint (inside its 5 m zone); its parts do not
    U = [[40, 20], [70, 20], [70, 45], [64, 45], [64, 26], [46, 26], [46, 45], [40, 45]]
    scn, res, v = _fly({"start": [0, 0], "path": [[0, 0], [55, 70], [55, 38], [120, 0]], "duration": 120,
                        "obstacles": [{"polygon": U}]})
    assert res.outcome == "goal_reached" and v.passed, v.reasons
    assert v.waypoints[1].closest_m <= 1.5 and not v.waypoints[1].in_zone


def test_a_goal_in_two_overlapping_zones_is_landed_on_at_their_nearest_exit():
    from uqh_sitl.evaluation.judge import Zones
    obstacles = [{"polygon": [[203, -10], [213, -10], [213, 10], [203, 10]]},
                 {"circle": {"center": [196, 9], "radius": 3}}]
    scn, res, v = _fly({"start": [0, 0], "path": [[0, 0], [200, 0]], "duration": 90, "obstacles": obstacles})
    target = Zones(scn.obstacles, 5.0).safe_point(200, 0)        # shapely: the exact nearest exit
    last = res.rows[-1]
    assert res.outcome == "goal_reached" and not res.collided
    assert last[3] < 0.2 and math.hypot(last[1] - target[0], last[2] - target[1]) < 1.0
    assert v.min_clearance_m >= 4.5


class _Loop:
    """The flight stack and the plant in lockstep (as uqh-sitl run), driven by hand."""

    def __init__(self, stack, plant, sensors):
        self.stack, self.plant, self.sensors, self.t = stack, plant, sensors, 0.0
        from autopilot.mavlink.simlink import wire
        self.wire = wire
        stack.step(wire(sensors.measure(plant.s, 0.0)))

    def run(self, seconds, until=None):
        xs, ys = [], []
        t_end = self.t + seconds
        while self.t < t_end:
            m = self.wire(self.sensors.measure(self.plant.s, self.t))
            self.plant.step(self.stack.step(m), self.t + 0.004)
            self.t += 0.004
            xs.append(self.plant.s[0])
            ys.append(self.plant.s[1])
            if until is not None and until(self.plant.s):
                break
        return xs, ys


def test_guided_target_inside_a_zone_is_flown_to_its_true_nearest_safe_point():
    from autopilot.common.geometry import Polygon
    from autopilot.common.modes import Mode
    from autopilot.flight import FlightStack
    from uqh_sitl.evaluation.judge import Zones
    from uqh_sitl.model.plant import Plant
    from uqh_sitl.world.sensors import Sensors
    from uqh_sitl.model.vehicle import load_vehicle
    sq = Polygon(((40, -10), (60, -10), (60, 10), (40, 10)))
    fs = FlightStack(obstacles=[sq])
    loop = _Loop(fs, Plant(load_vehicle()), Sensors())
    fs.nav.set_mode(Mode.GUIDED)
    assert fs.nav.arm() and fs.nav.takeoff(10)
    loop.run(8.0)
    assert fs.nav.goto(57, 12, 10)          # 2 m from the square's corner, inside its zone
    xs, ys = loop.run(30.0)
    target = Zones([sq], 5.0).safe_point(57, 12)     # shapely: the exact nearest safe point
    s = loop.plant.s
    assert math.hypot(s[0] - target[0], s[1] - target[1]) < 0.7
    assert min(sq.distance(x, y) for x, y in zip(xs, ys)) >= 4.5


def test_routes_stay_inside_an_inclusion_fence_by_its_margin():
    """An L-shaped inclusion fence: the leg from (90, 40) to (40, 90) crosses the missing
    quadrant; the route goes round the inner corner, FENCE_MARGIN (2 m) inside."""
    from autopilot.common.geometry import Polygon, point_in_polygon, polygon_boundary_distance
    from autopilot.common.mission import NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, MissionItem
    from autopilot.common.modes import Mode
    from autopilot.flight import FlightStack
    from uqh_sitl.model.plant import Plant
    from uqh_sitl.world.sensors import Sensors
    from uqh_sitl.model.vehicle import load_vehicle
    fence = Polygon(((0, 0), (100, 0), (100, 60), (60, 60), (60, 100), (0, 100)))
    mission = [MissionItem(NAV_TAKEOFF, alt=10), MissionItem(NAV_WAYPOINT, 90, 40, 10),
               MissionItem(NAV_WAYPOINT, 40, 90, 10), MissionItem(NAV_LAND, 40, 90, 0)]
    fs = FlightStack(mission=mission)
    fs.set_fence([], inclusion=[fence])
    loop = _Loop(fs, Plant(load_vehicle(), x=90, y=40), Sensors())
    fs.nav.set_mode(Mode.AUTO)
    assert fs.nav.arm()
    xs, ys = loop.run(60.0, until=lambda s: fs.nav.landed)
    assert fs.nav.landed and math.hypot(loop.plant.s[0] - 40, loop.plant.s[1] - 90) < 1.0
    for x, y in zip(xs, ys):
        assert point_in_polygon(x, y, fence.vertices) and polygon_boundary_distance(x, y, fence.vertices) >= 1.5


def test_detours_are_flown_once_each_no_engage_clear_cycles():
    """The issue's example: four waypoints, a square on leg 1, a circle on leg 2, a
    triangle near the corner, noisy and windy; each detour engaged once, every waypoint
    in order, no collision."""
    d = {"start": [0, 0], "path": [[0, 0], [120, 0], [120, 100], [0, 160]], "duration": 120,
         "obstacles": [{"polygon": [[50, -8], [66, -8], [66, 8], [50, 8]]},
                       {"circle": {"center": [122, 50], "radius": 8}},
                       {"polygon": [[100, 110], [112, 112], [104, 124]]}],
         "noise": {"position": 0.2, "velocity": 0.2, "heading_deg": 2.0, "attitude_deg": 0.5, "rate_dps": 2.0},
         "wind": {"mean": [0.0, 3.0], "gust_std": 1.0, "gust_tau": 2.0}}
    scn, res, v = _fly(d, seed=4)
    assert res.outcome == "goal_reached" and v.passed, v.reasons
    engaged = [e for _, e in res.events if e.startswith("avoidance engaged")]
    cleared = [e for _, e in res.events if e.startswith("avoidance cleared")]
    assert 2 <= len(engaged) <= 3 and len(cleared) == len(engaged)
    assert not any("re-planned" in e for e in cleared)


def _braking(params):
    """Speed and distance to go on the first approach to the reversal at (80, 0)."""
    scn, res, v = _fly({"start": [0, 0], "path": [[0, 0], [80, 0], [40, 0]], "duration": 60}, params=params)
    assert res.outcome == "goal_reached" and v.all_waypoints_in_order, v.reasons
    a = np.array([r[:7] for r in res.rows])
    i = int(np.argmax(a[:, 1]))
    return 80.0 - a[:i + 1, 1], a[:i + 1, 4], 80.0 - a[i, 1], v


def test_braking_to_a_stop_follows_the_ramp_with_the_feed_forward():
    """The whole vehicle braking to a stop: with the ramp's slope in the Setpoint the
    speed follows sqrt(v_stop^2 + 2 a (d - VEL_FF_LAG U - lead)) within 0.35 m/s from
    6 m to 1.5 m before it, and stops short of it (no overshoot); the P loop alone,
    braking on the same ramp, lags it by ~1 m/s there (docs/paper.md §8)."""
    from autopilot.guidance.path import STOP_LEAD_M, STOP_SPEED_MPS

    def worst(d, U):
        sel = (d >= 1.5) & (d <= 6.0)
        ramp = np.sqrt(STOP_SPEED_MPS ** 2 + 6.0 * np.maximum(d[sel] - 0.15 * U[sel] - STOP_LEAD_M, 0.0))
        return float(np.max(np.abs(U[sel] - ramp)))
    d, U, short, v = _braking(None)
    assert worst(d, U) <= 0.35 and 0.0 <= short <= 1.0 and v.time_ratio_kin <= 1.1
    p = Params()
    p.set("VEL_ACC_FF", 0.0)
    p.set("VEL_FF_LAG", 0.15)
    d0, U0, _, v0 = _braking(p)
    assert worst(d0, U0) > 0.6 and v0.time_ratio_kin > v.time_ratio_kin + 0.05
