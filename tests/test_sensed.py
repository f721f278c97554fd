"""Issue 16: obstacles nobody uploaded. The scenario's `known: false`, the simulated
scanning rangefinder (uqh_sitl/world/rangefinder.py), OBSTACLE_DISTANCE on the links,
the obstacle database (autopilot/avoidance/obstacle_db.py) and flights around obstacles
the vehicle only senses."""
import math

import numpy as np
import pytest

from autopilot.common.frames import GeoOrigin
from autopilot.common.geometry import Circle, Polygon
from autopilot.mavlink.items import fence_to_obstacles
from groundstation.formats import from_scenario
from uqh_sitl.evaluation.judge import judge
from uqh_sitl.scenarios.scenario import ScenarioError, parse_scenario

WALL = [[60, -20], [64, -20], [64, 20], [60, 20]]


def _scn(**over):
    d = {"start": [0, 0], "path": [[0, 0], [120, 0]], "speed": 5,
         "obstacles": [{"polygon": WALL, "known": False}, {"circle": {"center": [30, 30], "radius": 4}}]}
    d.update(over)
    return parse_scenario(d)


# -- 1. the scenario format -------------------------------------------------------------------
def test_known_false_is_in_the_world_but_not_in_the_fence():
    scn = _scn()
    assert len(scn.obstacles) == 2 and scn.unknown == frozenset({0})
    assert scn.known_obstacles == [scn.obstacles[1]]
    assert not scn.is_known(0) and scn.is_known(1)
    plan = from_scenario(scn)                       # what `uqh-gcs fly` uploads
    origin = GeoOrigin(*scn.home)
    fences = fence_to_obstacles(plan.fence, origin)[0]
    assert len(fences) == 1 and isinstance(fences[0], Circle)
    assert fences[0].center == pytest.approx((30, 30), abs=0.01)


def test_known_true_and_default_are_known():
    scn = _scn(obstacles=[{"polygon": WALL, "known": True}, {"circle": {"center": [30, 30], "radius": 4}}])
    assert scn.unknown == frozenset() and len(scn.known_obstacles) == 2


@pytest.mark.parametrize("entry, msg", [
    ({"polygon": WALL, "known": "no"}, "obstacles[0].known: expected true or false, got 'no'"),
    ({"polygon": WALL, "known": 0}, "obstacles[0].known: expected true or false, got 0"),
    ({"known": False}, "obstacles[0]: expected 'polygon"),
    ({"polygon": WALL, "known": False, "circle": {"center": [0, 0], "radius": 1}}, "obstacles[0]: expected 'polygon"),
])
def test_known_is_validated_with_one_line_naming_the_key(entry, msg):
    with pytest.raises(ScenarioError) as e:
        _scn(obstacles=[entry])
    assert str(e.value).startswith(msg) and "\n" not in str(e.value)


def test_a_waypoint_inside_an_unknown_obstacle_is_refused_too():
    with pytest.raises(ScenarioError, match=r"path\[1\]: \[62.0, 0.0\] is inside obstacles\[0\]"):
        _scn(path=[[0, 0], [62, 0]])


def test_the_judge_counts_a_collision_with_an_unknown_obstacle():
    scn = _scn()
    t = np.arange(1, 301) * 0.1
    xs = np.linspace(0, 120, 300)          # straight through the unknown wall
    ys = np.zeros(300)
    v = judge(scn, xs, ys, t=t)
    assert v.collided and v.min_clearance_m == 0.0
    assert v.collision_t_s == pytest.approx(float(t[np.argmax(xs >= 60 - 0.2)]), abs=0.11)
    # the same track with the wall known: the same verdict (the judge uses every obstacle)
    v2 = judge(_scn(obstacles=[{"polygon": WALL}]), xs, ys, t=t)
    assert v2.collided and v2.collision_t_s == v.collision_t_s


# -- 2. the rangefinder's ray-cast against the geometry ------------------------------------------
from autopilot.common.messages import ProximityScan  # noqa: E402
from autopilot.mavlink.dialect import mav  # noqa: E402
from autopilot.mavlink.proximity import (UNKNOWN_CM, encode, obstacle_distance_fields, scan_from_fields,  # noqa: E402
                                         scan_from_message, wire_obstacle_distance)
from uqh_sitl.world.rangefinder import Rangefinder  # noqa: E402


