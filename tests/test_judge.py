"""The judge of issue 13 (uqh_sitl/evaluation/judge.py) on synthetic trajectories: ground contacts
seen from the trajectory whatever the run says, waypoint altitudes, per-leg speed, tilt,
the per-leg kinematic reference, closed passages; and the harder mission family."""
import functools
import math
from types import SimpleNamespace

import numpy as np
import pytest

from uqh_sitl.evaluation.judge import (FlightState, Polygon, Zones, judge, judge_run, kinematic_profile, leg_segment_speeds,
                            obstacle_distance_m, profile_time_s, reference_route)
from uqh_sitl.missions.generate import (AVD_GAP_M, HARD_NEAR_M, MARGIN_M, generate_mission, judge_bounds, mission_to_dict,
                               random_mission)
from uqh_sitl.scenarios.scenario import parse_scenario

DT = 0.004


def scenario(path, alt=10.0, speed=10.0, obstacles=()):
    return parse_scenario({"start": list(path[0] if not isinstance(path[0], dict) else path[0]["xy"]),
                           "path": path, "altitude": alt, "speed": speed, "obstacles": list(obstacles)})


def flight(legs, alt=10.0, climb_s=4.0, land=True, hold_s=1.0):
    """t, x, y, z of a flight: climb on the spot to alt, then each (end_xy, speed, z_end)
    leg in a straight line at its speed (height linear along the leg), then a 0.5 m/s
    landing at the end."""
    x0, y0 = legs[0][0]
    t, X, Y, Z = [], [], [], []

    def add(x, y, z):
        t.append((len(t) + 1) * DT)
        X.append(x)
        Y.append(y)
        Z.append(z)
    for k in range(int(hold_s / DT)):
        add(x0, y0, 0.0)
    for k in range(int(climb_s / DT)):
        add(x0, y0, alt * (k + 1) * DT / climb_s)
    x, y, z = x0, y0, alt
    for (bx, by), v, bz in legs[1:]:
        L = math.hypot(bx - x, by - y)
        n = max(1, int(round(L / (v * DT))))
        for k in range(1, n + 1):
            add(x + (bx - x) * k / n, y + (by - y) * k / n, z + (bz - z) * k / n)
        x, y, z = bx, by, bz
    if land:
        while z > 0.0:
            z = max(z - 0.5 * DT, 0.0)
            add(x, y, z)
        for k in range(int(1.0 / DT)):
            add(x, y, 0.0)
    return np.array(t), np.array(X), np.array(Y), np.array(Z)


STRAIGHT = [(0.0, 0.0), (50.0, 0.0), (100.0, 0.0)]
LEGS = [((0.0, 0.0), 0, 10.0), ((50.0, 0.0), 10.0, 10.0), ((100.0, 0.0), 10.0, 10.0)]


def test_a_clean_flight_passes_and_its_landing_is_no_impact():
    t, x, y, z = flight(LEGS)
    v = judge(scenario([list(p) for p in STRAIGHT]), x, y, zs=z, t=t)
    assert v.passed, v.reasons
    assert len(v.ground_contacts) == 1 and v.ground_contacts[0].final_landing
    assert not v.ground_contacts[0].hard and not v.ground_impact
    assert v.ground_contacts[0].down_mps == pytest.approx(0.5, abs=0.01)


def test_a_flight_left_hovering_at_the_goal_fails_and_so_does_no_path_when_a_route_exists():
    """Multi seed 100 reached its goal's safe point, then its LAND found no path, it
    switched to LOITER and hovered until the end: judged as passed before."""
    t, x, y, z = flight(LEGS, land=False)
    scn = scenario([list(p) for p in STRAIGHT])
    v = judge(scn, x, y, zs=z, t=t)
    assert not v.passed and any("not landed at the end" in r for r in v.reasons), v.reasons
    t, x, y, z = flight(LEGS)
    v = judge(scn, x, y, zs=z, t=t, outcome="no_path")
    assert not v.passed and v.reasons == ["outcome no_path although a route exists"]
    assert judge(scn, x, y, zs=z, t=t, outcome="goal_reached").passed


