"""Mission altitudes as ArduCopter reads them (docs/contract.md §4.5): altitude 0 in a
NAV item keeps an altitude (the previous destination's for waypoints, the current one
for loiters), lat/lon 0,0 keeps the position, the frames (AMSL, above home; terrain
refused: no terrain model), targets below the ground refused at upload, and a vehicle
that touches down outside a landing goes to ground idle, reports ON_GROUND and disarms
after DISARM_DELAY. Fast: the conversion, the sequencer on a Navigator fed by hand, the
detector, and short in-memory flights; one longer flight of a mission shaped like
ArduPilot's copter autotest mission is in the flight tier."""
import math

import pytest

from autopilot.common.frames import GeoOrigin
from autopilot.common.messages import FlyLeg, GuidanceStatus, Measurement, MotorsIdle
from autopilot.common.mission import (NAV_LOITER_TIME, NAV_LOITER_TURNS, NAV_LOITER_UNLIM, NAV_SPLINE_WAYPOINT,
                                      NAV_TAKEOFF, NAV_WAYPOINT, MissionItem)
from autopilot.common.modes import Mode
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.items import Item, home_item, mission_item_to_enu, validate_mission, validate_rally
from autopilot.navigation.land_detector import TouchdownDetector
from autopilot.navigation.navigator import Navigator
from vehicle import Vehicle

O = GeoOrigin(48.6656, 6.1557, 200.0)
H = home_item(O)
W, TO, RTL = mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH
ACCEPTED, PARAM7, FRAME = mav.MAV_MISSION_ACCEPTED, mav.MAV_MISSION_INVALID_PARAM7, mav.MAV_MISSION_UNSUPPORTED_FRAME


def it(x, y, z, cmd=NAV_WAYPOINT, frame=6, seq=1, **kw):
    lat, lon = O.to_latlon(x, y) if (x, y) != (0, 0) else (0.0, 0.0)
    return Item(seq, frame, cmd, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=z, **kw)


# -- the conversion and the upload checks ---------------------------------------------------------
@pytest.mark.parametrize("cmd", [NAV_WAYPOINT, NAV_SPLINE_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME,
                                 NAV_LOITER_TURNS])
@pytest.mark.parametrize("frame", [0, 3, 5, 6])
def test_altitude_0_in_a_nav_item_is_keep_in_every_frame(cmd, frame):
    got = mission_item_to_enu(it(30, 40, 0.0, cmd, frame), O)
    assert math.isnan(got.alt)                       # "keep", resolved when the item starts
    assert got.x == pytest.approx(30, abs=0.02) and got.y == pytest.approx(40, abs=0.02)
    assert math.isnan(mission_item_to_enu(it(30, 40, 0.004, cmd, frame), O).alt)   # < 1 cm is 0 (cm storage)
    assert validate_mission([H, it(30, 40, 0.0, cmd, frame)]) == (ACCEPTED, "")


def test_frames_absolute_and_relative_convert_to_above_home():
    assert mission_item_to_enu(it(30, 40, 212.5, frame=0), O).alt == pytest.approx(12.5)    # GLOBAL: AMSL
    assert mission_item_to_enu(it(30, 40, 212.5, frame=5), O).alt == pytest.approx(12.5)    # GLOBAL_INT
    assert mission_item_to_enu(it(30, 40, 12.5, frame=3), O).alt == 12.5                   # RELATIVE_ALT
    assert mission_item_to_enu(it(30, 40, 12.5, frame=6), O).alt == 12.5                   # RELATIVE_ALT_INT
    # take-off altitude 0 is a number (ArduCopter floors it 1 m above the ground), not "keep"
    assert mission_item_to_enu(it(0, 0, 0.0, NAV_TAKEOFF), O).alt == 0.0
    here = mission_item_to_enu(it(0, 0, 15.0), O)
    assert not here.has_position and here.alt == 15.0                  # lat = lon = 0: keep the position


