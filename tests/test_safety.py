"""The safety layer under the planner (autopilot/avoidance/safety.py, ArduCopter's
AC_Avoid simple avoidance): the limit itself, then whole flights in memory (the plant
and the flight stack) straight at an obstacle with the planner off, so that only the
layer stands between the demand and the obstacle."""
import math

import pytest

from approach import fly_at
from autopilot.avoidance.safety import Behaviour, SafetyConfig, SafetyLayer, stop_speed, stopping_distance
from autopilot.common.frames import tilt_accel_enu
from autopilot.common.geometry import Circle, Polygon
from autopilot.flight import FlightStack
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.items import FENCE, obstacles_fence_items
from autopilot.params import Params
from vehicle import Vehicle

WALL = Polygon(((0.0, -100.0), (10.0, -100.0), (10.0, 100.0), (0.0, 100.0)))   # its face at x = 0
CFG = SafetyConfig(margin_m=2.0, accel_mps2=5.0, reaction_s=0.6)


def layer(behave=Behaviour.SLIDE, obstacles=(WALL,), **kw):
    return SafetyLayer(SafetyConfig(margin_m=2.0, accel_mps2=5.0, reaction_s=0.6, behave=behave, **kw), obstacles)


# -- Eq. S1 ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("s", [0.1, 1.0, 7.5, 40.0, 300.0])
def test_the_stop_speed_stops_exactly_within_the_distance(s):
    v = stop_speed(s, 5.0, 0.6)
    assert stopping_distance(v, 5.0, 0.6) == pytest.approx(s, rel=1e-9)
    assert stop_speed(s, 5.0, 0.0) == pytest.approx(math.sqrt(2 * 5.0 * s))


def test_no_speed_is_allowed_towards_a_boundary_at_or_inside_the_margin():
    assert stop_speed(0.0, 5.0, 0.6) == 0.0
    assert stop_speed(-1.0, 5.0, 0.6) == 0.0


# -- the limit -------------------------------------------------------------------------------------
def point_mass(sl, x0, vd, lag_s=1.0 / 3.0, delay_s=0.3, a_max=6.5, t_max=30.0):
    """A vehicle whose velocity follows the limited demand with a delay and a first-order
    lag, at most a_max: -> the closest it came to the wall's face (x = 0) and the final
    velocity."""
    dt = 0.004
    x, y = x0, 0.0
    vx = vy = 0.0
    queue = [(0.0, 0.0)] * int(round(delay_s / dt))
    closest = math.inf
    for k in range(int(t_max / dt)):
        lx, ly = sl.limit(k * dt, x, y, vx, vy, *vd)
        queue.append((lx, ly))
        cx, cy = queue.pop(0)
        ax, ay = (cx - vx) / lag_s, (cy - vy) / lag_s
        a = math.hypot(ax, ay)
        if a > a_max:
            ax, ay = ax * a_max / a, ay * a_max / a
        vx += ax * dt
        vy += ay * dt
        x += vx * dt
        y += vy * dt
        closest = min(closest, -x)
    return closest, (vx, vy)


@pytest.mark.parametrize("speed", [5.0, 10.0, 20.0])
def test_straight_at_a_wall_the_vehicle_stops_before_the_margin(speed):
    sl = layer()
    closest, (vx, vy) = point_mass(sl, -(speed * speed / 5.0 + 40.0), (speed, 0.0))
    assert 2.0 - 0.1 <= closest < 2.5          # stopped at the margin, not short of it by much
    assert abs(vx) < 0.05 and abs(vy) < 1e-9


@pytest.mark.parametrize("behave", [Behaviour.SLIDE, Behaviour.STOP])
def test_the_demand_towards_a_wall_is_limited_to_the_stop_speed(behave):
    sl = layer(behave)
    vx, vy = sl.limit(0.0, -5.0, 0.0, 0.0, 0.0, 20.0, 0.0)
    assert vx == pytest.approx(stop_speed(3.0, 5.0, 0.6))
    assert vy == 0.0
    assert sl.acting