def test_the_ray_cast_hits_a_wall_at_the_distance_geometry_gives():
    # a wall x = 10 in front (east, heading 0); sector i is i * 5 deg clockwise from the nose
    rf = Rangefinder([Polygon(((10, -50), (11, -50), (11, 50), (10, 50)))], range_m=30.0, subrays=1)
    r = rf.cast(0.0, 0.0, 0.0)
    assert r[0] == pytest.approx(10.0, abs=1e-9)
    for i in (1, 6, 12, 66, 71):                       # 5, 30, 60 deg right; 30, 5 deg left
        a = math.radians(rf.angles_deg[i])
        assert r[i] == pytest.approx(10.0 / math.cos(a), abs=1e-9)
    # 70.5 deg and beyond: 10 / cos > 30 m, out of range; behind: nothing
    assert all(math.isinf(r[i]) for i in range(15, 58))
    assert r[14] == pytest.approx(10.0 / math.cos(math.radians(70.0)), abs=1e-9)   # 29.2 m


def test_the_ray_cast_turns_with_the_heading_and_sees_circles_analytically():
    rf = Rangefinder([Circle((0.0, 20.0), 5.0)], range_m=30.0, subrays=1)
    # nose north (psi = pi/2): the circle dead ahead at 20 - 5 = 15 m
    r = rf.cast(0.0, 0.0, math.pi / 2)
    assert r[0] == pytest.approx(15.0, abs=1e-9)
    # 10 deg right of the nose: the nearer root of |p + t d - c| = R
    a = math.radians(10.0)
    t = 20 * math.cos(a) - math.sqrt(25 - (20 * math.sin(a)) ** 2)
    assert r[2] == pytest.approx(t, abs=1e-9)
    # nose east: the circle is 90 deg left (sector 54 = 270 deg clockwise)
    r = rf.cast(0.0, 0.0, 0.0)
    assert r[54] == pytest.approx(15.0, abs=1e-9) and math.isinf(r[0]) and math.isinf(r[18])
    # tangent at asin(5/20) = 14.48 deg: 15 deg misses
    assert math.isinf(rf.cast(0.0, 0.0, math.pi / 2)[3]) and np.isfinite(r[54 - 2])


def test_a_sector_reports_the_nearest_of_its_rays():
    wall = Polygon(((10, -50), (11, -50), (11, 50), (10, 50)))
    r = Rangefinder([wall], subrays=5).cast(0.0, 0.0, 0.0)       # rays at -2, -1, 0, 1, 2 deg of each centre
    assert r[0] == pytest.approx(10.0, abs=1e-9)
    assert r[1] == pytest.approx(10.0 / math.cos(math.radians(3.0)), abs=1e-9)
    assert r[71] == pytest.approx(10.0 / math.cos(math.radians(3.0)), abs=1e-9)
    # a 1 m tree 25 m away between two sector centres (2.5 deg off): only the spread rays see it
    tree = Circle((25 * math.cos(math.radians(-2.5)), 25 * math.sin(math.radians(-2.5))), 0.5)
    assert np.isinf(Rangefinder([tree], subrays=1).cast(0.0, 0.0, 0.0)).all()
    r5 = Rangefinder([tree], subrays=5).cast(0.0, 0.0, 0.0)
    assert 24.4 < min(r5[0], r5[1]) < 24.6


def test_noise_and_dropouts_are_seeded_and_bounded():
    obs = [Polygon(((10, -50), (11, -50), (11, 50), (10, 50)))]
    a = Rangefinder(obs, noise_m=0.1, dropout=0.2, seed=3).scan(0, 0, 0)
    b = Rangefinder(obs, noise_m=0.1, dropout=0.2, seed=3).scan(0, 0, 0)
    c = Rangefinder(obs, noise_m=0.1, dropout=0.2, seed=4).scan(0, 0, 0)
    assert np.array_equal(a, b, equal_nan=True) and not np.array_equal(a, c, equal_nan=True)
    drops = sum(x != x for x in a)
    assert 3 <= drops <= 30                                              # ~20 % of 72
    hits = [x for x in a[:5] if x == x]
    assert hits and all(abs(x - 10.0 / math.cos(math.radians(5 * i))) < 0.5 for i, x in enumerate(a[:5]) if x == x)