@pytest.mark.parametrize("frame", [10, 11])
def test_terrain_frames_are_refused_naming_the_item(frame):
    res, text = validate_mission([H, it(10, 10, 20.0), it(30, 40, 15.0, frame=frame, seq=2)])
    assert res == FRAME and text.startswith("item 2:") and "terrain" in text
    res, text = validate_rally([Item(0, frame, 5100, x=int(48.6656e7), y=int(6.1557e7), z=20.0, mission_type=2)])
    assert res == FRAME and "terrain" in text


@pytest.mark.parametrize("item, home, why", [
    (it(30, 40, -2.0), None, "item 1: altitude -2.00 m is below home"),
    (it(30, 40, -0.5, NAV_LOITER_TIME, frame=3), None, "item 1: altitude -0.50 m is below home"),
    (it(30, 40, 190.0, frame=5), 200.0, "item 1: altitude 190.00 m AMSL is 10.00 m below home (200.00 m AMSL)"),
    (it(30, 40, 199.0, NAV_SPLINE_WAYPOINT, frame=0), 200.0, "item 1: altitude 199.00 m AMSL is 1.00 m below home"),
])
def test_a_destination_below_the_ground_is_refused_at_upload_with_param7(item, home, why):
    res, text = validate_mission([H, item], home)
    assert res == PARAM7 and text.startswith(why)


def test_what_is_not_below_the_ground_is_accepted():
    for item, home in [(it(30, 40, 200.0, frame=5), 200.0), (it(30, 40, 190.0, frame=5), None),
                       (it(30, 40, 0.0, frame=5), 200.0),                  # absolute 0: keep
                       (it(30, 40, -5.0, mav.MAV_CMD_NAV_LAND), None),     # LAND's altitude is not flown to
                       (it(30, 40, -5.0, mav.MAV_CMD_DO_SET_ROI_LOCATION), None)]:
        assert validate_mission([H, item], home) == (ACCEPTED, ""), item


def test_the_vehicle_refuses_an_amsl_waypoint_below_home_and_says_which():
    v = Vehicle("paper-2")
    v.step(5)
    z_home = v.home[2]
    bad = v.mission(v.item(TO, alt=10), v.item(W, 20, 20, 20.0), v.item(W, 30, 30, z_home - 3.0, frame=5))
    assert v.upload(bad) == PARAM7
    assert v.flight.nav.mission == []
    ok = v.mission(v.item(TO, alt=10), v.item(W, 30, 30, z_home + 3.0, frame=5))
    assert v.upload(ok) == ACCEPTED and v.flight.nav.mission[1].alt == pytest.approx(3.0, abs=1e-3)


# -- the sequencer resolves "keep" when the item starts ---------------------------------------------
def flying_nav(z=12.0, x=0.0, y=0.0):
    nav = Navigator()
    nav.step(Measurement(0.0, x, y, 0.0), GuidanceStatus())
    nav.armed, nav.landed, nav.mode = True, False, Mode.AUTO
    nav.m = Measurement(0.1, x, y, z)
    return nav


def complete_leg(nav, t, z=None):
    """Guidance reports the current leg done at its end (the vehicle at z, None: the
    leg's altitude); the navigator steps on."""
    tgt = nav.target
    g = GuidanceStatus()
    g.done, g.end_xy, g.z_target_m = tgt, (tgt.x1_m, tgt.y1_m), tgt.z_m
    nav.step(Measurement(t, tgt.x1_m, tgt.y1_m, tgt.z_m if z is None else z), g)


