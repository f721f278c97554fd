"""Issue 16, continued (docs/notes/h-moving.md): the obstacle database's points as
ADSB_VEHICLE "OA_DB", moving obstacles in the world and the sensor, the database's
tracking of a moving cluster and flights with an obstacle crossing the leg."""
import math

import numpy as np
import pytest

from autopilot.mavlink.dialect import mav
from autopilot.mavlink.proximity import encode, obstacle_distance_fields


# -- 1. ADSB_VEHICLE "OA_DB" -----------------------------------------------------------------------
def _vehicle(params=None):
    from vehicle import Vehicle
    v = Vehicle(params=params)
    v.step(5)
    return v


def _companion_scan(v, ranges):
    """OBSTACLE_DISTANCE from a companion on the GCS link, body frame, 5 deg sectors."""
    v.send(encode(obstacle_distance_fields(int(v.t * 1e6), ranges, 0.2, 30.0, 5.0)))


def _wall_ahead(d=20.0, half=4):
    r = [math.inf] * 72
    for k in list(range(half + 1)) + list(range(72 - half, 72)):
        r[k] = d / math.cos(math.radians(5.0 * min(k, 72 - k)))
    return r


def _oa_db(v):
    return [m for m in v.take("ADSB_VEHICLE") if m.callsign == "OA_DB"]


def test_the_database_points_go_out_as_adsb_vehicle_oa_db_with_ardupilots_fields():
    v = _vehicle()
    _companion_scan(v, _wall_ahead())
    v.step(2)
    db = v.flight.sensed.db
    live = np.nonzero(db.alive(v.t))[0]
    assert len(live) == 9
    v.step(int(3.0 / 0.004))                       # SR0_ADSB 5 Hz: one point per 0.2 s
    got = _oa_db(v)
    assert sorted(m.ICAO_address for m in got) == sorted(live.tolist())
    o = v.origin
    alt_mm = (o.alt_m + v.flight.status().meas.z) * 1000.0
    for m in got:
        k = m.ICAO_address
        x, y = o.to_enu(m.lat / 1e7, m.lon / 1e7)[:2]
        assert math.hypot(x - db.p[k, 0], y - db.p[k, 1]) < 0.05
        assert m.squawk == int(db.w[k] * 100.0) and 80 < m.squawk < 180      # 20 m x tan 2.5 deg ~ 0.87 m
        assert (m.emitter_type, m.tslc, m.flags, m.heading, m.hor_velocity, m.ver_velocity) == (255, 0, 0, 0, 0, 0)
        assert m.altitude_type == 0 and abs(m.altitude - alt_mm) < 1000
    # nothing new: nothing more is sent; a scan that reads clear removes them: radius 0, lat/lon 0
    v.step(250)
    assert _oa_db(v) == []
    _companion_scan(v, [math.inf] * 72)
    v.step(int(3.0 / 0.004))
    gone = _oa_db(v)
    assert sorted(m.ICAO_address for m in gone) == sorted(live.tolist())
    assert all(m.squawk == 0 and m.lat == 0 and m.lon == 0 for m in gone)


def test_a_point_seen_again_is_sent_again_and_oa_db_output_below_2_sends_none():
    v = _vehicle()
    for _ in range(8):                              # the same wall every 0.5 s for 4 s
        _companion_scan(v, _wall_ahead())
        v.step(125)
    n = len(_oa_db(v))
    assert n > 9 + 5                                # re-sent as ArduPilot does (seen again >= 0.5 s later)
    w = _vehicle({"OA_DB_OUTPUT": 1})
    _companion_scan(w, _wall_ahead())
    w.step(750)
    assert len(w.flight.sensed.db.points(w.t)) == 9 and _oa_db(w) == []