def test_sliding_along_a_wall_keeps_the_tangential_speed():
    sl = layer(Behaviour.SLIDE)
    # 45 deg into the wall from 3 m: the normal part limited, the tangential 7.07 m/s kept
    vx, vy = sl.limit(0.0, -3.0, 0.0, 0.0, 0.0, 10 / math.sqrt(2), 10 / math.sqrt(2))
    assert vy == pytest.approx(10 / math.sqrt(2))
    assert vx == pytest.approx(stop_speed(1.0, 5.0, 0.6))
    # on the margin: no normal part at all, all the tangential speed
    vx, vy = sl.limit(0.0, -2.0, 0.0, 0.0, 0.0, 10 / math.sqrt(2), 10 / math.sqrt(2))
    assert (vx, vy) == pytest.approx((0.0, 10 / math.sqrt(2)), abs=1e-12)


def test_stop_scales_the_whole_demand_and_keeps_its_direction():
    sl = layer(Behaviour.STOP)
    vx, vy = sl.limit(0.0, -3.0, 0.0, 0.0, 0.0, 6.0, 8.0)
    # the braking along the whole demand: 6/10 of it towards the wall
    assert vx == pytest.approx(stop_speed(1.0, 5.0 * 0.6, 0.6))
    assert vy / vx == pytest.approx(8.0 / 6.0)


@pytest.mark.parametrize("behave", [Behaviour.SLIDE, Behaviour.STOP])
def test_inside_the_margin_only_outward_motion_is_let_through(behave):
    sl = layer(behave)
    for d in (1.9, 1.0, 0.2):
        for ang in range(0, 360, 15):
            a = math.radians(ang)
            dvx, dvy = 8.0 * math.cos(a), 8.0 * math.sin(a)
            vx, vy = sl.limit(0.0, -d, 0.0, 0.0, 0.0, dvx, dvy)
            assert vx <= 1e-12                     # never towards the wall (+x)
            if dvx < 0.0:                          # away from it: untouched
                assert (vx, vy) == (dvx, dvy)


def test_a_vehicle_already_closing_too_fast_is_asked_to_back_off():
    sl = layer(Behaviour.SLIDE)
    # 3 m from the wall (1 m from the margin), closing at 6 m/s, the demand still 2 m/s in
    vx, vy = sl.limit(0.0, -3.0, 0.0, 6.0, 0.0, 2.0, 0.0)
    allowed = stop_speed(1.0, 5.0, 0.6)
    assert vx == pytest.approx(allowed - (6.0 - allowed))
    assert vx < 0.0
    # and the tilt still accelerating it towards the wall asks for less again
    theta = math.atan(3.0 / 9.81)                   # pitched to 3 m/s^2 along +x (psi 0: East)
    assert tilt_accel_enu(0.0, theta, 0.0) == pytest.approx((3.0, 0.0))
    vx2, _ = sl.limit(0.0, -3.0, 0.0, 6.0, 0.0, 2.0, 0.0, 0.0, theta, 0.0)
    assert vx2 == pytest.approx(vx - 3.0 * sl.cfg.accel_lead_s)
    vx3, _ = sl.limit(0.0, -3.0, 0.0, 6.0, 0.0, 2.0, 0.0, 0.0, -theta, 0.0)   # braking: no credit
    assert vx3 == pytest.approx(vx)


def test_flying_past_a_corner_at_the_planners_distance_is_not_slowed():
    box = Polygon(((0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0)))
    sl = layer(obstacles=[box])
    for x in range(-80, 100, 2):                 # parallel to its south face, 5 m out
        out = sl.limit(0.0, float(x), -5.0, 15.0, 0.0, 15.0, 0.0)
        assert out == (15.0, 0.0)
        assert not sl.acting
    # heading at its corner from 30 m: limited
    out = sl.limit(0.0, -21.2, -21.2, 0.0, 0.0, 15 / math.sqrt(2), 15 / math.sqrt(2))
    assert sl.acting and math.hypot(*out) < 15.0


