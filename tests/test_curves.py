"""Spline and arc waypoints flown as ArduCopter's curves (docs/contract.md §4.5 "Splines
and arcs"), and ArduPilot's autotest missions (our copies in tests/data/ardupilot/)
uploaded over MAVLink and flown: the items reached in order, their altitudes, the curves
within CURVE_BOUND_M of ArduCopter's (worked out in tests/ardupilot_missions.py from the
formulas, not from autopilot/), loiter turns at their altitude and radius, the nav delay.
Fast: the geometry against the formulas, the upload checks, the jump look-ahead; flight
tier (in-memory flights): an arc (also across an exclusion fence) and the missions."""
import math

import pytest

from ardupilot_missions import (ARC, NAV_LAST, SPLINE, TAKEOFF, WP, arducopter_curves, circle_arc, distance,
                                hermite, load, moved)  # noqa: F401
from autopilot.common.curves import arc_exit_vector, arc_points, spline_coefficients, spline_points, spline_tangent
from autopilot.common.mission import DO_JUMP, MissionItem
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.items import FENCE, Item, home_item, mission_item_to_enu, validate_mission
from autopilot.common.frames import GeoOrigin
from autopilot.navigation.modes.auto import NAV_COMMANDS
from autopilot.navigation.sequencer import MissionSequencer
from vehicle import Vehicle

ACCEPTED = mav.MAV_MISSION_ACCEPTED
CURVE_BOUND_M = 2.0        # the flown track's largest distance from ArduCopter's curve (measured: 1.6)
O = GeoOrigin(48.6656, 6.1557, 200.0)


# -- the geometry against the formulas ------------------------------------------------------------
def test_spline_ends_and_tangents_are_the_hermite_formulas():
    p0, p1, v0, v1 = (0.0, 0.0, 10.0), (40.0, 20.0, 30.0), (0.0, 40.0, 0.0), (40.0, -20.0, 5.0)
    c = spline_coefficients(p0, p1, v0, v1)
    ref = hermite(p0, p1, v0, v1, n=10)
    from autopilot.common.curves import spline_point
    for k, q in enumerate(ref):
        assert spline_point(c, k / 10) == pytest.approx(q, abs=1e-9)
    assert spline_tangent(c, 0.0) == pytest.approx(v0) and spline_tangent(c, 1.0) == pytest.approx(v1)
    # long tangents are scaled to 4 |P1 - P0| in sum (SplineCurve), both by the same factor
    c = spline_coefficients((0, 0, 0), (10, 0, 0), (0, 60, 0), (0, 60, 0))
    assert spline_tangent(c, 0.0) == pytest.approx((0, 20, 0)) and spline_tangent(c, 1.0) == pytest.approx((0, 20, 0))
    # sampled: both ends, chords of at most 4 m, every point on the curve
    pts = spline_points(p0, p1, v0, v1)
    assert pts[0] == p0 and pts[-1] == p1
    assert max(math.dist(a[:2], b[:2]) for a, b in zip(pts, pts[1:])) <= 4.0 + 1e-6
    dense = hermite(p0, p1, v0, v1, n=2000)
    assert max(distance(q, dense) for q in pts) < 0.01


@pytest.mark.parametrize("angle", [180, -180, 90, -90, 270, -270, 45])
def test_arc_turns_clockwise_for_a_positive_angle_on_its_circle(angle):
    """From (0, 0) to (0, -40) (south): a clockwise arc (positive angle) bulges east of the
    chord whatever its angle (its centre west of the chord up to a half turn, east
    beyond), a counter-clockwise one west; radius 20 / sin(|angle| / 2)."""
    a, b = (0.0, 0.0, 10.0), (0.0, -40.0, 20.0)
    pts = arc_points(a, b, angle)
    R = 20.0 / math.sin(math.radians(abs(angle)) / 2)
    h = 20.0 / math.tan(math.radians(abs(angle)) / 2)
    centre = (-h if angle > 0 else h, -20.0)
    for p in pts:
        assert math.hypot(p[0] - centre[0], p[1] - centre[1]) == pytest.approx(R, abs=1e-6)
    sgn = 1.0 if angle > 0 else -1.0
    assert max(sgn * p[0] for p in pts) == pytest.approx(R + sgn * centre[0] if abs(angle) >= 180
                                                         else R - abs(centre[0]), abs=0.2)
    assert min(sgn * p[0] for p in pts) > -1e-6
    # the length along it: |angle| R; altitude linear in it
    s = [0.0]
    for p, q in zip(pts, pts[1:]):
        s.append(s[-1] + math.dist(p[:2], q[:2]))
    assert s[-1] == pytest.approx(math.radians(abs(angle)) * R, rel=0.01)
    for p, sk in zip(pts, s):
        assert p[2] == pytest.approx(10.0 + 10.0 * sk / s[-1], abs=0.05)
    assert pts[0] == a and pts[-1] == b
    assert max(distance(q, circle_arc(a, b, angle, 3000)) for q in pts) < 0.01