@pytest.mark.process
def test_a_pymavlink_client_receives_the_oa_db_points_of_an_obstacle_the_simulator_senses(tmp_path):
    import yaml
    from pymavlink import mavutil
    from sitl import Sitl, free_port
    from autopilot.common.frames import GeoOrigin
    scn = {"name": "oa-db", "start": [0, 0], "path": [[0, 0], [120, 0]], "speed": 5, "duration": 60,
           "obstacles": [{"circle": {"center": [15, 0], "radius": 2}, "known": False}]}
    path = tmp_path / "oa.yaml"
    path.write_text(yaml.safe_dump(scn))
    port = free_port()
    with Sitl(tmp_path / "st", scenario=str(path), speed="4", gcs_ports=[port]) as s:
        c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        try:
            got, origin = {}, None
            for _ in range(3000):                  # each wait 0.1 s: bounded
                m = c.recv_match(type=["ADSB_VEHICLE", "HOME_POSITION"], blocking=True, timeout=0.1)
                if m is None:
                    continue
                if m.get_type() == "HOME_POSITION":
                    origin = origin or GeoOrigin(m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)
                elif m.callsign == "OA_DB" and m.squawk > 0:
                    got[m.ICAO_address] = m
                if origin is not None and len(got) >= 3:
                    break
            assert s.sim.poll() is None and s.ap.poll() is None
        finally:
            c.close()
    assert origin is not None and len(got) >= 3, f"{len(got)} OA_DB points heard"
    for m in got.values():
        x, y = origin.to_enu(m.lat / 1e7, m.lon / 1e7)
        assert abs(math.hypot(x - 15.0, y) - 2.0) < 0.3, (x, y)      # on the circle the sensor sees
        assert m.emitter_type == 255 and 0 < m.squawk < 100


# -- 2. moving obstacles in the world ------------------------------------------------------------------
from autopilot.common.geometry import Circle, Polygon  # noqa: E402
from uqh_sitl.scenarios.scenario import ScenarioError, parse_scenario  # noqa: E402
from uqh_sitl.world.motion import Motion  # noqa: E402
from uqh_sitl.world.obstacles import World  # noqa: E402
from uqh_sitl.world.rangefinder import Rangefinder  # noqa: E402


def _mscn(*entries, **over):
    d = {"start": [0, 0], "path": [[0, 0], [120, 0]], "speed": 5, "obstacles": list(entries)}
    d.update(over)
    return parse_scenario(d)


def test_a_moving_obstacle_is_parsed_with_its_motion_and_stays_unknown():
    scn = _mscn({"circle": {"center": [60, -20], "radius": 2}, "known": False, "velocity_mps": [0, 2]},
                {"polygon": [[0, 30], [4, 30], [4, 34], [0, 34]], "known": False,
                 "path": [[50, 40], [50, 10]], "speed_mps": 2.5},
                {"circle": {"center": [90, 30], "radius": 3}})
    assert scn.unknown == frozenset({0, 1}) and set(scn.motion) == {0, 1}
    assert scn.known_obstacles == [scn.obstacles[2]]
    assert scn.motion[0].offset_at(5.0) == (0.0, 10.0)
    # the polygon's centre (2, 32) at (50, 40) at t = 0, at (50, 10) after 12 s, back at 24 s
    assert np.allclose(scn.motion[1].offset_at(0.0), (48.0, 8.0))
    assert np.allclose(scn.motion[1].offset_at(12.0), (48.0, -22.0))
    assert np.allclose(scn.motion[1].offset_at(18.0), (48.0, -7.0))
    assert np.allclose(scn.motion[1].offset_at(24.0), (48.0, 8.0))
    assert np.allclose(scn.motion[1].offset(np.array([0.0, 12.0, 18.0]))[1], [8.0, -22.0, -7.0])
    assert np.allclose(scn.motion[1].velocity(18.0), (0.0, 2.5))