def test_obstacle_distance_fields_follow_the_spec_and_decode_back():
    ranges = [10.0, math.inf, math.nan, 0.05, 29.999] + [math.inf] * 67
    f = obstacle_distance_fields(123456, ranges, 0.2, 30.0, 5.0)
    t_us, stype, d, inc, dmin, dmax, inc_f, off, frame = f
    assert (t_us, inc, dmin, dmax, inc_f, off, frame) == (123456, 5, 20, 3000, 5.0, 0.0, mav.MAV_FRAME_BODY_FRD)
    assert d[:5] == [1000, 3001, UNKNOWN_CM, 20, 3000] and len(d) == 72
    msg = encode(f)                                    # the real pymavlink message, packed and parsed
    m2 = mav.MAVLink(None)
    m2.robust_parsing = True
    got = m2.parse_buffer(msg.pack(mav.MAVLink(None, srcSystem=1, srcComponent=1)))[0]
    sc = scan_from_message(got, 0.1234)
    ref = scan_from_fields(0.1234, *wire_obstacle_distance(f)[2:])     # what uqh-sitl run decodes
    assert (sc.t, sc.angles_deg, sc.min_m, sc.max_m, sc.body_frd) == (ref.t, ref.angles_deg, ref.min_m, ref.max_m,
                                                                       ref.body_frd)
    assert np.array_equal(sc.ranges_m, ref.ranges_m, equal_nan=True)
    assert sc.body_frd and sc.max_m == 30.0 and sc.angles_deg[:3] == (0.0, 5.0, 10.0)
    assert sc.ranges_m[0] == 10.0 and math.isinf(sc.ranges_m[1]) and math.isnan(sc.ranges_m[2])
    assert sc.ranges_m[3] == 0.2 and sc.ranges_m[4] == 30.0
    # an earth-frame stream (frame 0, as many companions send it) and a useless one
    assert not scan_from_fields(0, d, 5, 20, 3000, 0.0, 0.0, 0).body_frd
    assert scan_from_fields(0, d, 0, 20, 3000, 0.0, 0.0, 12) is None          # no increment
    assert scan_from_fields(0, d, 5, 20, 3000, 5.0, 0.0, mav.MAV_FRAME_BODY_NED) is None


# -- 3. the obstacle database ------------------------------------------------------------------------
from autopilot.avoidance.obstacle_db import ObstacleDatabase, ObstacleDbConfig  # noqa: E402


def _scan(ranges, t=0.0, inc=5.0):
    return ProximityScan(t, tuple(i * inc for i in range(len(ranges))), tuple(ranges), 0.2, 30.0)


def test_database_points_are_where_the_returns_are_and_expire():
    db = ObstacleDatabase(ObstacleDbConfig(size=100, expire_s=10.0))
    r = [math.inf] * 72
    r[0], r[18] = 10.0, 5.0                  # ahead and 90 deg right of a nose pointing north
    assert db.add_scan(0.0, 1.0, 2.0, math.pi / 2, _scan(r)) == 2
    P = db.points(0.0)
    assert sorted(map(tuple, np.round(P, 9).tolist())) == [(1.0, 12.0), (6.0, 2.0)]
    assert len(db.points(9.9)) == 2 and len(db.points(10.0)) == 0      # OA_DB_EXPIRE
    # seen again within merge_m: refreshed, not added
    assert db.add_scan(9.0, 1.0, 2.0, math.pi / 2, _scan(r)) == 0
    assert len(db) == 2 and len(db.points(18.9)) == 2


def test_database_size_keeps_the_nearest_points():
    db = ObstacleDatabase(ObstacleDbConfig(size=4))
    far = [math.inf] * 72
    for i in range(0, 40, 8):
        far[i] = 25.0                          # five returns at 25 m
    db.add_scan(0.0, 0.0, 0.0, 0.0, _scan(far))
    assert len(db) == 4
    near = list(far)                           # the same returns, and two nearer ones:
    near[60], near[66] = 3.0, 4.0             # they replace the farthest
    db.add_scan(0.1, 0.0, 0.0, 0.0, _scan(near))
    d = sorted(np.hypot(*db.points(0.1).T).round(6).tolist())
    assert len(db) == 4 and d == [3.0, 4.0, 25.0, 25.0]


def test_a_ray_through_a_stored_point_clears_it():
    db = ObstacleDatabase()
    r = [math.inf] * 72
    r[0] = 10.0
    db.add_scan(0.0, 0.0, 0.0, 0.0, _scan(r))
    assert len(db.points(0.0)) == 1
    db.add_scan(0.1, 0.0, 0.0, 0.0, _scan([math.inf] * 72))     # it moved away: clear to 30 m
    assert len(db.points(0.1)) == 0