def fly3d(pts):
    """t, x, y, z every DT through (x, y, z, seconds to get there from the previous point)."""
    t, out = [], []
    for (x0, y0, z0, _), (x1, y1, z1, T) in zip(pts[:-1], pts[1:]):
        n = max(1, int(round(T / DT)))
        for k in range(1, n + 1):
            f = k / n
            out.append((x0 + (x1 - x0) * f, y0 + (y1 - y0) * f, z0 + (z1 - z0) * f))
    t = (np.arange(len(out)) + 1) * DT
    a = np.array(out)
    return t, a[:, 0], a[:, 1], a[:, 2]


def test_a_dive_into_the_ground_that_then_reaches_the_goal_fails():
    # as the simulator did: the vehicle hits the ground at 20 m/s, is put at rest, flies on
    pts = [(0, 0, 0, 0), (0, 0, 0, 1), (0, 0, 10, 4), (20, 0, 10, 2),
           (25, 0, 0, 0.5),                       # 10 m down in 0.5 s: 20 m/s
           (25, 0, 0, 1.0), (25, 0, 10, 4), (50, 0, 10, 2.5), (100, 0, 10, 5), (100, 0, 0, 20), (100, 0, 0, 1)]
    t, x, y, z = fly3d(pts)
    scn = scenario([list(p) for p in STRAIGHT])
    v = judge(scn, x, y, zs=z, t=t, outcome="goal_reached")
    assert v.goal_reached and v.all_waypoints_in_order      # what the old judge saw
    assert not v.passed and v.ground_impact
    c = [g for g in v.ground_contacts if not g.final_landing]
    assert len(c) == 1 and c[0].down_mps == pytest.approx(20.0, rel=0.02) and c[0].hard
    assert c[0].xy == pytest.approx((25.0, 0.0), abs=0.1) and c[0].t_s == pytest.approx(7.5, abs=0.01)
    assert any(r.startswith("ground contact at t=7.5 s (25, 0)") and "not the final landing" in r
               and "20.0 m/s down" in r for r in v.reasons), v.reasons
    assert [g.final_landing for g in v.ground_contacts] == [False, True]
    # the same flight without the dive passes
    t, x, y, z = fly3d(pts[:4] + [(25, 0, 10, 0.5), (25, 0, 10, 1.0)] + pts[6:])
    assert judge(scn, x, y, zs=z, t=t).passed


def test_a_gentle_touch_down_away_from_the_goal_fails_too():
    pts = [(0, 0, 0, 0), (0, 0, 0, 1), (0, 0, 10, 4), (20, 0, 10, 2), (20, 0, 0, 20), (20, 0, 0, 1),
           (20, 0, 10, 4), (50, 0, 10, 3), (100, 0, 10, 5), (100, 0, 0, 20), (100, 0, 0, 1)]
    t, x, y, z = fly3d(pts)
    v = judge(scenario([list(p) for p in STRAIGHT]), x, y, zs=z, t=t)
    assert not v.passed and v.ground_impact
    assert [(g.hard, g.final_landing) for g in v.ground_contacts] == [(False, False), (False, True)]
    assert "not the final landing" in v.reasons[0] and "0.5 m/s down" in v.reasons[0]


def test_a_hard_landing_at_the_goal_fails():
    t, x, y, z = flight(LEGS, land=False)
    n = int(10.0 / 3.0 / DT)                       # 3 m/s down
    t2 = t[-1] + DT * np.arange(1, n + 251)
    z2 = np.maximum(10.0 - 3.0 * (t2 - t[-1]), 0.0)
    t, x, y, z = (np.concatenate([a, b]) for a, b in ((t, t2), (x, np.full(len(t2), x[-1])),
                                                      (y, np.full(len(t2), y[-1])), (z, z2)))
    v = judge(scenario([list(p) for p in STRAIGHT]), x, y, zs=z, t=t)
    assert not v.passed and v.ground_contacts[-1].final_landing and v.ground_contacts[-1].hard
    assert any(r.startswith("hard landing") and "3.0 m/s down" in r for r in v.reasons)