def test_circles_and_obstacles_added_at_run_time():
    sl = layer(obstacles=[])
    assert sl.limit(0.0, 0.0, 0.0, 0.0, 0.0, 10.0, 0.0) == (10.0, 0.0)
    sl.add_obstacle(Circle((10.0, 0.0), 5.0))           # a sensed obstacle, 5 m ahead
    vx, vy = sl.limit(0.0, 0.0, 0.0, 0.0, 0.0, 10.0, 0.0)
    assert vx == pytest.approx(stop_speed(3.0, 5.0, 0.6)) and vy == pytest.approx(0.0)
    assert sl.n_obstacles == 1


def test_in_a_concave_corner_neither_wall_is_approached():
    # an L's inside corner at the origin: walls x = 0 (for y > 0) and y = 0 (for x > 0)
    ell = Polygon(((0.0, 0.0), (30.0, 0.0), (30.0, -10.0), (-10.0, -10.0), (-10.0, 30.0), (0.0, 30.0)))
    sl = layer(obstacles=[ell])
    vx, vy = sl.limit(0.0, 2.0, 2.0, 0.0, 0.0, -6.0, -6.0)      # on both margins, into the corner
    assert vx >= -1e-9 and vy >= -1e-9


def test_off_and_far_away_it_changes_nothing():
    far = [Polygon(((1000.0 + i, 0.0), (1001.0 + i, 0.0), (1001.0 + i, 1.0))) for i in range(100)]
    sl = layer(obstacles=far)
    assert sl.limit(0.0, 0.0, 0.0, 20.0, 0.0, 20.0, 0.0) == (20.0, 0.0) and not sl.acting
    sl = layer(enable=False)
    assert sl.limit(0.0, -3.0, 0.0, 0.0, 0.0, 20.0, 0.0) == (20.0, 0.0)


@pytest.mark.parametrize("behave", [Behaviour.SLIDE, Behaviour.STOP])
def test_the_prefilters_change_nothing(behave):
    """The exact far-away tests (bounding boxes, the outline distance bound kept along the
    way, an edge's line, a stopping path beyond an edge's end) skip only what the full
    test skips: the same demands, flags, clearances and events, bit for bit, as the layer
    without them, along random walks past and into polygons (a concave one) and circles."""
    import random
    rng = random.Random(11)
    ell = Polygon(((0.0, 0.0), (30.0, 0.0), (30.0, -10.0), (-10.0, -10.0), (-10.0, 30.0), (0.0, 30.0)))
    tilted = Polygon(((60.0, 10.0), (75.0, 18.0), (68.0, 32.0), (53.0, 24.0)))
    shapes = [ell, tilted, Circle((40.0, 60.0), 6.0), WALL]
    fast, full = layer(behave, obstacles=shapes), layer(behave, obstacles=shapes)
    full.prefilter = False
    x, y, vx, vy = -60.0, -40.0, 0.0, 0.0
    acting = 0
    for k in range(20000):
        if k % 2000 == 0:                      # now and then a jump (a new walk)
            x, y = rng.uniform(-80.0, 120.0), rng.uniform(-60.0, 100.0)
        vx += rng.gauss(0.0, 0.6)
        vy += rng.gauss(0.0, 0.6)
        vx, vy = max(-18.0, min(18.0, vx)), max(-18.0, min(18.0, vy))
        x += vx * 0.004 * 10                   # 40 ms a step: the walk covers the area
        y += vy * 0.004 * 10
        vd = (vx + rng.gauss(0.0, 2.0), vy + rng.gauss(0.0, 2.0))
        att = (rng.gauss(0.0, 0.2), rng.gauss(0.0, 0.2), rng.uniform(-3.0, 3.0))
        a = fast.limit(k * 0.04, x, y, vx, vy, *vd, *att)
        b = full.limit(k * 0.04, x, y, vx, vy, *vd, *att)
        assert a == b and fast.acting == full.acting and fast.clearance_m == full.clearance_m, (k, x, y)
        acting += full.acting
    assert fast.events == full.events and len(full.events) >= 5
    assert 200 < acting < 19000            # limited on some steps, free on most