def test_returns_on_a_known_fence_are_the_fences():
    db = ObstacleDatabase()
    db.set_known([Polygon(((10, -50), (11, -50), (11, 50), (10, 50)))])
    rf = Rangefinder([Polygon(((10, -50), (11, -50), (11, 50), (10, 50))), Circle((0.0, -15.0), 2.0)])
    db.add_scan(0.0, 0.0, 0.0, 0.0, rf.wire_scan(0, 0.0, 0.0, 0.0))
    P = db.points(0.0)
    # only the circle's (a return lies on its sector's centre line, within the beam)
    assert len(P) >= 1 and np.all(np.hypot(P[:, 0], P[:, 1] + 15.0) < 2.0 + 13.0 * math.tan(math.radians(2.5)))


def test_clusters_become_shapes_covering_the_obstacle_seen():
    wall = Polygon(((10, -6), (11, -6), (11, 6), (10, 6)))
    tree = Circle((0.0, 12.0), 1.5)
    rf = Rangefinder([wall, tree])
    db = ObstacleDatabase()
    db.add_scan(0.0, 0.0, 0.0, 0.0, rf.wire_scan(0, 0.0, 0.0, 0.0))
    shapes = db.shapes(0.0)
    assert len(shapes) == 2
    P = db.points(0.0)
    for p in P:                                     # every point inside or on its shape
        assert min(s.distance(*p) for s in shapes) < 1e-6
    w = [s for s in shapes if s.contains(10.5, 0.0)]
    assert w, "the wall's shape covers the wall behind its face (depth_m)"
    assert not any(s.contains(0.0, 0.0) or s.contains(5.0, 0.0) for s in shapes)   # free space stays free


def test_an_l_seen_from_inside_is_split_not_hulled_over_the_vehicle():
    L = Polygon(((-10, 8), (10, 8), (10, -10), (9, -10), (9, 7), (-10, 7)))   # walls north and east
    db = ObstacleDatabase()
    db.add_scan(0.0, 0.0, 0.0, 0.0, Rangefinder([L]).wire_scan(0, 0.0, 0.0, 0.0))
    shapes = db.shapes(0.0)
    assert len(shapes) >= 2
    assert not any(s.contains(0.0, 0.0) or s.contains(4.0, 3.0) for s in shapes)


# -- 4. flights: an unknown wall on the leg, sensed and avoided -------------------------------------
import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402

import yaml  # noqa: E402

from uqh_sitl.runner.run import make_params, run_scenario  # noqa: E402
from uqh_sitl.world.obstacles import World  # noqa: E402


@pytest.mark.flight
@pytest.mark.parametrize("speed", [5.0, 10.0])
def test_an_unknown_wall_on_the_leg_is_sensed_and_avoided(speed):
    scn = _scn(speed=speed, duration=120)
    res = run_scenario(scn, seed=0)
    clear = float(World(scn.obstacles).clearance(res.xs, res.ys).min())
    assert res.outcome.value == "goal_reached" and not res.collided
    assert clear > 2.0, f"min clearance {clear:.2f} m"
    texts = [e[1] for e in res.events]
    assert any(t.startswith("sensed obstacle") and "re-planning" in t for t in texts)
    assert res.sensed and res.sensed_replans >= 1 and res.sensed_points
    # every point stored lies on the wall, within its beam's width (the circle is a known fence)
    P = np.asarray(res.sensed_points)
    assert float(np.abs(P[:, 0] - 62.0).max()) <= 3.5 and float(np.abs(P[:, 1]).max()) <= 21.5


@pytest.mark.flight
def test_without_the_sensor_the_unknown_wall_is_hit():
    res = run_scenario(_scn(duration=60), seed=0, proximity=False)
    assert res.outcome.value == "collision" and res.collided


@pytest.mark.flight
def test_prx1_type_0_ignores_the_sensor():
    res = run_scenario(_scn(duration=60), seed=0, params=make_params(overrides={"PRX1_TYPE": 0}))
    assert res.outcome.value == "collision"


@pytest.mark.flight
def test_the_rangefinder_costs_no_change_to_a_flight_with_nothing_in_view():
    # the sensor on, but nothing within its range: the same flight bit for bit
    scn = _scn(obstacles=[{"circle": {"center": [60, 200], "radius": 3}, "known": False}], duration=40)
    a = run_scenario(scn, seed=0, proximity=False)
    b = run_scenario(scn, seed=0)
    assert b.sensed and a.rows == b.rows