def test_the_runs_outcome_can_fail_a_flight_never_pass_one():
    t, x, y, z = flight(LEGS)
    scn = scenario([list(p) for p in STRAIGHT])
    assert judge(scn, x, y, zs=z, t=t, outcome="goal_reached").passed
    for o in ("crash", "collision"):
        v = judge(scn, x, y, zs=z, t=t, outcome=o)
        assert not v.passed and v.reasons == [f"outcome {o}"]


def test_judge_run_takes_the_rows_of_a_run():
    """judge_run on a RunResult-like object: the state from its rows (report.COLUMNS), the
    heights interpolated to the positions; a 20 m/s dive in the rows fails."""
    t, x, y, z = flight(LEGS)
    scn = scenario([list(p) for p in STRAIGHT])
    i0 = np.nonzero(x > 20.0)[0][0]
    z = z.copy()
    n = int(0.5 / DT)
    z[i0:i0 + n] = np.linspace(10.0, 0.0, n)
    z[i0 + n:i0 + n + 1000] = np.linspace(0.0, 10.0, 1000)
    vz = np.gradient(z, t)
    vx, vy = np.gradient(x, t), np.gradient(y, t)
    rows = [(t[k], x[k], y[k], z[k], vx[k], vy[k], vz[k], 0.0, 0.0, 0.0, 0.0, 0.0, "AUTO", 0, 0, 0, 0)
            for k in range(4, len(t), 5)]             # 50 Hz
    res = SimpleNamespace(scenario=scn, xs=list(x), ys=list(y), rows=rows, outcome="goal_reached",
                          wp_radius_m=2.0, margin_m=5.0, accel_mps2=3.0, angle_max_deg=35.0, gap_m=4.0)
    v = judge_run(res)
    assert not v.passed and v.ground_impact
    assert [round(g.down_mps) for g in v.ground_contacts if not g.final_landing] == [20]
    rows_ok = [(r[0], r[1], r[2], max(r[3], 10.0) if 2.0 < r[0] < t[i0 + n + 1000] else r[3], *r[4:6], 0.0, *r[7:])
               for r in rows]
    res.rows = rows_ok
    assert not judge_run(res).ground_impact


SPEED_PATH = [{"xy": [0, 0], "speed": 5}, {"xy": [60, 0], "speed": 5}, {"xy": [60, 60], "speed": 8}]


@pytest.mark.parametrize("over, ok", [(1.2, False), (0.9, True)])
def test_overspeed_on_the_slower_leg(over, ok):
    # leg 1 asks 5 m/s, leg 2 8 m/s: 5 + 1.2 is below 8 + 1, only the leg's own speed fails it
    scn = scenario(SPEED_PATH)
    t, x, y, z = flight([((0, 0), 0, 10.0), ((60, 0), 5.0 + over, 10.0), ((60, 60), 8.0, 10.0)])
    v = judge(scn, x, y, zs=z, t=t)
    assert v.max_speed_excess_mps == pytest.approx(over, abs=0.01)
    assert v.passed is ok, v.reasons
    if not ok:
        assert v.reasons == [f"horizontal speed {5 + over:.1f} m/s > leg 1's 5 + 1 m/s at t={v.speed_excess_t_s:.1f} s"]


def test_the_next_legs_speed_holds_from_the_waypoints_pass():
    # 8 m/s on leg 2 is fine, still 8 m/s when leg 3 (5 m/s) is next is not
    scn = scenario([{"xy": [0, 0], "speed": 8}, {"xy": [60, 0], "speed": 8}, {"xy": [60, 60], "speed": 5}])
    t, x, y, z = flight([((0, 0), 0, 10.0), ((60, 0), 8.0, 10.0), ((60, 60), 5.0, 10.0)])
    v = judge(scn, x, y, zs=z, t=t)
    assert not v.passed and "> leg 2's 5 + 1 m/s" in v.reasons[0]
    assert 6.0 - 2.0 / 8.0 < v.speed_excess_t_s - 5.0 < 7.6 / 8.0 + 7.0  # at the pass, 2 m before (60, 0)