@pytest.mark.parametrize("entry, msg", [
    ({"velocity_mps": [0, 2]}, "obstacles[0].velocity_mps: a moving obstacle must be known: false (a fence cannot move)"),
    ({"known": False, "velocity_mps": [3, 1]}, "obstacles[0].velocity_mps: 3.16228 m/s is faster than 3 m/s"),
    ({"known": False, "path": [[1, 2], [3, 4]], "speed_mps": 3.5},
     "obstacles[0].speed_mps: 3.5 is out of range (0 < value <= 3)"),
    ({"known": False, "path": [[1, 2], [3, 4]]},
     "obstacles[0].path: a back-and-forth needs path: [[x, y], [x, y]] and speed_mps"),
    ({"known": False, "path": [[1, 2]], "speed_mps": 1}, "obstacles[0].path: expected two points"),
    ({"known": False, "path": [[1, 2], [1, 2]], "speed_mps": 1}, "obstacles[0].path: its two points are the same"),
    ({"known": False, "velocity_mps": [1, 0], "speed_mps": 1},
     "obstacles[0].velocity_mps: give velocity_mps, or path and speed_mps, not both"),
    ({"known": False, "velocity_mps": "fast"}, "obstacles[0].velocity_mps: expected [x, y] in m/s"),
])
def test_a_moving_obstacle_is_validated_with_one_line_naming_the_key(entry, msg):
    with pytest.raises(ScenarioError) as e:
        _mscn({"circle": {"center": [60, 20], "radius": 2}, **entry})
    assert str(e.value).startswith(msg) and "\n" not in str(e.value)


def test_a_start_inside_a_moving_obstacle_at_t0_is_refused():
    with pytest.raises(ScenarioError, match="start: .* inside obstacles\\[0\\]"):
        _mscn({"circle": {"center": [60, 20], "radius": 2}, "known": False, "path": [[0, 0], [0, 20]],
               "speed_mps": 1})


def test_the_world_checks_a_moving_obstacle_where_it_is_at_the_sim_time():
    c = Circle((50.0, -20.0), 2.0)
    w = World([c, Polygon(((0, 30), (4, 30), (4, 34), (0, 34)))], 0.2, motion={0: Motion(velocity_mps=(0.0, 2.0))})
    assert not w.collided(50.0, 0.0, 0.0) and w.collided(50.0, 0.0, 10.0) and not w.collided(50.0, 0.0, 12.0)
    assert w.collided(2.0, 32.0, 10.0)                                   # the static one as before
    cl = w.clearance([50.0, 50.0, 50.0], [0.0, 0.0, 0.0], [0.0, 10.0, 9.0])
    assert np.allclose(cl, [18.0, 0.0, 0.0])
    assert np.allclose(w.clearance([50.0], [0.0], [8.0]), [2.0])
    assert w.at(10.0)[0] == Circle((50.0, 0.0), 2.0) and w.at(10.0)[1] is w.obstacles[1]


def test_the_rangefinder_sees_a_moving_obstacle_where_it_is_at_the_scan_time():
    wall = Polygon(((10.0, -1.0), (12.0, -1.0), (12.0, 1.0), (10.0, 1.0)))
    tree = Circle((20.0, 5.0), 1.0)
    rf = Rangefinder([wall, tree], motion={0: Motion(velocity_mps=(2.0, 0.0)), 1: Motion(velocity_mps=(0.0, -1.0))})
    still = Rangefinder([wall, tree])
    east = 0.0                                                    # heading east: sector 0 along +x
    assert rf.cast(0.0, 0.0, east, 0.0)[0] == pytest.approx(still.cast(0.0, 0.0, east)[0])
    assert rf.cast(0.0, 0.0, east, 3.0)[0] == pytest.approx(16.0, abs=1e-6)     # the wall 6 m farther
    # the tree (20, 5) -> (20, 0) at t = 5 s; the wall by then at 20..22: the tree's near side 19 m
    assert rf.cast(0.0, 0.0, east, 5.0)[0] == pytest.approx(19.0, abs=1e-6)
    assert still.cast(0.0, 0.0, east, 5.0)[0] == pytest.approx(10.0, abs=1e-6)