class Companion(threading.Thread):
    """A companion computer on a GCS link: ranges a wall the simulator does not have from
    the vehicle's telemetry pose and streams OBSTACLE_DISTANCE at 10 Hz of sim time."""

    def __init__(self, port, wall):
        super().__init__(daemon=True)
        from pymavlink import mavutil
        self.c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=197)
        self.rf = Rangefinder([wall], noise_m=0.0)
        self.stop = threading.Event()
        self.heard = threading.Event()
        self.sent = 0
        self.track = []
        self.texts = []

    def run(self):
        pos = att = None
        next_t = 0.0
        while not self.stop.is_set():
            m = self.c.recv_match(type=["LOCAL_POSITION_NED", "ATTITUDE", "STATUSTEXT"], blocking=True, timeout=0.2)
            if m is None:
                continue
            self.heard.set()
            if m.get_type() == "STATUSTEXT":
                self.texts.append(m.text)
                continue
            if m.get_type() == "LOCAL_POSITION_NED":
                pos = m
                self.track.append((m.y, m.x))       # ENU
            else:
                att = m
            if pos is None or att is None or pos.time_boot_ms / 1000.0 < next_t:
                continue
            t = pos.time_boot_ms / 1000.0
            next_t = t + 0.1
            psi = math.pi / 2 - att.yaw               # NED yaw -> ENU heading
            f = self.rf.message_fields(int(t * 1e6), pos.y, pos.x, psi)
            self.c.mav.send(encode(f))
            self.sent += 1


@pytest.mark.process
def test_a_companion_stream_on_a_gcs_link_makes_the_vehicle_avoid_what_the_simulator_lacks(tmp_path):
    from sitl import Sitl, free_port
    wall = Polygon(tuple(map(tuple, WALL)))
    scn = {"name": "companion", "start": [0, 0], "path": [[0, 0], [120, 0]], "speed": 5, "duration": 90}
    path = tmp_path / "companion.yaml"
    path.write_text(yaml.safe_dump(scn))
    truth = tmp_path / "truth.csv"
    p_gcs, p_comp = free_port(), free_port()
    with Sitl(tmp_path / "st", scenario=str(path), speed="4", gcs_ports=[p_gcs, p_comp],
              extra_sim=["--log", str(truth)]) as s:
        comp = Companion(p_comp, wall)
        comp.start()
        try:
            assert comp.heard.wait(60), "no telemetry from the autopilot within 60 s"
            env = dict(os.environ, PYTHONPATH=os.getcwd())
            fly = subprocess.run([sys.executable, "-m", "groundstation.cli", "fly", str(path), "--connect",
                                  f"udpin:127.0.0.1:{p_gcs}", "--out", str(tmp_path / "rep"), "--timeout", "30"],
                                 capture_output=True, text=True, timeout=180, env=env)
        finally:
            comp.stop.set()
            comp.join(5)
        assert s.sim.poll() is None and s.ap.poll() is None
    assert fly.returncode == 0, fly.stdout + fly.stderr
    assert comp.sent > 100
    rows = np.loadtxt(truth, delimiter=",", skiprows=1, usecols=(1, 2))
    clear = float(World([wall]).clearance(rows[:, 0], rows[:, 1]).min())
    assert clear > 2.0, f"came within {clear:.2f} m of the companion's wall"
    assert rows[:, 0].max() > 115.0                                  # and flew past it to the goal
    assert any(t.startswith("sensed obstacle") for t in comp.texts)