@pytest.mark.parametrize("below, ok", [(1.2, False), (0.8, True)])
def test_a_waypoint_passed_below_its_altitude(below, ok):
    scn = scenario([{"xy": [0, 0], "alt": 10}, {"xy": [50, 0], "alt": 20}, {"xy": [100, 0], "alt": 15}])
    t, x, y, z = flight([((0, 0), 0, 10.0), ((50, 0), 10.0, 20.0 - below), ((100, 0), 10.0, 15.0)])
    v = judge(scn, x, y, zs=z, t=t)
    assert v.passed is ok, v.reasons
    if ok:
        assert v.max_alt_error_m == pytest.approx(below, abs=0.2)
    else:
        w = v.waypoints[0]
        assert w.passed_t_s is None and w.alt_error_m == pytest.approx(-below, abs=0.05)
        assert v.reasons[0] == "waypoint 1 passed 1.2 m below its altitude 20 m (tolerance 1 m)"
    # without heights the altitude is not judged
    assert judge(scn, x, y, t=t).passed


@pytest.mark.parametrize("deg, ok", [(36.0, False), (34.0, True)])
def test_tilt_against_angle_max(deg, ok):
    t, x, y, z = flight(LEGS)
    st = FlightState.from_positions(t, x, y, z)
    st.roll = np.where((t > 6.0) & (t < 6.5), math.radians(deg), 0.0)
    st.pitch = np.zeros_like(t)
    v = judge(scenario([list(p) for p in STRAIGHT]), x, y, zs=z, t=t, state=st, angle_max_deg=35.0)
    assert v.max_tilt_deg == pytest.approx(deg, abs=1e-6)
    assert v.passed is ok, v.reasons


def test_per_leg_kinematic_profile_against_a_hand_computation():
    # 10 m/s then 5 m/s, 3 m/s^2: 0->10 in 10/3 s (16.67 m), brake 10->5 in 5/3 s (12.5 m)
    # before s = 100, 70.83 m at 10; 95.83 m at 5, brake 5->0 in 5/3 s (4.17 m)
    s, v = kinematic_profile([(0, 0), (100, 0), (200, 0)], 10.0, 3.0, waypoint_vertex=[True, True, True],
                             seg_speeds_mps=[10.0, 5.0])
    hand = 10 / 3 + (100 - 100 / 6 - 12.5) / 10 + 5 / 3 + (100 - 25 / 6) / 5 + 5 / 3
    assert profile_time_s(s, v) == pytest.approx(hand, abs=0.01)
    assert v[np.argmin(np.abs(s - 100))] == pytest.approx(5.0, abs=1e-9)
    # a single speed is the old profile
    s1, v1 = kinematic_profile([(0, 0), (100, 0)], 10.0, 3.0)
    s2, v2 = kinematic_profile([(0, 0), (100, 0)], 10.0, 3.0, seg_speeds_mps=[10.0])
    assert np.array_equal(v1, v2)


def test_leg_speeds_slowed_where_the_climb_cannot_keep_up():
    scn = scenario([{"xy": [0, 0], "alt": 10, "speed": 10}, {"xy": [100, 0], "alt": 10, "speed": 10},
                    {"xy": [200, 0], "alt": 30, "speed": 15}, {"xy": [300, 0], "alt": 5, "speed": 15}])
    ref = reference_route(scn)
    # leg 2: 20 m up in 100 m at 2.5 m/s: 12.5 m/s; leg 3: 25 m down at 1.5 m/s: 6 m/s
    assert leg_segment_speeds(ref, scn, 2.5, 1.5) == pytest.approx([10.0, 12.5, 6.0])
    assert leg_segment_speeds(ref, scn) == pytest.approx([10.0, 15.0, 15.0])
    t, x, y, z = flight([((0, 0), 0, 10.0), ((100, 0), 10.0, 10.0), ((200, 0), 12.5, 30.0), ((300, 0), 6.0, 5.0)])
    v = judge(scn, x, y, zs=z, t=t, climb_mps=2.5, descent_mps=1.5, max_time_ratio=1.5)
    assert v.ref_time_pure_s == pytest.approx(100 / 10 + 100 / 12.5 + 100 / 6.0)
    assert v.passed, v.reasons


