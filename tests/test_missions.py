"""Random multi-leg missions (issue 8): the generator, the judge, and 50 seeded flights
against the issue's targets."""
import math
import multiprocessing as mp

import numpy as np
import pytest
from tools.examples import n_examples

from uqh_sitl.evaluation.judge import (Circle, Polygon, Zones, judge, kinematic_profile, obstacle_distance_m,
                            obstacle_geometry, profile_time_s, reference_route)
from uqh_sitl.missions.generate import (CORRIDOR_MIN_M, MARGIN_M, MERGED_MAX_M, generate_mission,
                               mission_to_dict, random_mission, fly_mission_summary)
from uqh_sitl.scenarios.scenario import parse_scenario
from shapely.geometry import Point

GEN_SEEDS = range(150)


@pytest.fixture(scope="module")
def generated():
    return [generate_mission(s) for s in GEN_SEEDS]


# ---------------------------------------------------------------------------- generator

def test_same_seed_same_mission_other_seed_other_mission():
    a, b, c = random_mission(11), random_mission(11), random_mission(12)
    assert mission_to_dict(a) == mission_to_dict(b)
    assert a.path != c.path


def test_noisy_variant_same_geometry_with_wind_and_noise():
    winds = []
    for seed in range(n_examples(20, fast=8)):
        q, n = random_mission(seed), random_mission(seed, noisy=True)
        winds.append(math.hypot(*n.wind_mean))
        assert q.path == n.path and q.obstacles == n.obstacles and q.start == n.start
        assert q.wind_mean == (0.0, 0.0) and q.gust_std == 0.0 and not q.noise
        assert math.hypot(*n.wind_mean) <= 4.0 + 1e-9 and 0.0 <= n.gust_std <= 1.5
        assert n.noise["position"] > 0 and n.noise["heading_deg"] > 0
    assert max(winds) > 2.0


@pytest.mark.slow        # a few hundred generated missions (~4 s): with the flights
def test_every_mission_is_a_valid_scenario(generated):
    for scn, _ in generated:
        again = parse_scenario(mission_to_dict(scn))
        assert again.path == scn.path and again.obstacles == scn.obstacles
        assert again.start == scn.start and again.duration == scn.duration


@pytest.mark.slow         # the 150 generated missions of the fixture: with the flights
def test_ranges_waypoints_legs_turns_obstacles(generated):
    legs, turns, n_wp, n_obs = [], [], set(), set()
    for scn, info in generated:
        p = np.asarray(scn.path)
        n_wp.add(len(p))
        n_obs.add(len(scn.obstacles))
        L = np.hypot(*np.diff(p, axis=0).T)
        legs.extend(L)
        d = np.diff(p, axis=0)
        for u, w in zip(d[:-1], d[1:]):
            turns.append(math.degrees(math.acos(np.clip(u @ w / np.linalg.norm(u) / np.linalg.norm(w), -1, 1))))
        assert math.dist(scn.start, scn.path[0]) <= 1.0
        for i in range(len(p)):
            for j in range(i + 1, len(p)):
                assert math.dist(p[i], p[j]) >= 5.0
    assert n_wp == {3, 4, 5, 6}
    assert min(n_obs) == 2 and max(n_obs) == 8
    assert 10.0 <= min(legs) < 12.0 and 140.0 < max(legs) <= 150.0
    assert sum(L < 25 for L in legs) > 0.1 * len(legs)             # short legs
    assert sum(t > 179.999 for t in turns) >= 10                    # exact reversals
    assert sum(t < 1e-3 for t in turns) >= 5                        # straight on
    assert sum(60 < t < 150 for t in turns) > 0.3 * len(turns)


@pytest.mark.slow         # the 150 generated missions of the fixture: with the flights
def test_obstacle_kinds_and_placements(generated):
    kinds, wheres = set(), set()
    concave = 0
    for scn, info in generated:
        assert len(info.placements) == len(scn.obstacles)
        for (where, kind), o in zip(info.placements, scn.obstacles):
            kinds.add(kind)
            wheres.add(where)
            g = obstacle_geometry(o)
            if isinstance(o, Polygon) and g.convex_hull.area > g.area * 1.05:
                concave += 1
                assert kind in ("L", "U")
            if kind == "rect":
                xs = {round(v[0], 9) for v in o.vertices}
                assert len(xs) == 2                                  # axis-aligned
    assert kinds == {"rect", "rect_rot", "circle", "triangle", "L", "U"}
    assert wheres == {"leg", "corner", "between"}
    assert concave >= 50