@pytest.mark.flight
def test_uqh_sitl_run_reports_the_unknown_obstacle_and_what_was_sensed(tmp_path):
    import json
    scn = {"name": "unknown-wall", "start": [0, 0], "path": [[0, 0], [120, 0]], "speed": 5, "duration": 120,
           "obstacles": [{"polygon": WALL, "known": False}]}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(scn))
    out = tmp_path / "rep"
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    r = subprocess.run([sys.executable, "-m", "uqh_sitl.cli", "run", str(path), "--out", str(out)],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "goal_reached" and not summary["collided"] and summary["min_clearance_m"] > 2.0
    geo = yaml.safe_load((out / "scenario.yaml").read_text())
    assert geo["obstacles"][0]["known"] is False
    assert (out / "path.png").stat().st_size > 10000


@pytest.mark.process
def test_uqh_gcs_fly_senses_an_unknown_obstacle_through_the_simulator_link(tmp_path):
    import json
    scn = {"name": "unknown-wall", "start": [0, 0], "path": [[0, 0], [120, 0]], "speed": 5, "duration": 120,
           "obstacles": [{"polygon": WALL, "known": False}]}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(scn))
    out = tmp_path / "rep"
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    r = subprocess.run([sys.executable, "-m", "groundstation.cli", "fly", str(path), "--out", str(out),
                        "--timeout", "30"], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "goal_reached" and not summary["collided"] and summary["min_clearance_m"] > 2.0
    assert yaml.safe_load((out / "scenario.yaml").read_text())["obstacles"][0]["known"] is False


# -- 5. h-sensed2: the collisions at 10 m/s (docs/notes/h-sensed.md) ------------------------------
import types  # noqa: E402

import autopilot.flight as flight_mod  # noqa: E402
from autopilot.avoidance.obstacle_db import carry_sides  # noqa: E402
from autopilot.avoidance.zones import SafetyZones  # noqa: E402
from autopilot.common.messages import COURSE, VELOCITY, Setpoint  # noqa: E402
from autopilot.flight import FlightStack  # noqa: E402

# two seeded forests of bench/sensed.py (field("forest", 49) and ("forest", 0)): trees
# (x, y, radius) nobody uploaded, a 200 m leg east at 10 m/s
FOREST_49 = [
    (145.89618466917761, 20.364439893252573, 1.6966021120202823),
    (103.8553787500047, -34.07011626317175, 0.592599077429782),
    (125.53602119458937, 30.4989687981122, 1.1148673533777314),
    (75.77369455530336, -26.85761270292076, 0.6424689623114617),
    (30.518594633838507, -28.603093068546144, 1.8879658514558606),
    (45.304037761365144, -8.63724705144299, 1.0242277833738187),
    (145.46508184387187, -22.920762832280026, 1.9733893426134372),
    (85.56635654172115, 9.338322864403494, 2.4467988692013156),
    (161.7442874832022, 37.88952232118851, 2.1416488663690654),
    (92.53732549721028, 37.10314395263471, 2.030425275678389),
    (107.23485198817477, 4.757116299226368, 1.9917205490121161),
    (164.43771439926397, -8.538869110283258, 1.5218632199312798),
    (131.25133082056968, 3.146892525513323, 1.3277542742935178),
    (52.72794320810244, 13.975941669367927, 1.8458297070683398),
    (125.89535572307197, -35.05485766108463, 1.72232263581526),
    (69.45112625253546, 22.19966129847237, 1.8821536665823613),
    (73.83630208430262, -6.173167066268533, 2.2797938833046407),
    (32.484882980760034, 2.8369497232787495, 0.5253362721454984),
    (43.41940279019242, 39.1688306673324, 1.5108775944831543),
    (99.02647008103902, -15.856303406255947, 1.3291889359909523),
    (33.69037926399988, 18.799095739015648, 0.8025295946977333),
    (124.03666764779658, -14.538307007840814, 1.4308313511814232),
    (56.33475713611811, -37.774201624872944, 0.9160154781162129),
    (101.21504272817057, 21.525761015525333, 0.7384752672287993),
    (64.73620141492859, 39.76732573263041, 2.273437918471685),
    (165.05420217889147, -36.27213756933198, 2.013581042476169),
    (159.21084159518128, 6.755077147825766, 0.6279134497416501),
    (142.97834844159843, 39.1694150380269, 2.238636599999868),
    (58.95948624849825, -19.538091755944222, 0.9292825275253007),
]
FOREST_0 = [
    (102.72795445111012, 27.32853754515459, 0.6254541908931963),
    (116.29267023625115, -3.9848061086982156, 0.6504625235618104),
    (147.07819963321953, 23.99228904160445, 2.1928924503368314),
    (53.63744853555429, 28.88256822803538, 1.3209915227822457),
    (43.23551489418474, -25.063254400988253, 1.0408601367982475),
    (154.91691723115346, -5.809697272237592, 1.6306923326189113),
    (107.4592030603491, -21.740231296170887, 1.2505681145463994),
    (74.92441381752829, 5.546000829496698, 2.354393373817129),
    (81.74954840698098, -33.973646081360144, 1.0426460071128858),
    (153.02357491718442, -35.92737075691838, 2.0319843053652145),
    (75.72552696812195, 35.411296257163585, 2.4307605726288295),
    (34.171729567550784, 23.28054282157197, 2.2326725402190837),
    (104.52095413949532, 10.850514896069505, 0.963564923153482),
    (134.80952467606244, 8.748272037100769, 2.440191935494113),
    (55.11906504657159, 8.071461627451939, 1.836002801037151),
    (63.739064243926855, -33.25626590508443, 0.789666271832574),
    (162.24849579264054, 37.957580015100305, 2.0877834320819773),
    (127.83563913976576, -31.847209524283393, 0.8699881242705589),
    (91.96559564383425, -11.19950597829483, 0.5465743598934991),
    (162.4358107712409, 12.128129710376605, 0.6685263523371097),
    (122.7868632283188, 37.225562645785914, 2.3147027722883813),
    (60.29723806499354, -9.240846862261911, 0.5931808577995041),
    (109.78835354166468, -38.82190232142649, 0.9514303298531166),
    (31.94440005970344, -8.068910877916736, 0.5835818571147906),
]

FOREST_80 = [
    (91.5695249054298, 18.16599744933778, 0.8229646231006167),
    (67.59136228608595, -16.914188888104746, 1.4392676826270576),
    (142.48246596427327, -29.145756508848244, 1.9973310551568157),
    (66.90803869745989, 25.76840555006349, 1.1470600709483703),
    (119.42953787322497, -13.005873368259628, 0.8436406337605216),
    (66.30757140762881, -35.07273276477265, 1.7639364852575408),
    (136.09214042743272, -10.940447792728804, 1.0073620204374583),
    (135.16748775093149, 29.589762088535565, 1.525847631403513),
    (41.72560303463247, -30.58960443637126, 0.8035550704459171),
    (151.35926164227737, 0.2117602655606916, 2.1167570217429366),
    (106.4085352847067, 35.98451135291762, 1.9771873432878706),
    (31.55061183069399, -3.7842201517247958, 1.951267007588482),
    (113.65168126406274, 13.238606691671244, 1.2492683232984731),
    (83.53058518879229, 33.87752258757004, 1.5509719142369025),
    (159.08890727543837, -24.417037532075334, 0.9624742036756018),
    (66.42383297325068, 1.4208383352619478, 1.8362609463457635),
    (50.50915156741502, 36.441901468502294, 1.2606263155002768),
    (167.62962808857333, 29.23162154828114, 0.9141505924705351),
    (47.87912884813158, 19.11030679844434, 2.263489568031606),
    (114.7866440942513, -35.49385257448057, 1.5803755067880068),
    (92.22302309571901, -33.56828226600459, 0.5363006047251149),
    (83.05463598568119, -9.114621078023688, 0.7320934640261774),
    (30.782591086304706, 22.058654769939075, 0.6558905665827937),
    (102.53917247969352, -2.2710782094338953, 2.444604820776596),
    (153.01093119050145, 19.164338991648904, 1.143197157852919),
    (167.81347923940643, 8.762356039919723, 1.5324618228393116),
    (166.03025708856964, -38.43767557397702, 0.6245133615057683),
    (125.46133884792938, 1.8592163457297133, 0.8399052422238207),
    (50.55387658480515, -13.469112725156414, 0.8732438249639625),
    (151.18575908657812, 37.49536461881337, 2.1821257239141643),
    (137.8762750633532, 12.334216640338916, 1.1190891237082454),
]


def _forest(trees, speed=10.0):
    return parse_scenario({"start": [0, 0], "path": [[0, 0], [200, 0]], "speed": speed, "duration": 120,
                           "obstacles": [{"circle": {"center": [x, y], "radius": r}, "known": False}
                                         for x, y, r in trees]})


def _bridged(monkeypatch):
    """Sensed shapes bridged like fences (as before h-sensed2)."""
    zones = flight_mod.SafetyZones
    monkeypatch.setattr(flight_mod, "SafetyZones", lambda *a, unbridged_from=None, **k: zones(*a, **k))


def _avoided_then_hit(trees, seed, undo):
    """The forest flown: the goal reached more than AVOID_MARGIN clear of every tree;
    then with the fix undone (undo()): a collision."""
    scn = _forest(trees)
    res = run_scenario(scn, seed=seed)
    clear = float(World(scn.obstacles).clearance(res.xs, res.ys).min())
    assert res.outcome.value == "goal_reached" and not res.collided and clear > 2.0, clear
    undo()
    assert run_scenario(scn, seed=seed).collided


def test_a_course_turned_back_from_the_motion_is_flown_as_a_velocity():
    # flying east at 8 m/s, a re-planned route asks for a course back west: the course
    # loop would turn at 8 m/s (the turn first), the velocity loop brakes
    fs = FlightStack()
    sp = Setpoint()
    sp.horizontal, sp.course_rad, sp.speed_mps = COURSE, math.radians(170.0), 3.0
    m = types.SimpleNamespace(t=1.0, x=0.0, y=0.0, vx=8.0, vy=0.0, psi=0.0)
    out = fs._range_limit(sp, m)
    assert out.horizontal == VELOCITY and out.vx_mps == pytest.approx(3.0 * math.cos(math.radians(170.0)))
    assert sp.horizontal == COURSE                       # guidance's own setpoint is left alone
    sp.course_rad = math.radians(30.0)                   # a bend the course loop flies: unchanged
    assert fs._range_limit(sp, m) is sp
    m.vx = 1.0                                           # slow: the course loop is a velocity loop there
    sp.course_rad = math.radians(170.0)
    assert fs._range_limit(sp, m) is sp


@pytest.mark.flight
def test_a_forest_where_a_turned_back_course_hit_a_tree_at_10_mps(monkeypatch):
    # forest-49: a tree seen from 27 m, re-planned around; the route turns back and the
    # course loop swung the vehicle round at 7-8 m/s into the next tree (the demand away
    # from it, the safety layer let it be). With the sensed shapes bridged as before (the
    # corridors open, the route does not turn back here), so that the turn alone is tested
    _bridged(monkeypatch)
    # undone: the turn flown as a course, as before
    _avoided_then_hit(FOREST_49, 49, lambda: monkeypatch.setattr(flight_mod, "TURN_COS", -2.0))


def _zones(*trees):
    return SafetyZones([Circle((x, y), r) for x, y, r in trees], 5.0, 4.0)


def test_latched_sides_follow_their_obstacle_when_the_zones_are_renumbered():
    old = _zones((50.0, 12.0, 1.0), (50.0, -12.0, 1.0))
    # the same two trees seen better (grown, moved a little) and a new one first in order
    new = _zones((80.0, 0.0, 1.0), (50.3, 12.2, 1.6), (49.8, -12.1, 1.4))
    assert carry_sides(old, new, {1: -1, 0: 1}) == {2: -1, 1: 1}
    # an obstacle gone (its points cleared) takes its side with it
    assert carry_sides(old, _zones((50.0, 12.0, 1.0)), {1: -1, 0: 1}) == {0: 1}
    # two old zones now one (their points merged), latched both ways: Eq. 13 picks again
    merged = SafetyZones([Polygon(((49.0, -13.0), (51.0, -13.0), (51.0, 13.0), (49.0, 13.0)))], 5.0, 4.0)
    assert carry_sides(old, merged, {1: -1, 0: 1}) == {}
    assert carry_sides(None, new, {0: 1}) == {}


@pytest.mark.flight
def test_a_forest_where_sides_kept_by_zone_index_doubled_back_into_a_tree(monkeypatch):
    # forest-0, the turned-back course flown as a course and the sensed shapes bridged,
    # as before (so that the sides alone are tested): sides latched by zone index forced routes round other trees the wrong way
    # (a route doubling back from 10 m/s) and the vehicle hit one
    monkeypatch.setattr(flight_mod, "TURN_COS", -2.0)
    _bridged(monkeypatch)
    # undone: the sides kept by index, as before
    _avoided_then_hit(FOREST_0, 0, lambda: monkeypatch.setattr(flight_mod, "carry_sides", lambda o, n, sides: sides))


def test_no_corridor_beside_a_sensed_shape_is_closed_by_a_bridge():
    # two trees 13.5 m apart edge to edge: their zones (5 m) leave a 3.5 m corridor,
    # under AVD_GAP's 4 m. Fences: bridged, as ever; sensed shapes (from index 1 on,
    # or a fence beside one): left open
    trees = [Circle((50.0, 7.75), 1.0), Circle((50.0, -7.75), 1.0)]
    assert len(SafetyZones(trees, 5.0, 4.0).zones) > 2
    assert len(SafetyZones(trees, 5.0, 4.0, unbridged_from=1).zones) == 2
    three = trees + [Circle((50.0, 23.25), 1.0)]
    assert len(SafetyZones(three, 5.0, 4.0, unbridged_from=2).zones) == 4    # only the fences' corridor


@pytest.mark.flight
def test_a_forest_closed_by_bridges_between_sensed_shapes(monkeypatch):
    # forest-80: the sensed trees' zones, a little larger than the trees', closed every
    # corridor under AVD_GAP round the vehicle (the field's trees are 14 m apart, the
    # known planner's threshold exactly): no path, the mission given up in LOITER
    scn = _forest(FOREST_80)
    res = run_scenario(scn, seed=80)
    clear = float(World(scn.obstacles).clearance(res.xs, res.ys).min())
    assert res.outcome.value == "goal_reached" and clear > 2.0, (res.outcome, clear)
    _bridged(monkeypatch)                                # undone
    assert run_scenario(scn, seed=80).outcome.value == "no_path"