def _pair(gap):
    """Two 40 x 4 m walls along x, their 5 m zones gap m apart, across the line y = 0."""
    h = MARGIN_M + gap / 2
    return [Polygon(((-20, h), (20, h), (20, h + 4), (-20, h + 4))),
            Polygon(((-20, -h - 4), (20, -h - 4), (20, -h), (-20, -h)))]


def test_passages_narrower_than_avd_gap_are_closed_in_the_reference():
    for gap, closed in ((3.0, True), (6.0, False)):
        z = Zones(_pair(gap), MARGIN_M, AVD_GAP_M)
        p = z.shortest_path((-40, 0), (40, 0))
        assert (len(p) > 2) is closed, (gap, p)
        assert (len(z.bridges) == 1) is closed
        assert Zones(_pair(gap), MARGIN_M).shortest_path((-40, 0), (40, 0)) == [(-40, 0), (40, 0)]


# ------------------------------------------------------------------ the harder family

@functools.cache
def hard_missions():
    """20 missions of the hard family (1 s of generation: made when a test asks, once)."""
    return [generate_mission(s, family="hard") for s in range(20)]


def test_hard_family_ranges():
    n_wp, alts, steps, speeds, turns, walls, near = set(), [], [], [], [], 0, 0
    for scn, info in hard_missions():
        n_wp.add(len(scn.path))
        a = [scn.waypoint_alt(i) for i in range(len(scn.path))]
        alts += a
        steps += list(np.diff(a))
        speeds += [scn.waypoint_speed(i) for i in range(1, len(scn.path))]
        turns += info.turns_deg
        assert scn.altitude == a[0] and scn.speed == scn.waypoint_speed(1)
        for (where, kind), o in zip(info.placements, scn.obstacles):
            if kind == "wall":
                e = np.hypot(*np.diff(np.asarray(o.vertices + o.vertices[:1]), axis=0).T)
                assert 40 - 1e-6 <= e.max() <= 120 + 1e-6 and 0.5 - 1e-6 <= e.min() <= 3 + 1e-6
                walls += 1
            if where == "near":      # 7 m from its waypoint (others may be nearer)
                d = [float(obstacle_distance_m(o, [p[0]], [p[1]])[0]) for p in scn.path[1:]]
                assert min(abs(x - HARD_NEAR_M) for x in d) < 0.01
                near += 1
        for p in scn.path:
            assert min(float(obstacle_distance_m(o, [p[0]], [p[1]])[0]) for o in scn.obstacles) >= 0.5
    assert min(n_wp) >= 6 and max(n_wp) <= 12 and len(n_wp) >= 4
    assert min(alts) >= 5 and max(alts) <= 30 and max(alts) - min(alts) > 20
    assert max(np.abs(steps)) <= 25 and max(np.abs(steps)) > 15 and 0.0 in steps
    assert min(speeds) >= 3 and max(speeds) <= 15 and max(speeds) - min(speeds) > 8
    assert max(turns) == pytest.approx(180.0) and walls >= 20 and near >= 20
    gaps = [g for _, info in hard_missions() for g in info.passage_gaps_m]
    assert gaps and all(2.0 <= g <= 3.25 or 5.0 <= g <= 10.0 for g in gaps)
    assert min(gaps) < AVD_GAP_M < max(gaps)            # closed and open passages both drawn