def test_a_stopping_path_beyond_an_edge_s_end_is_farther_than_the_reach():
    """The gate's cheap case (_beyond_edge_end) claims only what the exact distance
    (_seg_seg_dist) confirms, and it claims it for most such paths."""
    import random
    from autopilot.avoidance.safety import _beyond_edge_end, _seg_seg_dist
    rng = random.Random(5)
    claimed = far_beyond = 0
    for _ in range(20000):
        ax, ay, bx, by = (rng.uniform(-20.0, 20.0) for _ in range(4))
        px, py, qx, qy = (rng.uniform(-40.0, 40.0) for _ in range(4))
        reach = rng.uniform(0.5, 5.0)
        wx, wy = bx - ax, by - ay
        L = math.hypot(wx, wy)
        d = _seg_seg_dist(px, py, qx, qy, ax, ay, bx, by)
        if _beyond_edge_end(px, py, qx, qy, ax, ay, wx, wy, L, reach):
            claimed += 1
            assert d > reach
        sp, sq = ((px - ax) * wx + (py - ay) * wy) / L, ((qx - ax) * wx + (qy - ay) * wy) / L
        far_beyond += (sp < -reach - 1e-3 and sq < -reach - 1e-3) or (sp > L + reach + 1e-3 and sq > L + reach + 1e-3)
    assert claimed >= far_beyond > 1000