@pytest.mark.slow         # the 150 generated missions of the fixture: with the flights
def test_obstacles_never_contain_a_waypoint_and_keep_the_start_clear(generated):
    in_zone = 0
    for scn, info in generated:
        zones = Zones(scn.obstacles, MARGIN_M)
        assert not zones.inside(*scn.start)
        for p in scn.path:
            d = min(float(obstacle_distance_m(o, [p[0]], [p[1]])[0]) for o in scn.obstacles)
            assert d >= 0.5 - 1e-9
            in_zone += zones.inside(*p)
        # corner obstacles are near a waypoint
        for (where, _), o in zip(info.placements, scn.obstacles):
            if where == "corner":
                assert min(obstacle_distance_m(o, *np.transpose(scn.path[1:]))) <= 8.0 + 1e-9
        # no corridor of ambiguous width between two obstacles
        gs = [obstacle_geometry(o) for o in scn.obstacles]
        for i in range(len(gs)):
            for j in range(i + 1, len(gs)):
                d = gs[i].distance(gs[j])
                assert d <= MERGED_MAX_M or d >= CORRIDOR_MIN_M
    assert in_zone >= 30          # waypoints inside a safety zone are part of the set


@pytest.mark.slow
def test_every_mission_is_solvable_and_its_duration_generous(generated):
    for scn, info in generated:
        ref = reference_route(scn)
        assert ref.route is not None and ref.length_m == pytest.approx(info.ref_length_m)
        assert scn.duration == pytest.approx(3 * ref.length_m / scn.speed + 60.0)
    for _, info in generated:     # every mission redraw is counted with its reason
        assert sum(c for why, c in info.rejected.items() if why.startswith("mission:")) == info.mission_draws - 1
    assert sum(info.mission_draws > 1 for _, info in generated) > 0


# ------------------------------------------------------------------------------- judge
# A hand-made mission: legs East, North, West; a square on the first leg, a circle 3 m
# from the second waypoint (which is inside its 8 m zone: its safe point is (100, 58)).

SCN = parse_scenario({
    "start": [0, 0], "path": [[0, 0], [100, 0], [100, 60], [20, 60]], "speed": 10,
    "obstacles": [{"polygon": [[45, -5], [55, -5], [55, 5], [45, 5]]},
                  {"circle": {"center": [100, 66], "radius": 3}}]})


def dense(route, ds=0.04):
    r = np.asarray(route, dtype=float)
    out = [r[0]]
    for a, b in zip(r[:-1], r[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / ds)))
        out.extend(a + (b - a) * k / n for k in range(1, n + 1))
    return np.array(out)


def along(route, s):
    """Points at arc lengths s of a polyline."""
    r = np.asarray(route, dtype=float)
    cum = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(r, axis=0).T))])
    return np.stack([np.interp(s, cum, r[:, 0]), np.interp(s, cum, r[:, 1])], axis=1)


def fly_route(pts, speed=10.0, dt=0.004):
    """Samples every dt of a constant-speed flight along a polyline, after 1 s at rest."""
    r = np.asarray(pts, dtype=float)
    L = np.hypot(*np.diff(r, axis=0).T).sum()
    s = np.concatenate([np.zeros(250), np.arange(0, L, speed * dt), [L]])
    p = along(r, s)
    return p[:, 0], p[:, 1], (np.arange(len(s)) + 1) * dt


def concat(*legs):
    out = list(legs[0])
    for leg in legs[1:]:
        out.extend(leg[1:])
    return out


def test_the_reference_route_itself_passes():
    ref = reference_route(SCN)
    assert ref.in_zone == [False, True, False]
    assert ref.targets[2] == pytest.approx((100.0, 58.0), abs=0.25)   # on the 32-gon of the 8 m zone
    # flown at the kinematic reference's own speed profile: time ratio 1
    s, v = kinematic_profile(ref.route, 10.0, 3.0, waypoint_vertex=ref.waypoint_vertex)
    dt = np.diff(s) * 2 / np.maximum(v[:-1] + v[1:], 1e-12)
    t_s = np.concatenate([[0], np.cumsum(dt)])
    t = np.arange(0, t_s[-1], 0.004)
    p = along(ref.route, np.interp(t, t_s, s))
    hold = 250
    xs = np.concatenate([np.full(hold, p[0, 0]), p[:, 0]])
    ys = np.concatenate([np.full(hold, p[0, 1]), p[:, 1]])
    v = judge(SCN, xs, ys, t=(np.arange(len(xs)) + 1) * 0.004)
    assert v.passed, v.reasons
    assert not v.collided and v.all_waypoints_in_order and v.goal_reached
    assert v.min_clearance_m > 4.9
    assert v.length_ratio == pytest.approx(1.0, abs=2e-3)
    assert v.time_ratio_kin == pytest.approx(1.0, abs=0.02)
    assert v.time_ratio_pure > 1.0          # the kinematic reference is the slower one
    assert [w.passed_t_s is not None for w in v.waypoints] == [True, True]