@pytest.mark.flight
def test_the_report_keeps_the_motion_and_measures_the_clearance_where_the_obstacle_was(tmp_path):
    import yaml
    from uqh_sitl.evaluation.report import write_report
    from uqh_sitl.runner.run import run_scenario
    scn = _mscn({"circle": {"center": [60, 30], "radius": 2}, "known": False, "velocity_mps": [0, 2.5]},
                {"polygon": [[40, -30], [44, -30], [44, -26], [40, -26]], "known": False,
                 "path": [[90, -30], [90, -10]], "speed_mps": 1.5}, duration=20)
    res = run_scenario(scn, seed=0)
    summary = write_report(res, tmp_path)
    again = parse_scenario(yaml.safe_load((tmp_path / "scenario.yaml").read_text()))
    assert again.motion[0] == scn.motion[0] and again.unknown == scn.unknown
    assert np.allclose(again.motion[1].ends, scn.motion[1].ends)
    ts = (np.arange(len(res.xs)) + 1) * 0.004
    moving = float(World(scn.obstacles, motion=scn.motion).clearance(res.xs, res.ys, ts).min())
    drawn = float(World(scn.obstacles).clearance(res.xs, res.ys).min())
    assert summary["min_clearance_m"] == pytest.approx(moving) and abs(moving - drawn) > 1.0
    assert (tmp_path / "path.png").stat().st_size > 10000


# -- 3. the database tracks a moving cluster; planning and the safety layer account for it ---------
from autopilot.avoidance.obstacle_db import ObstacleDatabase, SensedObstacles  # noqa: E402
from autopilot.common.messages import ProximityScan  # noqa: E402


def _feed(db, rf, pose, t0, t1, dt=0.1):
    """Scans of rf from pose(t) -> (x, y, psi) into db every dt from t0 to t1."""
    t = t0
    while t <= t1 + 1e-9:
        x, y, psi = pose(t)
        r = rf.scan(x, y, psi, t)
        db.add_scan(t, x, y, psi, ProximityScan(t, tuple(rf.angles_deg.tolist()), tuple(r), rf.min_m, rf.range_m))
        t = round(t + dt, 6)


def test_the_tracker_estimates_a_crossing_obstacles_velocity():
    walker = Circle((20.0, -10.0), 1.5)
    rf = Rangefinder([walker], noise_m=0.05, motion={0: Motion(velocity_mps=(0.0, 2.5))})
    db = ObstacleDatabase()
    moving_at = None
    for k in range(41):
        _feed(db, rf, lambda t: (0.0, 0.0, 0.0), k * 0.1, k * 0.1)
        if moving_at is None and db.tracker.moving(k * 0.1):
            moving_at = k * 0.1
    assert moving_at is not None and moving_at <= 3.6          # it has gone 3 m + twice its half-width
    (tr,) = db.tracker.moving(4.0)
    assert tr.vx_mps == pytest.approx(0.0, abs=0.3) and tr.vy_mps == pytest.approx(2.5, abs=0.3)
    assert math.hypot(*(np.subtract(tr.predicted(4.0), (20.0, 0.0)))) < 1.5      # within its radius of its centre
    # its shape: what was seen last, swept 4 s along its motion; the trail it left is gone
    sh = db.shapes(4.0)
    assert len(sh) == 1 and sh[0].contains(20.0, 0.0) and sh[0].contains(20.0, 9.5)
    assert not sh[0].contains(20.0, -5.0)
    assert db.now_shapes[0].contains(20.0, 0.0) and not db.now_shapes[0].contains(20.0, 7.0)


def test_a_static_tree_flown_past_is_never_taken_as_moving():
    rf = Rangefinder([Circle((40.0, 6.0), 2.5), Circle((70.0, -5.0), 1.0)], noise_m=0.05, dropout=0.01)
    db = ObstacleDatabase()
    seen = []
    t = 0.0
    while t <= 10.0:
        _feed(db, rf, lambda t: (10.0 * t, 0.0, 0.0), t, t)
        seen.append(len(db.tracker.moving(t)))
        t = round(t + 0.1, 6)
    assert len(db.tracker.tracks) >= 1 and max(seen) == 0