def test_one_statustext_per_interval():
    sl = layer()
    for k in range(3000):                           # 12 s, the layer acting all along
        sl.limit(k * 0.004, -3.0, 0.0, 0.0, 0.0, 20.0 if (k // 100) % 2 else 19.0, 0.0)
    assert len(sl.events) == 3                      # at 0, 5 and 10 s
    assert sl.events[0].severity == 4 and sl.events[0].text.startswith("Avoid: sliding")


# -- the parameters --------------------------------------------------------------------------------
def test_the_parameters_are_pushed_in_live():
    fs = FlightStack(Params(), obstacles=[WALL])
    c = fs.safety.cfg
    assert (c.enable, c.margin_m, c.behave, c.accel_mps2) == (True, 2.0, Behaviour.SLIDE, 5.0)
    fs.p.set("AVOID_MARGIN", 3.5)
    fs.p.set("AVOID_BEHAVE", 1)
    fs.p.set("AVOID_ENABLE", 2)                     # proximity only: the fences are not used
    fs.p.set("AVOID_ACCEL_MAX", 3.0)
    fs._push_params()
    c = fs.safety.cfg
    assert (c.enable, c.margin_m, c.behave, c.accel_mps2) == (False, 3.5, Behaviour.STOP, 3.0)
    assert fs.safety.n_obstacles == 1


# -- whole flights in memory ------------------------------------------------------------------------
@pytest.mark.parametrize("speed", [5.0, 10.0, 20.0])
def test_guided_velocity_straight_at_a_wall_stops_outside_the_margin(speed):
    r = fly_at(WALL, (-(speed * speed / 5.0 + 30.0), 0.0), (speed, 0.0))
    assert not r.collided and r.acted
    assert r.peak_speed_mps > speed - 0.5
    assert 1.9 < r.min_dist_m < 2.6 and r.end_speed_mps < 0.3


def test_without_the_layer_the_same_flight_hits_the_wall():
    r = fly_at(WALL, (-80.0, 0.0), (15.0, 0.0), params={"AVOID_ENABLE": 0}, max_s=15.0)
    assert r.collided and not r.acted


@pytest.mark.parametrize("wind", [(8.0, 0.0), (0.0, 8.0)])
def test_in_8_m_s_of_wind_the_stop_still_holds(wind):
    r = fly_at(WALL, (-80.0, 0.0), (15.0, 0.0), wind=wind, gust_std=1.0, seed=3)
    assert not r.collided and r.min_dist_m > 2.0 - 0.5


def test_sliding_along_a_wall_in_flight_keeps_moving_along_it():
    # 30 deg off the wall's normal: it slides along the face and does not stop
    a = math.radians(30.0)
    r = fly_at(WALL, (-80.0, -60.0), (12.0 * math.cos(a), 12.0 * math.sin(a)), max_s=12.0)
    assert not r.collided and r.min_dist_m > 1.5
    assert r.end_speed_mps > 12.0 * math.sin(a) - 1.5


def test_the_leg_follower_s_course_is_limited_too():
    """A GUIDED go-to straight through the wall (a leg: COURSE setpoints), planner off."""
    r = fly_at(WALL, (-80.0, 0.0), None, goto=(60.0, 0.0), params={"WPNAV_SPEED": 1500})
    assert not r.collided and r.acted and r.min_dist_m > 1.5


def test_over_mavlink_guided_15_m_s_at_a_fenced_obstacle_stops_outside_the_margin():
    """The whole vehicle (tests/vehicle.py): the fence uploaded, GUIDED velocity 15 m/s
    straight at it, re-sent every second as a companion computer would; STATUSTEXT and
    the "avoid" flag tell the ground station."""
    square = Polygon(((145.0, 65.0), (175.0, 65.0), (175.0, 95.0), (145.0, 95.0)))
    v = Vehicle("paper-1", start=(160.0, 0.0), params={"AVD_ENABLE": 0})
    v.step(5)
    assert v.upload(obstacles_fence_items([square], v.origin), FENCE) == mav.MAV_MISSION_ACCEPTED
    v.guided_takeoff(10.0)
    closest, flags, peak = math.inf, set(), 0.0
    for k in range(int(20 / 0.04)):
        if k % 25 == 0:                             # NED: north 15 m/s
            v.send(mav.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 0b110111000111, 0, 0, 0, 15.0, 0, 0, 0, 0, 0, 0, 0))
        v.step(10)
        x, y, _ = v.pos
        closest = min(closest, square.distance(x, y))
        speed = math.hypot(v.plant.s[3], v.plant.s[4])
        peak = max(peak, speed)
        flags |= {m.value for m in v.take("NAMED_VALUE_INT") if m.name.rstrip("\0") == "avoid"}
        if peak > 14.0 and speed < 0.2:
            v.step(250)                             # a second more, the demand still standing
            closest = min(closest, square.distance(*v.pos[:2]))
            break
    assert peak > 14.0
    assert closest > 2.0 - 0.1                       # AVOID_MARGIN (2 m)
    assert math.hypot(v.plant.s[3], v.plant.s[4]) < 0.3
    assert any(t.startswith("Avoid: sliding") for t in v.texts())
    assert 4 in flags


@pytest.mark.parametrize("angle_deg", [30.0, 50.0, 65.0])
def test_stop_on_an_oblique_approach_brakes_for_its_whole_velocity(angle_deg):
    """STOP kills the whole velocity, so only the braking's component along the normal
    counts towards the wall: planned with all of it, a 17 m/s approach 50 deg off the
    normal went 1.5 m into the margin (bench/avoid.py seed 8315)."""
    a = math.radians(angle_deg)
    v = (17.0 * math.cos(a), 17.0 * math.sin(a))
    r = fly_at(WALL, (-110.0, -110.0 * math.tan(a) * 0.6), v, params={"AVOID_BEHAVE": 1}, max_s=20.0)
    assert not r.collided and r.acted
    assert r.entry_m < 0.5, r.entry_m