def test_a_waypoint_at_0_keeps_the_previous_destinations_altitude_and_0_0_keeps_the_position():
    nav = flying_nav(z=12.0)
    items = [MissionItem(NAV_WAYPOINT, 40.0, 0.0, 18.0), MissionItem(NAV_WAYPOINT, 40.0, 40.0),   # alt NaN: keep
             MissionItem(NAV_SPLINE_WAYPOINT, 0.0, 40.0), MissionItem(NAV_WAYPOINT, alt=25.0),
             MissionItem(NAV_WAYPOINT)]
    nav.seq.set_items(items)
    nav.seq.start(nav.ctx, 0)
    assert isinstance(nav.target, FlyLeg) and nav.target.z_m == 18.0
    complete_leg(nav, 1.0)
    assert (nav.target.x1_m, nav.target.y1_m, nav.target.z_m) == (40.0, 40.0, 18.0)    # not 0, not 12
    complete_leg(nav, 2.0)
    assert nav.seq.curve[0][-1] == (0.0, 40.0, 18.0)              # a spline too (its chords' end)
    t = 2.0
    while nav.seq.index == 2:                                     # its chords
        t += 0.1
        complete_leg(nav, t)
    assert nav.seq.index == 3                                     # lat/lon 0: the last leg's end
    assert (nav.target.x1_m, nav.target.y1_m, nav.target.z_m) == (0.0, 40.0, 25.0)
    complete_leg(nav, 4.0)
    assert nav.seq.index == 4                                     # nothing given: there, at 25 m
    assert (nav.target.x1_m, nav.target.y1_m, nav.target.z_m) == (0.0, 40.0, 25.0)


def test_the_first_waypoint_after_a_restart_and_loiters_keep_the_current_altitude():
    nav = flying_nav(z=14.0)
    nav.seq.set_items([MissionItem(NAV_WAYPOINT, 40.0, 0.0)])
    nav.seq.start(nav.ctx, 0)
    assert nav.target.z_m == 14.0                                  # no destination before: here
    for cmd in (NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LOITER_TURNS):
        nav = flying_nav(z=9.0)
        nav.seq.set_items([MissionItem(NAV_WAYPOINT, 40.0, 0.0, 20.0), MissionItem(cmd, 60.0, 0.0, param1=1.0)])
        nav.seq.start(nav.ctx, 0)
        complete_leg(nav, 1.0, z=19.5)           # the waypoint (20 m) passed at 19.5 m
        assert nav.seq.index == 1 and nav.ctx.cruise_alt_m == 19.5, cmd     # a loiter: the current altitude
    nav = flying_nav(z=9.0)
    nav.seq.set_items([MissionItem(NAV_WAYPOINT, 40.0, 0.0, 20.0), MissionItem(NAV_WAYPOINT, 60.0, 0.0)])
    nav.seq.start(nav.ctx, 0)
    complete_leg(nav, 1.0, z=19.5)
    assert nav.seq.index == 1 and nav.target.z_m == 20.0           # a waypoint: the destination's


def test_a_target_below_home_known_only_at_run_time_keeps_the_altitude_with_a_statustext():
    nav = flying_nav(z=11.0)
    nav.seq.set_items([MissionItem(NAV_WAYPOINT, 40.0, 0.0, -190.0)])
    nav.seq.start(nav.ctx, 0)
    assert nav.target.z_m == 11.0
    assert any("below home: altitude kept" in getattr(e, "text", "") for e in nav.events)


# -- the touch-down outside a landing ---------------------------------------------------------------
def test_touchdown_detector_needs_the_setpoint_on_the_ground_and_1_s():
    d = TouchdownDetector()
    on_ground = [Measurement(t * 0.004, 0, 0, 0.02) for t in range(400)]
    assert not any(d.update(m, 3.0) for m in on_ground)          # asked to climb: taking off, not landed
    d.reset()
    hits = [d.update(m, 0.0) for m in on_ground]
    assert hits.index(True) == 250                                # 1.0 s after the first sample
    d.reset()
    hover = [Measurement(t * 0.004, 0, 0, 2.0) for t in range(400)]
    assert not any(d.update(m, 0.0) for m in hover)              # above the ground: not touched down
    d.reset()
    sliding = [Measurement(t * 0.004, 0, 0, 0.02, vx=2.0) for t in range(400)]
    assert not any(d.update(m, 0.0) for m in sliding)