def test_a_moving_obstacle_on_the_vehicles_way_is_evaded_and_a_passing_one_is_not():
    so = SensedObstacles()
    rf = Rangefinder([Circle((10.0, -9.0), 1.0)], motion={0: Motion(velocity_mps=(0.0, 2.5))})
    _feed(so.db, rf, lambda t: (0.0, 0.0, 0.0), 0.0, 3.0)
    assert so.db.tracker.moving(3.0)
    # it will cross 10 m ahead of a vehicle flying east at 5 m/s: out of its way, west of its line
    ev = so.evade(3.0, 0.0, 0.0, 5.0, 0.0)
    assert ev is not None and ev[0] == pytest.approx(-so.cfg.evade_mps, abs=0.6) and abs(ev[1]) < 1.0
    assert so.evade(3.0, 0.0, 0.0, 0.0, 0.0) is None            # holding: it passes 10 m away
    assert so.evade(3.0, 0.0, 0.0, -5.0, 0.0) is None           # flying away from it


def _crossing(y0, v, speed=5.0):
    """A 2 m tree-sized obstacle going back and forth across the leg at x = 60 m, timed to
    reach the leg about when the vehicle does (it flies there in 17 s at 5 m/s)."""
    return parse_scenario({"start": [0, 0], "path": [[0, 0], [120, 0]], "speed": speed, "duration": 90,
                           "obstacles": [{"circle": {"center": [60, y0], "radius": 2}, "known": False,
                                          "path": [[60, y0], [60, -y0]], "speed_mps": v}]})


@pytest.mark.flight
@pytest.mark.parametrize("y0, v, clear_min", [(-51.4, 3.0, 2.0), (-38.0, 2.5, 1.0)])
def test_an_obstacle_crossing_the_leg_is_tracked_and_kept_clear_of(y0, v, clear_min):
    # before the tracker (the obstacle's points taken as static): a collision at 3 m/s, 0.32 m at 2.5 m/s
    from uqh_sitl.evaluation.judge import judge_run
    from uqh_sitl.runner.run import run_scenario
    scn = _crossing(y0, v)
    res = run_scenario(scn, seed=0)
    ts = (np.arange(len(res.xs)) + 1) * 0.004
    clear = float(World(scn.obstacles, motion=scn.motion).clearance(res.xs, res.ys, ts).min())
    verdict = judge_run(res)
    assert res.outcome.value == "goal_reached" and not res.collided and not verdict.collided
    assert clear > clear_min, f"min clearance {clear:.2f} m"
    assert verdict.min_clearance_m == pytest.approx(clear, abs=0.01)


@pytest.mark.flight
@pytest.mark.xfail(strict=True, reason="issue 16, open: a mover crossing the first leg beside a fence is "
                                       "dodged on the side it moves to; collision at 12.8 s, 0.20 m")
def test_a_3d_mission_with_a_mover_crossing_beside_a_fence_is_flown_without_contact():
    """A user's mission (the lead's own, 2026-12-22): 5 waypoints at 6-22 m and 4-11 m/s with a
    reversal, wind, a fence 15 m north of the first leg and a 2 m obstacle crossing that leg
    northwards at 2.5 m/s, another going back and forth over the third. Before the fix the
    vehicle turns north (towards the fence, the way the mover goes) and the mover runs into
    it at (35, 8)."""
    from uqh_sitl.evaluation.judge import judge_run
    from uqh_sitl.runner.run import run_scenario
    scn = parse_scenario({
        "start": [0, 0],
        "path": [{"xy": [0, 0], "alt": 8, "speed": 6}, {"xy": [70, 0], "alt": 22, "speed": 9},
                 {"xy": [70, 40], "alt": 6, "speed": 4}, {"xy": [10, 40], "alt": 15, "speed": 11},
                 {"xy": [60, 42], "alt": 12, "speed": 7}],
        "obstacles": [{"circle": {"center": [35, -25], "radius": 2}, "known": False, "velocity_mps": [0, 2.5]},
                      {"polygon": [[30, 15], [45, 15], [45, 22], [30, 22]]},
                      {"circle": {"center": [40, 55], "radius": 3}, "known": False,
                       "path": [[40, 55], [40, 30]], "speed_mps": 2}],
        "wind": {"mean": [2, -1], "gust_std": 0.5}})
    res = run_scenario(scn, seed=0)
    verdict = judge_run(res)
    assert not res.collided and not verdict.collided and res.outcome.value == "goal_reached"