def test_arc_of_angle_0_is_straight_and_its_exit_tangent_is_the_turned_chord():
    assert arc_points((0, 0, 5), (30, 0, 5), 0.0) == [(0, 0, 5), (30, 0, 5)]
    # a half turn clockwise from (0, 0) to (0, -40) leaves heading west (-x)
    v = arc_exit_vector((0, 0, 0), (0, -40, 0), 180)
    assert v[0] == pytest.approx(-40.0) and v[1] == pytest.approx(0.0, abs=1e-9)


# -- upload ------------------------------------------------------------------------------------------
def _it(x, y, z, cmd, seq, p1=0.0):
    lat, lon = O.to_latlon(x, y)
    return Item(seq, 3, cmd, p1, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=z)


def test_arc_waypoints_are_accepted_with_their_location_and_a_bad_angle_is_refused_naming_the_item():
    H = home_item(O)
    ok = [H, _it(0, 0, 10, WP, 1), _it(0, -40, 10, ARC, 2, 270), _it(0, -80, 10, ARC, 3, -360)]
    assert validate_mission(ok) == (ACCEPTED, "")
    enu = mission_item_to_enu(ok[2], O)
    assert enu.command == ARC and enu.param1 == 270
    assert enu.x == pytest.approx(0.0, abs=0.02) and enu.y == pytest.approx(-40.0, abs=0.02) and enu.alt == 10
    assert math.isnan(mission_item_to_enu(_it(0, -40, 0.0, ARC, 2), O).alt)      # altitude 0 keeps
    res, text = validate_mission([H, _it(0, 0, 10, WP, 1), _it(0, -40, 10, ARC, 2, 400)])
    assert res == mav.MAV_MISSION_INVALID_PARAM1 and "item 2" in text and "arc angle" in text


def test_arcs_and_splines_come_back_as_uploaded_over_mavlink():
    v = Vehicle("paper-2")
    v.step(5)
    items = v.mission(v.item(TAKEOFF, alt=10), v.item(ARC, 30, 40, 12, p1=-270), v.item(SPLINE, 10, 20, 0.0, p1=3))
    assert v.upload(items) == ACCEPTED
    back = v.download()
    assert [(b.command, b.x, b.y, b.z, b.param1) for b in back[1:]] == \
        [(a.command, a.x, a.y, a.z, a.param1) for a in items[1:]]


def test_the_spline_look_ahead_follows_jumps_as_ap_mission_does():
    """SplineWaypoint's shape: spline 5, then DO_JUMP to 2 twice, then a waypoint: the NAV
    command after 5 is 2 while the jump has repeats left, then 7."""
    items = [MissionItem(SPLINE, 0, 0, 10)] * 6 + [MissionItem(DO_JUMP, param1=2, param2=2),
                                                    MissionItem(WP, 0, 0, 10)]
    seq = MissionSequencer(NAV_COMMANDS)
    seq.set_items(items)
    assert seq.next_nav_cmd(5) == 2
    seq.jumps[6] = 2
    assert seq.next_nav_cmd(5) == 7
    assert seq.next_nav(5) == 7            # the straight legs' look-ahead is unchanged


# -- AUTO's chords, the navigator fed by hand ---------------------------------------------------------
def chords_of(items, z=10.0, max_legs=400):
    """Start the mission on a navigator flying at (0, 0, z), report each leg done at its
    end -> [(item index, FlyLeg)] of the legs AUTO gave."""
    from test_mission_altitudes import complete_leg, flying_nav
    nav = flying_nav(z=z)
    nav.seq.set_items(items)
    nav.seq.start(nav.ctx, 0)
    from autopilot.common.messages import FlyLeg, GuidanceStatus, Measurement
    out, t = [], 1.0
    for _ in range(max_legs):
        if not nav.seq.active:
            break
        t += 0.1
        if not isinstance(nav.target, FlyLeg):           # a hold: its time passes
            t += 10.0
            nav.step(Measurement(t, nav.m.x, nav.m.y, nav.m.z), GuidanceStatus())
            continue
        out.append((nav.seq.index, nav.target))
        complete_leg(nav, t)
    return out