def test_a_waypoint_at_the_ground_touches_down_idles_reports_on_ground_and_disarms_after_disarm_delay():
    v = Vehicle("paper-2", params={"DISARM_DELAY": 3})
    v.step(5)
    # a waypoint 0.1 m up with a hold: the vehicle stops there at the ground (a waypoint
    # flown through at 0.1 m is flown, not landed on: the 3-D leg arrives at its height)
    items = v.mission(v.item(TO, alt=6), v.item(W, 15, 20, 0.1, p1=5.0), v.item(W, 15, 40, 10.0))
    assert v.upload(items) == ACCEPTED
    assert v.set_mode("AUTO") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    nav = v.flight.nav
    v.run_until(lambda: nav.landed, 30, "the touch-down")
    t_down = v.t
    assert nav.armed and isinstance(nav.target, MotorsIdle) and v.pos[2] < 0.2
    assert any(t.startswith("Touched down in AUTO: motors idle, disarming in 3 s") for t in v.texts())
    v.take("EXTENDED_SYS_STATE")
    v.take("HEARTBEAT")
    v.step(300)
    assert v.last("EXTENDED_SYS_STATE").landed_state == mav.MAV_LANDED_STATE_ON_GROUND
    assert v.last("HEARTBEAT").base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    # RTL from the ground stays there (ArduCopter: RTL's run on land_complete is ground handling)
    assert v.set_mode("RTL") == mav.MAV_RESULT_ACCEPTED
    v.run_until(lambda: not nav.armed, 10, "the auto-disarm")
    assert v.t - t_down == pytest.approx(3.0, abs=0.1)
    assert "Auto disarmed" in v.texts() and v.pos[2] < 0.2
    assert nav.seq.index == 1                                     # the mission did not advance


@pytest.mark.flight     # a whole flight
def test_rtl_after_the_old_below_ground_target_climbs_at_once():
    """The issue's case: an absolute waypoint at 0 (now: keep) had the height setpoint run
    200 m into the ground, and RTL then waited ~80 s for it to come back."""
    v = Vehicle("paper-2")
    v.step(5)
    items = v.mission(v.item(TO, alt=8), v.item(W, 5, 45, 0.0, frame=5), v.item(W, 30, 45, 0.0, frame=5))
    assert v.upload(items) == ACCEPTED
    assert v.set_mode("AUTO") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    low = []
    for _ in range(300):                  # 12 s: the take-off and the first leg
        v.step(10)
        low.append(v.pos[2])
    assert min(low[150:]) > 7.0           # the waypoints kept the take-off's 8 m
    z0 = v.pos[2]
    assert v.set_mode("RTL") == mav.MAV_RESULT_ACCEPTED
    v.step(500)
    assert v.pos[2] > z0 + 1.0            # climbing to RTL_ALT within 2 s


# -- a whole mission of the shape of ArduPilot's copter autotest mission -------------------------------
@pytest.mark.flight
def test_a_mission_with_altitude_0_waypoints_flies_the_altitudes_arducopter_would():
    """Take-off to 15 m; a waypoint at 0 (keeps 15); a loiter at lat/lon 0 and 0 (here, the
    current altitude) for 3 s; a waypoint at 0 (15); one at 25 m with a 1 s hold; one at 0
    (25); one at lat/lon 0 and altitude 0 (here, 25); RTL."""
    v = Vehicle("paper-2")
    v.step(5)
    items = v.mission(v.item(TO, alt=15), v.item(W, -20, 20, 0.0), v.item(NAV_LOITER_TIME, None, None, 0.0, p1=3),
                      v.item(W, -20, 60, 0.0), v.item(W, 20, 60, 25.0, p1=1), v.item(W, 20, 0, 0.0),
                      v.item(W, None, None, 0.0), v.item(RTL))
    assert v.upload(items) == ACCEPTED
    want = {2: 15.0, 3: 15.0, 4: 15.0, 5: 25.0, 6: 25.0, 7: 25.0}
    assert v.set_mode("AUTO") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    at, low = {}, math.inf
    nav = v.flight.nav
    for _ in range(int(150 / 0.04)):
        v.step(10)
        if v.t > 8.0 and 7 not in at:
            low = min(low, v.pos[2])
        for m in v.take("MISSION_ITEM_REACHED"):
            at[m.seq] = v.pos
        v.inbox.clear()         # nothing else is read (a growing inbox makes each take() slower)
        if not nav.armed:
            break
    assert sorted(at) == [1, 2, 3, 4, 5, 6, 7, 8]
    for seq, z in want.items():
        assert at[seq][2] == pytest.approx(z, abs=1.0), (seq, at[seq])
    assert low > 13.5                                  # never down towards the ground before RTL
    assert math.hypot(at[7][0] - 20, at[7][1] - 0) < 3.0    # lat/lon 0: where the last leg ended
    assert not nav.armed and v.pos[2] < 0.2 and math.hypot(v.pos[0] - 5, v.pos[1] - 20) < 1.5   # landed at home