def test_a_trajectory_through_an_obstacle_fails():
    xs, ys, t = fly_route(SCN.path)          # the mission legs cross the square
    v = judge(SCN, xs, ys, t=t)
    assert v.collided and not v.passed
    assert v.min_clearance_m == 0.0 and v.clearance_m[0] == 0.0
    assert any(r.startswith("collision") for r in v.reasons)
    assert v.collision_t_s == pytest.approx(1.0 + 45 / 10 - 0.2 / 10, abs=0.02)


def test_passing_too_close_without_touching_fails_on_clearance():
    z = Zones(SCN.obstacles, 2.0)            # a route around 2 m zones: 2 m clearance
    route = concat(z.shortest_path((0, 0), (100, 0)), [(100, 0), (100, 58)], [(100, 58), (20, 60)])
    xs, ys, t = fly_route(route)
    v = judge(SCN, xs, ys, t=t)
    assert not v.collided and not v.passed
    assert 1.9 < v.min_clearance_m < 2.1
    assert v.reasons == [f"clearance {v.min_clearance_m:.2f} m < 3 m"]


def _around(*pts):
    z = Zones(SCN.obstacles, MARGIN_M)
    return concat(*[z.shortest_path(a, b) for a, b in zip(pts[:-1], pts[1:])])


def test_skipping_a_waypoint_fails():
    route = _around((0, 0), (100, 58), (20, 60))          # waypoint 1 (100, 0) skipped
    xs, ys, t = fly_route(route)
    v = judge(SCN, xs, ys, t=t)
    assert not v.collided and v.min_clearance_m > 4.9 and v.goal_reached
    assert not v.all_waypoints_in_order and v.n_passed_in_order == 0
    assert not v.passed and v.reasons[0].startswith("waypoint 1 not passed")


def test_visiting_out_of_order_fails():
    route = _around((0, 0), (100, 58), (100, 0), (20, 60))   # waypoint 2 before 1
    xs, ys, t = fly_route(route)
    v = judge(SCN, xs, ys, t=t)
    assert not v.collided and v.min_clearance_m > 4.9
    assert v.waypoints[0].passed_t_s is not None and v.waypoints[1].passed_t_s is None
    assert v.waypoints[1].closest_m < 0.3              # it was there, only too early
    assert not v.passed and v.reasons[0].startswith("waypoint 2 not passed")


def test_doubling_the_length_fails_on_length_and_time():
    ref = reference_route(SCN)
    L = ref.length_m
    first = _around((0, 0), (100, 0))
    l1 = sum(math.dist(a, b) for a, b in zip(first[:-1], first[1:]))
    back = list(reversed(first))
    m = math.ceil(L / (2 * l1))                 # out and back m times before going on
    route = concat(*([first, back] * m), ref.route)
    xs, ys, t = fly_route(route)
    v = judge(SCN, xs, ys, t=t)
    assert v.all_waypoints_in_order and v.goal_reached and not v.collided
    assert v.length_ratio >= 2.0
    assert v.time_ratio_kin > 1.3
    assert not v.passed
    assert any(r.startswith("length ratio") for r in v.reasons)
    assert any(r.startswith("time ratio") for r in v.reasons)


def test_stopping_short_of_the_goal_fails():
    ref = reference_route(SCN)
    r = dense(ref.route)
    r = r[: int(0.8 * len(r))]
    v = judge(SCN, r[:, 0], r[:, 1])
    assert v.all_waypoints_in_order and not v.goal_reached and not v.passed
    assert v.arrival_t_s is None and v.time_ratio_kin is None


def test_move_start_waits_for_the_climb_when_heights_are_given():
    xs, ys, t = fly_route(reference_route(SCN).route)
    zs = np.minimum(t * 2.5, 10.0)
    drift = np.where(t < 1.0, 0.6 * t, 0.6)          # a 0.6 m/s drift while climbing
    v0 = judge(SCN, xs + drift, ys, t=t)
    v1 = judge(SCN, xs + drift, ys, zs=zs, t=t)
    assert v0.move_t_s < 0.2 and v1.move_t_s >= 9.0 / 2.5


def test_shortest_path_around_a_square_is_the_tangent_arc_route():
    z = Zones([Polygon(((-5, -5), (5, -5), (5, 5), (-5, 5)))], 5.0)
    p = z.shortest_path((-20, 0), (20, 0))
    L = sum(math.dist(a, b) for a, b in zip(p[:-1], p[1:]))
    # two 15 m tangents, two 5 m arcs of pi/2 + atan(1/3) - acos(5 / sqrt(250)), the 10 m top
    exact = 2 * (15 + 5 * (math.pi / 2 + math.atan2(5, 15) - math.acos(5 / math.hypot(15, 5)))) + 10
    assert L == pytest.approx(exact, abs=0.05) and L <= exact + 1e-9
    sq = obstacle_geometry(Polygon(((-5, -5), (5, -5), (5, 5), (-5, 5))))
    assert min(sq.distance(Point(q)) for q in dense(p, 0.5)) > 4.97
    assert z.shortest_path((-20, 20), (20, 20)) == [(-20, 20), (20, 20)]     # clear line