def test_hard_family_solvable_valid_and_same_geometry_in_both_variants():
    for (scn, info), s in zip(hard_missions(), range(20)):
        if s < 6:          # the generator checked them all; the visibility graph is slow
            ref = reference_route(scn, MARGIN_M, Zones(scn.obstacles, MARGIN_M, AVD_GAP_M))
            assert ref.route is not None and ref.length_m == pytest.approx(info.ref_length_m)
        again = parse_scenario(mission_to_dict(scn))
        assert again.path == scn.path and again.path_alt == scn.path_alt and again.path_speed == scn.path_speed
        assert again.obstacles == scn.obstacles and again.altitude == scn.altitude
        if s < 3:
            nz = random_mission(s, True, "hard")
            assert (nz.path, nz.path_alt, nz.path_speed, nz.obstacles) == \
                (scn.path, scn.path_alt, scn.path_speed, scn.obstacles)
            assert nz.noise and not scn.noise and scn.gust_std == 0.0
            assert math.hypot(*scn.wind_mean) <= 3.0 and math.hypot(*nz.wind_mean) <= 5.0
    assert max(math.hypot(*scn.wind_mean) for scn, _ in hard_missions()) > 1.5
    assert judge_bounds("hard")["max_length_ratio"] == 1.35 and judge_bounds("hard")["max_time_ratio"] == 1.5
    with pytest.raises(ValueError, match="family"):
        generate_mission(0, family="hardest")


def test_the_multi_family_is_unchanged():
    """The first missions of the multi family as the generator drew them before the
    hard family (figures from main at the time). The durations (3 x the reference
    route's time + 90 s) moved by 0.05-0.14 s when the safe point of a waypoint in a zone
    became the documented one, 0.2 m outside the zones (issue 13): the geometry did not."""
    got = [(len(m.path), len(m.obstacles), round(m.path[-1][0], 6), round(m.duration, 6))
           for m in (random_mission(s) for s in range(5))]
    assert got == MULTI_FINGERPRINT


MULTI_FINGERPRINT = [(6, 7, -66.922169, 217.77062), (4, 6, 3.707494, 85.81803), (3, 5, 76.408497, 112.250987),
                     (4, 5, -49.694326, 142.14358), (4, 4, -59.127819, 131.744775)]


@pytest.mark.flight     # a whole mission flown and drawn
def test_bench_picture_and_figures_of_a_failing_mission(tmp_path):
    """bench/missions.py draws a failing mission (top view and height profile) and counts
    its ground impact in the fleet figures."""
    import importlib.util
    import pathlib
    spec = importlib.util.spec_from_file_location(
        "bench_missions", pathlib.Path(__file__).resolve().parent.parent / "bench" / "missions.py")
    bm = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bm)
    scn = scenario([{"xy": [0, 0], "alt": 10}, {"xy": [50, 0], "alt": 10}, {"xy": [100, 0], "alt": 10}])
    pts = [(0, 0, 0, 0), (0, 0, 0, 1), (0, 0, 10, 4), (20, 0, 10, 2), (25, 0, 0, 0.5), (25, 0, 0, 1.0),
           (25, 0, 10, 4), (50, 0, 10, 2.5), (100, 0, 10, 5), (100, 0, 0, 20), (100, 0, 0, 1)]
    t, x, y, z = fly3d(pts)
    v3 = [np.gradient(a, t) for a in (x, y, z)]
    rows = [(t[k], x[k], y[k], z[k], v3[0][k], v3[1][k], v3[2][k], 0.0, 0.0, 0.0, 0.0, 0.0, "AUTO", 0, 0, 0, 0)
            for k in range(4, len(t), 5)]
    res = SimpleNamespace(scenario=scn, xs=list(x), ys=list(y), rows=rows, outcome="goal_reached",
                          wp_radius_m=2.0, margin_m=5.0, accel_mps2=3.0, angle_max_deg=35.0, gap_m=4.0)
    v = judge_run(res)
    assert not v.passed and v.ground_impact
    out = tmp_path / "m.png"
    bm.plot_mission(scn, v, x, y, out, outcome="goal_reached", rows=rows)
    assert out.stat().st_size > 20_000
    row = {"outcome": "goal_reached", **v.summary()}
    f = bm.fleet([row])
    assert f["ground"] == 1 and f["collisions"] == 0 and f["passed"] == 0
    assert round(f["impact_max"]) == 20
    line = [ln for ln in bm.table({"noise-free": [row]}, "hard").splitlines() if "ground impacts" in ln]
    assert len(line) == 1 and f"| 1 ({f['impact_max']:.1f})" in line[0]