def test_auto_flies_splines_and_an_arc_as_chords_on_arducopters_curves_without_a_stop():
    """A waypoint north, a spline, a spline, a half-turn arc, a waypoint: every chord end on
    ArduCopter's curve (its tangents: the straight leg, then from the origin to the next
    point as a spline follows, then along the next leg), at most 4 m long, flown on to the
    next one (stop only at the mission's end)."""
    from autopilot.common.messages import FlyLeg
    items = [MissionItem(WP, 0.0, 40.0, 10.0), MissionItem(SPLINE, 40.0, 60.0, 15.0),
             MissionItem(SPLINE, 60.0, 20.0, 10.0), MissionItem(ARC, 60.0, -20.0, 12.0, param1=180.0),
             MissionItem(WP, 0.0, -20.0, 12.0)]
    legs = chords_of(items)
    assert all(isinstance(t, FlyLeg) for _, t in legs)
    assert [i for i, _ in legs][0] == 0 and legs[-1][0] == 4
    ref = {1: hermite((0, 40, 10), (40, 60, 15), (0, 40, 0), (60, -20, 0)),
           2: hermite((40, 60, 15), (60, 20, 10), (60, -20, 0), (0, -40, 2)),
           3: circle_arc((60, 20, 10), (60, -20, 12), 180.0)}
    for i, poly in ref.items():
        mine = [t for k, t in legs if k == i]
        assert len(mine) >= 4
        for t in mine:
            assert distance((t.x1_m, t.y1_m), poly) < 0.02, (i, t)
            assert math.hypot(t.x1_m - t.x0_m, t.y1_m - t.y0_m) <= 4.0 + 1e-6
            assert not t.stop_at_end and t.next_xy is not None
        assert (mine[-1].x1_m, mine[-1].y1_m) == (items[i].x, items[i].y)
    # the spline's altitude: the cubic's (z from 10 to 15 with flat end tangents in z)
    mid = [t for k, t in legs if k == 1][len([1 for k, _ in legs if k == 1]) // 2]
    assert 10.0 < mid.z_m < 15.0
    # the arc: altitude linear along it, 10 -> 12
    arc = [t for k, t in legs if k == 3]
    assert arc[len(arc) // 2].z_m == pytest.approx(11.0, abs=0.3)
    # the straight waypoint into the spline aims at the spline's first chord end
    wp = legs[0][1]
    first = [t for k, t in legs if k == 1][0]
    assert wp.next_xy == (first.x1_m, first.y1_m) and not wp.stop_at_end
    assert legs[-1][1].stop_at_end                       # the mission's end


def test_a_spline_with_a_hold_stops_there_and_the_next_one_starts_with_no_tangent():
    items = [MissionItem(SPLINE, 0.0, 40.0, 10.0, param1=2.0), MissionItem(SPLINE, 40.0, 40.0, 10.0)]
    legs = chords_of(items)
    first = [t for k, t in legs if k == 0]
    assert first[-1].stop_at_end                                      # the hold: a stop
    # V0 = V1 = 0 for both: straight lines (a Hermite with no tangents)
    assert all(abs(t.x1_m) < 1e-6 for t in first)
    assert all(abs(t.y1_m - 40.0) < 1e-6 for k, t in legs if k == 1)


# -- flights -----------------------------------------------------------------------------------------
def fly(v, items, max_s, until_seq=None, fence=None):
    """Upload over MAVLink, AUTO, arm; -> (track [(t, x, y, z)], reached [(seq, t, pos)])."""
    if fence is not None:
        assert v.upload(fence, FENCE) == ACCEPTED
    assert v.upload(items) == ACCEPTED
    assert v.set_mode("AUTO") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    track, reached = [], []
    nav = v.flight.nav
    for _ in range(int(max_s / 0.04)):
        v.step(10)
        track.append((v.t, *v.pos))
        for m in v.take("MISSION_ITEM_REACHED"):
            reached.append((m.seq, v.t, v.pos))
        v.inbox.clear()         # nothing else is read: a growing inbox made each take() slower (O(n^2))
        if (not nav.armed and v.t > 5) or (until_seq is not None and reached and reached[-1][0] >= until_seq):
            break
    return track, reached


def during(track, reached, seq):
    """The track while item seq was flown (its last time): from the item before it reached
    to it reached."""
    r = max(k for k, x in enumerate(reached) if x[0] == seq)
    return _between(track, reached, r)


def _between(track, reached, r):
    t0, t1 = (reached[r - 1][1] if r > 0 else 0.0), reached[r][1]
    return [p[1:] for p in track if t0 < p[0] <= t1]


def flown_nav(items, reached):
    """The NAV items in the order reached: [(its index in reached, (command, x, y, z,
    param1))] about the vehicle's origin (None where it has no location or altitude 0)."""
    out = []
    origin = GeoOrigin(items[0].lat, items[0].lon, items[0].z)
    for r, (seq, _, _) in enumerate(reached):
        it = items[seq]
        if it.command > NAV_LAST or it.command == TAKEOFF:
            continue
        enu = mission_item_to_enu(it, origin)
        out.append((r, (it.command, enu.x if enu.has_position else None, enu.y if enu.has_position else None,
                        enu.alt if math.isfinite(enu.alt) and enu.alt > 0 else None, it.param1)))
    return out


def curve_deviation(items, track, reached, start):
    """-> {seq: the largest horizontal distance of the track from ArduCopter's curve while
    flying that spline or arc (every time it was flown)}, the first 2 m left out (the
    vehicle joins at the previous leg's corner)."""
    nav = flown_nav(items, reached)
    ref = arducopter_curves([n for _, n in nav], start)
    out = {}
    for k, poly in ref.items():
        r = nav[k][0]
        pts = [p for p in _between(track, reached, r) if math.dist(p[:2], poly[0][:2]) > 2.0]
        if pts:
            seq = reached[r][0]
            out[seq] = max(out.get(seq, 0.0), max(distance(p, poly) for p in pts))
    return out


@pytest.mark.flight
def test_an_arc_is_flown_on_its_circle_without_a_stop():
    v = Vehicle("paper-2", start=(0.0, 0.0))
    v.step(5)
    items = v.mission(v.item(TAKEOFF, alt=10), v.item(WP, 0, 30, 10), v.item(ARC, 0, 0, 14, p1=180),
                      v.item(WP, -20, 0, 14))
    track, reached = fly(v, items, 60, until_seq=4)
    assert [s for s, _, _ in reached] == [1, 2, 3, 4]
    arc = circle_arc((0, 30, 10), (0, 0, 14), 180)
    pts = during(track, reached, 3)
    assert max(p[0] for p in pts) > 13.5                 # clockwise going south: east of the chord
    assert max(distance(p, arc) for p in pts if p[1] < 27) < CURVE_BOUND_M
    t2, t3 = reached[1][1], reached[2][1]
    speeds = [math.dist(a[1:3], b[1:3]) / 0.04 for a, b in zip(track, track[1:]) if t2 + 1.0 < a[0] < t3 - 1.0]
    assert min(speeds) > 2.0                              # no stop at the chords
    assert reached[2][2][2] == pytest.approx(14.0, abs=0.7)


@pytest.mark.flight
def test_an_arc_across_an_exclusion_fence_is_flown_around_it():
    v = Vehicle("paper-2", start=(0.0, 0.0))
    v.step(5)
    o = v.origin
    lat, lon = o.to_latlon(15.0, 15.0)                    # on the arc's circle, east of the chord
    fence = [Item(0, 5, 5004, 4.0, 0, 0, 0, int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0, mission_type=FENCE)]
    items = v.mission(v.item(TAKEOFF, alt=10), v.item(WP, 0, 30, 10), v.item(ARC, 0, 0, 10, p1=180),
                      v.item(WP, -20, 0, 10))
    track, reached = fly(v, items, 80, until_seq=4, fence=fence)
    assert [s for s, _, _ in reached] == [1, 2, 3, 4]
    assert min(math.hypot(p[1] - 15.0, p[2] - 15.0) for p in track) > 4.0      # never inside the fence


# -- ArduPilot's autotest missions (flight tier) ----------------------------------------------------
def fly_file(name, max_s, until_seq=None):
    """The file's mission moved to a vehicle at paper-2's home, flown -> (vehicle, items,
    track, reached)."""
    v = Vehicle("paper-2", start=(0.0, 0.0))
    v.step(5)
    items, home = load(name)
    items = moved(items, home, v.origin)
    return (v, items, *fly(v, items, max_s, until_seq))


@pytest.mark.flight
def test_wparcs_flies_every_arc_in_order_on_arducopters_circles():
    v, items, track, reached = fly_file("WPArcs.txt", 900)
    assert [s for s, _, _ in reached] == list(range(1, 19))
    dev = curve_deviation(items, track, reached, (0.0, 0.0, 10.0))
    print("WPArcs curve deviation (m):", {k: round(d, 2) for k, d in dev.items()})
    assert set(dev) == {s for s in range(2, 18) if items[s].command == ARC}
    assert max(dev.values()) < CURVE_BOUND_M, dev
    # the autotest's own check: from 15 to 16 (south, +180) east of the line
    p15 = mission_item_to_enu(items[15], v.origin)
    assert max(p[0] for p in during(track, reached, 16)) > p15.x + 30.0
    for s, _, pos in reached[1:17]:
        assert pos[2] == pytest.approx(10.0, abs=1.0), s
    assert not v.flight.nav.armed                     # RTL landed


@pytest.mark.flight
def test_splinewaypoint_flies_its_splines_and_jumps_on_arducopters_curves():
    v, items, track, reached = fly_file("SplineWaypoint.txt", 1200)
    order = [s for s, _, _ in reached]
    # DO_JUMP (7) back to 3 twice: 3..6 three times (a jump is no NAV command: never "reached")
    assert order == [1, 2, 3, 4, 5, 6, 3, 4, 5, 6, 3, 4, 5, 6, 8, 9, 10, 11, 12, 13], order
    alts = {2: 20, 3: 50, 4: 20, 5: 20, 6: 50, 8: 100, 9: 100, 10: 100, 11: 100, 12: 100}
    for s, _, pos in reached:
        if s in alts:
            assert pos[2] == pytest.approx(alts[s], abs=1.5), (s, pos)
    # curves: every pass (the look-ahead through the jump included) within the bound
    dev = curve_deviation(items, track, reached, (0.0, 0.0, 10.0))
    print("SplineWaypoint curve deviation (m):", {k: round(d, 2) for k, d in dev.items()})
    assert set(dev) == {3, 4, 5, 6, 9, 11}
    assert max(dev.values()) < CURVE_BOUND_M, dev
    assert not v.flight.nav.armed


@pytest.mark.flight
def test_splinelastwaypoint_reaches_its_last_spline_at_100_m():
    v, items, track, reached = fly_file("SplineLastWaypoint.txt", 200, until_seq=2)
    assert [s for s, _, _ in reached] == [1, 2]
    p2 = mission_item_to_enu(items[2], v.origin)
    assert math.hypot(reached[1][2][0] - p2.x, reached[1][2][1] - p2.y) < 2.5
    assert reached[1][2][2] == pytest.approx(100.0, abs=1.5)
    dev = curve_deviation(items, track, reached, (0.0, 0.0, 10.0))
    print("SplineLastWaypoint curve deviation (m):", {k: round(d, 2) for k, d in dev.items()})
    assert max(dev.values()) < CURVE_BOUND_M, dev


@pytest.mark.flight
def test_copter_mission_flies_in_order_at_its_altitudes_and_returns():
    v, items, track, reached = fly_file("copter_mission.txt", 600)
    order = [s for s, _, _ in reached]
    # the NAV items in ArduCopter's order, the jump (10) back to 8 once; CONDITION_YAW (3)
    # runs during the loiter (4) and, as DO_JUMP, is not reported reached by uqh
    assert order == [1, 2, 4, 5, 6, 7, 8, 9, 8, 9, 11, 12], order
    at = {}
    for s, _, pos in reached:
        at.setdefault(s, pos)
    for s, z in {2: 20, 4: 20, 5: 20, 6: 40, 7: 20, 8: 20, 9: 20, 11: 20}.items():
        assert at[s][2] == pytest.approx(z, abs=1.0), (s, at[s])
    assert not v.flight.nav.armed and math.hypot(v.pos[0], v.pos[1]) < 2.0


@pytest.mark.flight
def test_loiterturns_circles_each_at_its_altitude_and_radius():
    v, items, track, reached = fly_file("LoiterTurns.txt", 600)
    assert [s for s, _, _ in reached] == [1, 2, 3, 4, 5]
    centres = {2: (0.0, 0.0), 3: None, 4: None}
    for s in (3, 4):
        p = mission_item_to_enu(items[s], v.origin)
        centres[s] = (p.x, p.y)
    for s, r, z in ((2, 5.0, 20.0), (3, 5.0, 25.0), (4, 10.0, 30.0)):
        pts = during(track, reached, s)
        cx, cy = centres[s]
        near = [abs(math.hypot(p[0] - cx, p[1] - cy) - r) < 1.5 for p in pts]
        first = near.index(True)                               # the approach flown, on the circle
        on = [p for p, n in zip(pts[first:], near[first:]) if n]
        assert len(on) > 0.9 * len(pts[first:]), s
        assert all(abs(p[2] - z) < 1.0 for p in on), s
        # the turns flown: the angle swept around the centre
        ang = [math.atan2(p[1] - cy, p[0] - cx) for p in on]
        swept = sum(abs(math.remainder(b - a, math.tau)) for a, b in zip(ang, ang[1:]))
        turns = items[s].param1
        assert swept == pytest.approx(turns * math.tau, rel=0.1), (s, swept)


@pytest.mark.flight
def test_navdelay_holds_60_s_then_returns():
    v, items, track, reached = fly_file("NavDelay.txt", 300)
    assert [s for s, _, _ in reached] == [1, 2, 3, 4]
    t = {s: tt for s, tt, _ in reached}
    assert 60.0 <= t[3] - t[2] <= 61.0
    pts = during(track, reached, 3)
    p2 = reached[1][2]
    assert max(math.dist(p, p2) for p in pts) < 1.0               # it waits where it is
    assert not v.flight.nav.armed


@pytest.mark.flight
def test_qgc_arducopter_sitl_plan_flies_in_order_with_its_spline_and_circle():
    v, items, track, reached = fly_file("qgc_arducopter_sitl.plan", 600)
    assert [s for s, _, _ in reached] == [1, 2, 3, 4, 5, 6, 7]
    for s, z in {2: 15, 3: 20, 4: 20, 5: 15}.items():
        assert reached[s - 1][2][2] == pytest.approx(z, abs=1.0), s
    dev = curve_deviation(items, track, reached, (0.0, 0.0, 15.0))
    print("QGC plan curve deviation (m):", {k: round(d, 2) for k, d in dev.items()})
    assert set(dev) == {4, 5} and max(dev.values()) < CURVE_BOUND_M, dev
    assert not v.flight.nav.armed


# -- a real client over loopback (process tier) -----------------------------------------------------
@pytest.mark.process
def test_pymavlink_uploads_wparcs_and_sees_its_arcs_flown_on_their_sides(tmp_path):
    """A pymavlink script uploads ArduPilot's WPArcs mission (moved to paper-2's home) with
    MISSION_ITEM_INT, flies it in AUTO and sees MISSION_ITEM_REACHED 1..5 in order; the
    arcs north from item 2: -90 (counter-clockwise) east of its chord, +90 west, -180 east
    by its radius (11 m)."""
    import time as _time
    from pymavlink.dialects.v20 import ardupilotmega as pm
    from sitl import Sitl, command, connect, free_port, recv
    from test_missions_mavlink import upload
    from uqh_sitl.scenarios.scenario import load_scenario
    origin = GeoOrigin(*load_scenario("paper-2").home)
    items, home = load("WPArcs.txt")
    items = moved(items, home, origin)
    msgs = [pm.MAVLink_mission_item_int_message(1, 1, it.seq, it.frame, it.command, int(it.seq == 0), 1,
                                                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, 0)
            for it in items]
    chord_x = origin.to_enu(items[3].lat, items[3].lon)[0]
    port = free_port()
    with Sitl(tmp_path, scenario="paper-2", speed="5", gcs_ports=[port]):
        c = connect(port)
        assert upload(c, msgs) == pm.MAV_MISSION_ACCEPTED
        assert command(c, 176, 1, 3) == 0                                  # AUTO
        for _ in range(100):                                               # arm, once it has a fix
            if command(c, 400, 1) == 0:
                break
            _time.sleep(0.2)
        reached, east = [], {3: [], 4: [], 5: []}
        end = _time.monotonic() + 90
        while len(reached) < 5 and _time.monotonic() < end:
            m = recv(c, ["MISSION_ITEM_REACHED", "LOCAL_POSITION_NED"], 2)
            if m is None:
                continue
            if m.get_type() == "MISSION_ITEM_REACHED":
                reached.append(m.seq)
            elif len(reached) >= 2 and reached[-1] + 1 in east:
                east[reached[-1] + 1].append(m.y - chord_x)                  # NED y is east
        assert reached == [1, 2, 3, 4, 5]
        assert max(east[3]) > 3.0 and max(east[4]) < 1.0 and min(east[4]) < -3.0
        assert max(east[5]) > 9.0