@pytest.mark.flight
def test_a_mission_of_the_shape_of_arducopters_navtest_flies_every_item_at_its_altitude_and_lands_in_place():
    """The shape of ArduPilot's CMAC copter navigation test (Tools/autotest/Generic_Missions),
    in uqh's own coordinates: a take-off to 30 m, 17 waypoints in frame 3 (above home) with
    legs of 7-100 m, right angles and reversals, one spline waypoint, then NAV_LAND at
    lat/lon 0 (where it is). ArduCopter flies each item in order at 30 m and lands where
    the last waypoint left it."""
    from autopilot.common.mission import NAV_LAND
    v = Vehicle("paper-2", start=(0.0, 0.0))
    v.step(5)
    pts = [(0, 120), (-75, 120), (-40, 95), (-75, 80), (-40, 65), (-75, -5), (-35, -65), (-35, 35),
           (-35, 50), (-35, 65), (-26, 65), (-26, 72), (-35, 72), (-35, 130), (-15, 130), (-15, 72),
           (-15, 0), (-2, 0)]
    wps = [v.item(NAV_SPLINE_WAYPOINT if i == 14 else W, x, y, 30.0, frame=3) for i, (x, y) in enumerate(pts)]
    assert v.upload(v.mission(v.item(TO, alt=30.0, frame=3), *wps, v.item(NAV_LAND, None, None, 0.0, frame=3))) \
        == ACCEPTED
    assert v.set_mode("AUTO") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    at, order, low, fast = {}, [], math.inf, 0.0
    nav = v.flight.nav
    for _ in range(int(400 / 0.04)):
        v.step(10)
        for m in v.take("MISSION_ITEM_REACHED"):
            at[m.seq] = v.pos
            order.append(m.seq)
        v.inbox.clear()         # nothing else is read (a growing inbox makes each take() slower)
        if 1 in at and 19 not in at:
            low = min(low, v.pos[2])
            fast = max(fast, math.hypot(float(v.plant.s[3]), float(v.plant.s[4])))
        if not nav.armed:
            break
    assert order == list(range(1, 21)), order
    for seq in range(2, 20):
        x, y = pts[seq - 2]
        assert math.hypot(at[seq][0] - x, at[seq][1] - y) < 2.0, (seq, at[seq])
        assert at[seq][2] == pytest.approx(30.0, abs=1.0), (seq, at[seq])
    assert low > 28.5                                   # no dip at the corners
    assert fast <= 10.0 + 1.0                           # WPNAV_SPEED
    assert not nav.armed and v.pos[2] < 0.2 and math.hypot(v.pos[0] + 2, v.pos[1]) < 1.5   # landed in place


def test_the_auto_disarm_delay_starts_again_at_every_arming():
    """Armed idle on the ground for 6 s of DISARM_DELAY 10, disarmed by hand, armed
    again: the delay counts from the new arming (ArduCopter's auto_disarm_check resets
    its timer when armed), not from the first."""
    v = Vehicle("paper-2", params={"DISARM_DELAY": 10})
    v.step(5)
    assert v.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
    arm = mav.MAV_CMD_COMPONENT_ARM_DISARM
    assert v.command(arm, 1) == mav.MAV_RESULT_ACCEPTED
    v.step(int(6.0 / 0.004))
    assert v.flight.nav.armed
    assert v.command(arm, 0) == mav.MAV_RESULT_ACCEPTED and not v.flight.nav.armed
    assert v.command(arm, 1) == mav.MAV_RESULT_ACCEPTED
    v.step(int(8.0 / 0.004))
    assert v.flight.nav.armed, "auto-disarmed 8 s after arming with DISARM_DELAY 10"
    v.step(int(3.0 / 0.004))
    assert not v.flight.nav.armed and "Auto disarmed" in v.texts()