def test_walled_in_target_has_no_reference():
    ring = [Circle((200 + 25 * math.cos(a), 25 * math.sin(a)), 6.0)
            for a in np.linspace(0, 2 * math.pi, 13)[:-1]]
    z = Zones(ring, 5.0)
    assert z.shortest_path((0, 0), (200, 0)) is None


def test_kinematic_profile_straight_reversal_and_corner():
    s, v = kinematic_profile([(0, 0), (100, 0)], 10.0, 3.0)
    assert profile_time_s(s, v) == pytest.approx(100 / 10 + 10 / 3, abs=0.01)
    s, v = kinematic_profile([(0, 0), (50, 0), (0, 0)], 10.0, 3.0, waypoint_vertex=[True, True, True])
    assert v[np.argmin(np.abs(s - 50))] == pytest.approx(0.0, abs=0.6)
    assert profile_time_s(s, v) == pytest.approx(2 * (2 * 10 / 3 + (50 - 2 * 100 / 6) / 10), abs=0.02)
    s, v = kinematic_profile([(0, 0), (100, 0), (100, 100)], 10.0, 3.0, bank_deg=35.0,
                             wp_radius_m=2.0, waypoint_vertex=[True, True, True])
    R = 2.0 / (1 / math.cos(math.pi / 4) - 1)
    assert v[np.argmin(np.abs(s - 100))] == pytest.approx(math.sqrt(9.81 * math.tan(math.radians(35)) * R), abs=0.01)


# ----------------------------------------------------------------- 50 seeded flights

CI_SEEDS = range(50)            # even seeds noise-free, odd seeds noisy


@pytest.fixture(scope="module")
def flown():
    jobs = [(s, s % 2 == 1) for s in CI_SEEDS]
    with mp.get_context("fork").Pool(2) as pool:
        return pool.map(fly_mission_summary, jobs, chunksize=1)


def _bad(rows, pred):
    return [f"{r['name']} ({'; '.join(r['reasons']) or r['outcome']})" for r in rows if pred(r)]


@pytest.mark.slow
@pytest.mark.missions
def test_missions_no_collision(flown):
    assert _bad(flown, lambda r: r["collided"]) == []


@pytest.mark.slow
@pytest.mark.missions
def test_missions_every_waypoint_in_order_and_goal(flown):
    assert _bad(flown, lambda r: not (r["all_waypoints_in_order"] and r["goal_reached"])) == []


@pytest.mark.slow
@pytest.mark.missions
def test_missions_clearance(flown):
    assert _bad(flown, lambda r: r["min_clearance_m"] < 3.0) == []
    assert sum(r["min_clearance_m"] >= 4.0 for r in flown) >= math.ceil(0.95 * len(flown))


def _complete(r):
    return r["all_waypoints_in_order"] and r["goal_reached"]


@pytest.mark.slow
@pytest.mark.missions
def test_missions_length_ratio(flown):
    # a mission that skipped a waypoint meets no length bound (it is short for the wrong reason)
    lr = [r["length_ratio"] if _complete(r) and r["length_ratio"] is not None else math.inf for r in flown]
    assert _bad(flown, lambda r: not _complete(r) or r["length_ratio"] is None or r["length_ratio"] > 1.4) == []
    assert sum(x <= 1.25 for x in lr) >= math.ceil(0.95 * len(flown))


@pytest.mark.slow
@pytest.mark.missions
def test_missions_time_ratio(flown):
    assert _bad(flown, lambda r: not _complete(r) or r["time_ratio_kin"] is None or r["time_ratio_kin"] > 1.3) == []


@pytest.mark.flight          # a whole flight: the flight tier
def test_judge_agrees_with_the_simulators_world_on_a_real_flight():
    """Two independent clearance computations (shapely here, numpy in uqh_sitl.world.obstacles)
    on the paper's scenario 2, which the autopilot flies well."""
    from uqh_sitl.evaluation.judge import judge_run
    from uqh_sitl.runner.run import run_scenario
    from uqh_sitl.scenarios.scenario import load_scenario
    from uqh_sitl.world.obstacles import World
    scn = load_scenario("paper-2")
    res = run_scenario(scn)
    v = judge_run(res)
    world = World(scn.obstacles).clearance(res.xs, res.ys)
    assert v.min_clearance_m == pytest.approx(float(world.min()), abs=1e-6)
    assert v.waypoints == [] and v.all_waypoints_in_order and v.goal_reached and not v.collided
    assert v.move_t_s == pytest.approx(res.move_t, abs=0.2)
    assert 1.0 <= v.length_ratio < 1.1 and v.time_ratio_kin < 1.1
