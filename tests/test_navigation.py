"""Navigation flown in memory (tests/vehicle.py: the vehicle server, the simulator port
and the plant joined by encoded MAVLink, explicit clocks): mission semantics as
AP_Mission (every item reached in order, re-upload, set-current both ways, DO_JUMP,
resume after leaving AUTO), the mission commands of issue 10, GUIDED targets in every
frame and type_mask, RTL with rally points, pre-arm checks and auto-disarm."""
import math

import pytest

from autopilot.common.geometry import Circle, Polygon
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.items import FENCE, RALLY, inclusion_fence_items, obstacles_fence_items, rally_items
from vehicle import Vehicle

pytestmark = pytest.mark.flight

W, TAKEOFF, LAND = mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_LAND
SQUARE = [(0, 0), (60, 0), (60, 60), (0, 60)]
POS_ONLY = 0b110111111000        # POSITION_TARGET_TYPEMASK: x, y, z used
VEL_ONLY = 0b110111000111
YAW_ONLY = 0b100111111111


def square_mission(v, land=True, alt=10.0):
    items = [v.item(TAKEOFF, alt=alt)] + [v.item(W, x, y, alt) for x, y in SQUARE]
    if land:
        items.append(v.item(LAND, *SQUARE[-1], 0.0))
    return v.mission(*items)


def start_auto(v, items):
    v.step(5)
    assert v.upload(items) == mav.MAV_MISSION_ACCEPTED
    assert v.set_mode("AUTO") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED


def reached(v):
    return [m.seq for m in v.take("MISSION_ITEM_REACHED")]


def fly_until_reached(v, seq, max_s, track=None):
    """Step until MISSION_ITEM_REACHED seq arrives; -> the seqs reached on the way."""
    got = []
    for _ in range(int(max_s / 0.04)):
        v.step(10)
        if track is not None:
            track.append(v.pos)
        got += reached(v)
        if seq in got:
            return got
    raise AssertionError(f"item {seq} not reached in {max_s} s (reached {got})")


def local_target(v, frame, mask, x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0, vz=0.0, yaw=0.0, yaw_rate=0.0):
    v.send(mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, x, y, z, vx, vy, vz,
                                                             0, 0, 0, yaw, yaw_rate))


def heading_deg(v):
    """The nose, degrees clockwise from North (MAVLink's yaw)."""
    return math.degrees(math.pi / 2 - float(v.plant.s[8])) % 360.0


def passed_within(track, pt, r):
    return min(math.hypot(x - pt[0], y - pt[1]) for x, y, _ in track) <= r


# -- missions -----------------------------------------------------------------------------------
def test_square_reports_every_item_in_order_and_mission_current_for_each():
    v = Vehicle("paper-2", start=(-20, -20))
    start_auto(v, square_mission(v))
    track = []
    got = fly_until_reached(v, 6, 150, track)
    assert got == [1, 2, 3, 4, 5, 6]
    for pt in SQUARE:                                   # every corner really visited
        assert passed_within(track, pt, 2.5), pt
    currents = [m.seq for m in v.take("MISSION_CURRENT")]
    for seq in range(1, 7):
        assert seq in currents
    v.run_until(lambda: not v.flight.nav.armed, 30, "the landing")
    assert math.hypot(v.pos[0] - 0, v.pos[1] - 60) < 1.5


def test_mission_current_state_total_and_mode_as_arducopter():
    """GCS_MAVLINK::send_mission_current: total without home, mission_state from
    AP_Mission's state (NO_MISSION, NOT_STARTED, ACTIVE, COMPLETE), mission_mode 1 in AUTO."""
    v = Vehicle("paper-2", start=(-20, -20))
    v.step(5)

    def current():
        assert v.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_MISSION_CURRENT) == mav.MAV_RESULT_ACCEPTED
        m = v.take("MISSION_CURRENT")[-1]
        return m.seq, m.total, m.mission_state, m.mission_mode

    assert current() == (0, 0, mav.MISSION_STATE_NO_MISSION, 0)
    items = v.mission(v.item(TAKEOFF, alt=10.0), v.item(W, 0, 0, 10.0), v.item(W, 30, 0, 10.0))
    assert v.upload(items) == mav.MAV_MISSION_ACCEPTED
    # seq 0 while no NAV command is loaded (AP_Mission::get_current_nav_index); an item
    # made current is reported before the start (dronekit's commands.next)
    assert current() == (0, 3, mav.MISSION_STATE_NOT_STARTED, 0)
    assert v.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 2) == mav.MAV_RESULT_ACCEPTED
    assert current() == (2, 3, mav.MISSION_STATE_NOT_STARTED, 0)
    assert v.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 1) == mav.MAV_RESULT_ACCEPTED
    assert v.set_mode("AUTO") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    fly_until_reached(v, 1, 30)
    assert current()[1:] == (3, mav.MISSION_STATE_ACTIVE, 1)
    assert v.set_mode("LOITER") == mav.MAV_RESULT_ACCEPTED          # ModeAuto::exit stops the mission
    assert current()[1:] == (3, mav.MISSION_STATE_NOT_STARTED, 0)
    assert v.set_mode("AUTO") == mav.MAV_RESULT_ACCEPTED
    assert current()[1:] == (3, mav.MISSION_STATE_ACTIVE, 1)
    fly_until_reached(v, 3, 60)
    v.step(250)                                                     # past the end: holds in AUTO
    assert current() == (3, 3, mav.MISSION_STATE_COMPLETE, 1)
    assert v.set_mode("LOITER") == mav.MAV_RESULT_ACCEPTED          # complete stays complete
    assert current() == (3, 3, mav.MISSION_STATE_COMPLETE, 0)


def test_a_new_mission_uploaded_in_flight_and_after_the_end_starts_from_item_1():
    v = Vehicle("paper-2", start=(-20, -20))
    start_auto(v, square_mission(v, land=False))
    fly_until_reached(v, 3, 60)                          # on the way to (60, 60)
    new = v.mission(*[v.item(W, x, y, 12.0) for x, y in [(-10, 30), (-30, 30)]])
    assert v.upload(new) == mav.MAV_MISSION_ACCEPTED
    got = fly_until_reached(v, 2, 60)
    assert got[:2] == [1, 2]
    assert abs(v.pos[2] - 12.0) < 0.5
    v.step(250 * 3)                                     # past the end: holds in AUTO
    assert v.flight.nav.mode.value == "AUTO" and v.flight.nav.armed
    again = v.mission(*[v.item(W, x, y, 12.0) for x, y in [(20, 30), (30, 10)]])
    assert v.upload(again) == mav.MAV_MISSION_ACCEPTED
    assert fly_until_reached(v, 2, 60)[:2] == [1, 2]
    assert math.hypot(v.pos[0] - 30, v.pos[1] - 10) < 3.0


@pytest.mark.parametrize("how", ["MISSION_SET_CURRENT", "DO_SET_MISSION_CURRENT"])
def test_set_current_jumps_to_the_item(how):
    v = Vehicle("paper-2", start=(-20, -20))
    start_auto(v, square_mission(v, land=False))
    fly_until_reached(v, 2, 60)                          # (0, 0) done, flying to (60, 0)
    if how == "MISSION_SET_CURRENT":
        v.send(mav.MAVLink_mission_set_current_message(1, 1, 5))
        assert v.take("MISSION_CURRENT")[-1].seq == 5
    else:
        assert v.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 5) == mav.MAV_RESULT_ACCEPTED
        assert v.take("MISSION_CURRENT")[-1].seq == 5
    track = []
    got = fly_until_reached(v, 5, 60, track)
    assert got == [5] and passed_within(track, (0, 60), 2.5)
    assert not passed_within(track, (60, 60), 20.0)      # items 3, 4 skipped
    assert v.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 9) == mav.MAV_RESULT_DENIED
    assert any("no item" in t for t in v.texts())


def test_do_jump_repeats_as_ardupilot_and_forever():
    v = Vehicle("paper-2", start=(0, 0))
    tri = [(30, 0), (30, 30)]
    items = v.mission(v.item(TAKEOFF, alt=10), *[v.item(W, x, y, 10) for x, y in tri],
                      v.item(mav.MAV_CMD_DO_JUMP, p1=2, p2=2, frame=2), v.item(W, 0, 0, 10))
    start_auto(v, items)
    got = fly_until_reached(v, 5, 200)
    # item 2, 3 flown once and then twice more (repeat 2), the jump reached never, then 5
    assert got == [1, 2, 3, 2, 3, 2, 3, 5]
    assert sum("Jump" in t for t in v.texts()) == 2
    # -1: for ever (three rounds seen), until the mission is moved on
    v2 = Vehicle("paper-2", start=(0, 0))
    items = v2.mission(v2.item(TAKEOFF, alt=10), *[v2.item(W, x, y, 10) for x, y in tri],
                       v2.item(mav.MAV_CMD_DO_JUMP, p1=2, p2=-1, frame=2), v2.item(W, 0, 0, 10))
    start_auto(v2, items)
    got = []
    while got.count(3) < 3:
        got += fly_until_reached(v2, 3, 60)
    assert 5 not in got
    v2.send(mav.MAVLink_mission_set_current_message(1, 1, 5))
    assert 5 in fly_until_reached(v2, 5, 60)


def test_leaving_auto_and_coming_back_resumes_the_same_item():
    v = Vehicle("paper-2", start=(-20, -20))
    start_auto(v, square_mission(v, land=False))
    fly_until_reached(v, 2, 60)                          # flying item 3: (60, 0)
    assert v.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
    local_target(v, 1, POS_ONLY, x=-30, y=-10, z=-10)     # away: north -30, east -10
    v.step(250 * 6)
    assert v.set_mode("AUTO") == mav.MAV_RESULT_ACCEPTED
    track = []
    got = fly_until_reached(v, 3, 60, track)
    assert got == [3] and passed_within(track, (60, 0), 2.5)


def test_auto_from_the_ground_takes_off_first_when_the_mission_starts_with_a_waypoint():
    v = Vehicle("paper-2", start=(0, 0))
    start_auto(v, v.mission(v.item(W, 40, 0, 15.0), v.item(W, 40, 40, 15.0)))
    v.run_until(lambda: v.pos[2] > 5, 10, "a take-off")
    assert math.hypot(v.pos[0], v.pos[1]) < 1.0          # straight up first
    track = []
    fly_until_reached(v, 2, 60, track)
    assert passed_within(track, (40, 0), 2.5) and abs(v.pos[2] - 15) < 0.5


def test_an_empty_mission_uploaded_in_auto_lets_the_item_finish_then_holds():
    v = Vehicle("paper-2", start=(-20, -20))
    start_auto(v, square_mission(v))
    fly_until_reached(v, 2, 60)                          # flying to (60, 0)
    v.send(mav.MAVLink_mission_count_message(1, 1, 0, 0))
    assert v.take("MISSION_ACK")[-1].type == mav.MAV_MISSION_ACCEPTED
    # ArduCopter: the command in flight is flown to its end (no longer reached: it is no
    # item of the mission now), then the vehicle holds there in AUTO
    v.step(250 * 12)
    x, y, z = v.pos
    assert math.hypot(x - 60, y) < 2.5 and abs(z - 10) < 0.3
    assert v.flight.nav.mode.value == "AUTO" and v.flight.nav.armed
    assert not v.take("MISSION_ITEM_REACHED")
    assert "Auto mission changed but failed to restart command" in v.texts()
    assert v.take("MISSION_CURRENT")[-1].total == 0


# -- mission commands (issue 10) ---------------------------------------------------------------
def test_waypoint_hold_time_and_acceptance_radius():
    v = Vehicle("paper-2", start=(0, 0))
    items = v.mission(v.item(TAKEOFF, alt=10), v.item(W, 40, 0, 10, p1=4.0),
                      v.item(W, 40, 40, 10, p2=8.0), v.item(W, 80, 40, 10))
    start_auto(v, items)
    fly_until_reached(v, 1, 20)
    t_arrive = None
    for _ in range(1500):
        v.step(5)
        if t_arrive is None and math.hypot(v.pos[0] - 40, v.pos[1]) < 2.0:
            t_arrive = v.t
        if 2 in reached(v):
            break
    assert v.t - t_arrive == pytest.approx(4.0, abs=1.0)
    assert math.hypot(*v.plant.s[3:5]) < 0.5             # it stopped there
    track = []
    fly_until_reached(v, 3, 40, track)
    d = min(math.hypot(x - 40, y - 40) for x, y, _ in track)
    assert 2.0 < d <= 8.5                                 # passed by within its own 8 m radius


def test_loiter_time_unlim_turns_and_nav_delay():
    v = Vehicle("paper-2", start=(0, 0))
    items = v.mission(v.item(TAKEOFF, alt=10),
                      v.item(mav.MAV_CMD_NAV_LOITER_TIME, 20, 0, 10, p1=3.0),
                      v.item(mav.MAV_CMD_NAV_LOITER_TURNS, 40, 0, 10, p1=1.0, p3=-8.0),
                      v.item(mav.MAV_CMD_NAV_DELAY, p1=2.0, frame=2),
                      v.item(mav.MAV_CMD_NAV_LOITER_UNLIM, 0, 30, 10))
    start_auto(v, items)
    fly_until_reached(v, 2, 40)
    track = []
    fly_until_reached(v, 3, 90, track)
    # one counter-clockwise turn on the 8 m circle around (40, 0)
    ang = [math.atan2(y, x - 40) for x, y, _ in track if abs(math.hypot(x - 40, y) - 8) < 2.5]
    swept = sum(math.remainder(b - a, 2 * math.pi) for a, b in zip(ang, ang[1:]))
    assert swept > 1.7 * math.pi and len(ang) > 50
    t0 = v.t
    fly_until_reached(v, 4, 10)
    assert v.t - t0 == pytest.approx(2.0, abs=0.3)
    v.step(250 * 20)                                     # LOITER_UNLIM: there, for ever
    assert math.hypot(v.pos[0], v.pos[1] - 30) < 1.0 and not reached(v)


def test_condition_delay_distance_and_yaw_gate_the_do_commands():
    v = Vehicle("paper-2", start=(0, 0))
    items = v.mission(v.item(TAKEOFF, alt=10), v.item(W, 10, 0, 10),
                      v.item(mav.MAV_CMD_CONDITION_DISTANCE, p1=15.0, frame=2),
                      v.item(mav.MAV_CMD_DO_CHANGE_SPEED, p1=1, p2=4.0, frame=2),
                      v.item(W, 90, 0, 10),
                      v.item(mav.MAV_CMD_CONDITION_YAW, p1=180.0, p2=45.0, frame=2),
                      v.item(W, 90, 0, 10, p1=8.0))
    start_auto(v, items)
    fly_until_reached(v, 2, 30)
    speeds = []
    while v.flight.nav.speed_mps > 5.0:
        v.step(5)
        speeds.append((v.pos[0], math.hypot(*v.plant.s[3:5])))
    # the speed changed only within 15 m of (90, 0), after flying there at 10 m/s
    assert 72 <= v.pos[0] <= 78.5 and max(s for _, s in speeds) > 9.0
    r = reached(v)
    assert 3 in r and 4 in r
    fly_until_reached(v, 5, 20)
    # CONDITION_YAW: the nose turns to South during the hold of item 7
    for _ in range(250 * 6):
        v.step()
        if 6 in reached(v):
            break
    assert abs(math.remainder(heading_deg(v) - 180.0, 360)) < 3.0


def test_condition_yaw_of_640_deg_is_accepted_and_flown_as_heading_280():
    """ArduPilot accepts a CONDITION_YAW beyond 360 deg and wraps it (set_fixed_yaw):
    640 deg absolute is heading 280 (West-North-West)."""
    v = Vehicle("paper-2", start=(0, 0))
    items = v.mission(v.item(TAKEOFF, alt=10), v.item(W, 10, 0, 10),
                      v.item(mav.MAV_CMD_CONDITION_YAW, p1=640.0, p2=60.0, frame=2),
                      v.item(W, 10, 0, 10, p1=8.0))
    start_auto(v, items)                               # the upload is accepted (start_auto asserts it)
    fly_until_reached(v, 2, 30)
    for _ in range(250 * 8):
        v.step()
        if 4 in reached(v):
            break
    assert abs(math.remainder(heading_deg(v) - 280.0, 360)) < 3.0


def test_roi_points_the_nose_at_the_location_while_the_course_follows_the_leg():
    v = Vehicle("paper-2", start=(0, 0))
    roi = (50, -60)
    items = v.mission(v.item(TAKEOFF, alt=10), v.item(mav.MAV_CMD_DO_SET_ROI_LOCATION, *roi, 0.0, frame=6),
                      v.item(W, 0, 0, 10), v.item(W, 100, 0, 10),
                      v.item(mav.MAV_CMD_DO_SET_ROI_NONE, frame=2), v.item(W, 100, 40, 10))
    start_auto(v, items)
    fly_until_reached(v, 3, 30)
    errs, xt = [], []
    for _ in range(int(12 / 0.04)):
        v.step(10)
        x, y, _ = v.pos
        if 20 < x < 90:
            want = math.degrees(math.atan2(roi[0] - x, roi[1] - y)) % 360
            errs.append(abs(math.remainder(heading_deg(v) - want, 360)))
            xt.append(abs(y))
    assert errs and max(errs[len(errs) // 4:]) < 8.0      # the nose on the ROI
    assert max(xt) < 2.0                                   # the course still on the leg
    fly_until_reached(v, 4, 20)
    v.step(250 * 2)                                       # ROI_NONE: the nose back on the course
    course_cmd = math.degrees(math.pi / 2 - v.flight.guidance.psi_d) % 360
    x, y, _ = v.pos
    to_roi = math.degrees(math.atan2(roi[0] - x, roi[1] - y)) % 360
    assert abs(math.remainder(heading_deg(v) - course_cmd, 360)) < 10.0
    assert abs(math.remainder(heading_deg(v) - to_roi, 360)) > 30.0


def test_unsupported_commands_are_stored_served_and_skipped_with_a_statustext():
    v = Vehicle("paper-2", start=(0, 0))
    items = v.mission(v.item(TAKEOFF, alt=8), v.item(mav.MAV_CMD_DO_DIGICAM_CONTROL, p1=1, frame=2),
                      v.item(mav.MAV_CMD_NAV_VTOL_TAKEOFF, 5, 5, 8.0), v.item(W, 20, 0, 8))
    start_auto(v, items)
    down = v.download()
    assert [it.command for it in down[1:]] == [it.command for it in items[1:]]
    got = fly_until_reached(v, 4, 30)
    assert got == [1, 2, 3, 4]
    t = v.texts()
    assert "Skipping invalid cmd #203" in t and "Skipping invalid cmd #84" in t


def test_do_set_home_moves_where_rtl_lands():
    v = Vehicle("paper-2", start=(0, 0))
    items = v.mission(v.item(TAKEOFF, alt=10), v.item(W, 30, 0, 10),
                      v.item(mav.MAV_CMD_DO_SET_HOME, 30, 20, 0.0, p1=0),
                      v.item(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=2))
    start_auto(v, items)
    v.run_until(lambda: not v.flight.nav.armed and v.t > 5, 90, "the return and landing")
    assert math.hypot(v.pos[0] - 30, v.pos[1] - 20) < 1.5
    assert 4 in reached(v)
    home = v.flight.nav.home
    assert math.hypot(home[0] - 30, home[1] - 20) < 0.1
    assert v.command(mav.MAV_CMD_GET_HOME_POSITION) == mav.MAV_RESULT_ACCEPTED
    hp = v.take("HOME_POSITION")[-1]
    lat, lon = v.origin.to_latlon(30, 20)
    assert abs(hp.latitude - lat * 1e7) < 20 and abs(hp.longitude - lon * 1e7) < 20


# -- GUIDED ------------------------------------------------------------------------------------
def test_guided_takeoff_to_10_m_holds_10_00_and_loiter_holds_too():
    v = Vehicle("paper-2")
    v.guided_takeoff(10.0)
    zs = []
    for _ in range(250 * 10):
        v.step(poll=False)
        zs.append(v.pos[2])
    late = zs[-250 * 5:]
    assert max(abs(z - 10.0) for z in late) < 0.1
    assert v.set_mode("LOITER") == mav.MAV_RESULT_ACCEPTED
    z0 = v.pos[2]
    v.step(250 * 8, poll=False)
    assert abs(v.pos[2] - z0) < 0.1


def test_a_speed_change_mid_leg_is_the_same_leg_flown_slower():
    """Guidance takes one typed target (GuidanceTarget: what, speed, nose). DO_CHANGE_SPEED
    in the middle of a GUIDED leg publishes a new target with the same `what`: guidance
    does not start the leg again (its leg count stays) and flies it at the new speed."""
    v = Vehicle("paper-2")
    v.guided_takeoff(10.0, settle_s=1)
    local_target(v, 9, 3576, x=120.0)                   # 120 m ahead, BODY_OFFSET_NED
    v.step(250 * 6, poll=False)
    nav, guidance = v.flight.nav, v.flight.guidance
    leg, seq = nav.target, guidance.leg_seq
    gt = nav.ctx.guidance_target()
    assert gt.what is leg and gt.speed_mps == 10.0 and gt.yaw is None
    assert nav.ctx.guidance_target() is gt              # nothing changed: the same object
    assert math.hypot(*v.plant.s[3:5]) == pytest.approx(10.0, abs=0.6)
    assert v.command(mav.MAV_CMD_DO_CHANGE_SPEED, 1, 4.0) == mav.MAV_RESULT_ACCEPTED
    v.step(250 * 5, poll=False)
    gt2 = nav.ctx.guidance_target()
    assert gt2 is not gt and gt2.what is leg and gt2.speed_mps == 4.0
    assert guidance.target is leg and guidance.leg_seq == seq
    assert math.hypot(*v.plant.s[3:5]) == pytest.approx(4.0, abs=0.3)


def test_mavproxy_position_20_0_0_body_offset_flies_20_m_ahead_at_constant_altitude():
    v = Vehicle("paper-2")
    v.guided_takeoff(10.0, settle_s=3)
    # face 40 deg (NED yaw) first, so that "ahead" is not along an axis
    local_target(v, 1, YAW_ONLY, yaw=math.radians(40))
    v.step(250 * 4)
    assert abs(math.remainder(heading_deg(v) - 40, 360)) < 2.0
    x0, y0, z0 = v.pos
    for frame in (9, 8):                                 # BODY_OFFSET_NED (MAVProxy sends 8 today)
        local_target(v, frame, 3576, x=20.0)
        zs = []
        for _ in range(250 * 10):
            v.step(poll=False)
            zs.append(v.pos[2])
        x1, y1, z1 = v.pos
        ahead = math.radians(90 - 40)                    # ENU angle of NED heading 40 deg
        assert (x1 - x0) * math.cos(ahead) + (y1 - y0) * math.sin(ahead) == pytest.approx(20.0, abs=0.6)
        assert abs(-(x1 - x0) * math.sin(ahead) + (y1 - y0) * math.cos(ahead)) < 0.6
        assert max(abs(z - z0) for z in zs) < 0.3
        x0, y0, z0 = x1, y1, z1


def test_guided_frames_and_type_masks():
    v = Vehicle("paper-2", start=(0, 0))
    v.guided_takeoff(10.0, settle_s=2)

    def settle(s=10):     # 31.6 m moves: accelerating and braking at WPNAV_ACCEL, the nose turned first
        v.step(int(s / 0.004))
        return v.pos
    # LOCAL_NED: north 30, east 10, 12 m up
    x, y, z = (local_target(v, 1, POS_ONLY, x=30, y=10, z=-12), settle())[1]
    assert (round(x), round(y), round(z, 1)) == (10, 30, 12.0)
    # LOCAL_NED with z ignored: the altitude is kept, not "go to 0"
    x, y, z = (local_target(v, 1, POS_ONLY | 4, x=0, y=20, z=0), settle())[1]
    assert (round(x), round(y), abs(z - 12) < 0.15) == (20, 0, True)
    # LOCAL_OFFSET_NED: 10 m north, 3 m up, not rotated
    x, y, z = (local_target(v, 7, POS_ONLY, x=10, y=0, z=-3), settle())[1]
    assert (round(x), round(y), round(z, 1)) == (20, 10, 15.0)
    # GLOBAL_INT, relative altitude, and AMSL altitude
    lat, lon = v.origin.to_latlon(-10, 40)
    v.send(mav.MAVLink_set_position_target_global_int_message(0, 1, 1, 6, POS_ONLY, int(lat * 1e7), int(lon * 1e7),
                                                              9.0, 0, 0, 0, 0, 0, 0, 0, 0))
    x, y, z = settle(10)
    assert (round(x), round(y), round(z, 1)) == (-10, 40, 9.0)
    v.send(mav.MAVLink_set_position_target_global_int_message(0, 1, 1, 5, POS_ONLY, int(lat * 1e7), int(lon * 1e7),
                                                              v.home[2] + 14.0, 0, 0, 0, 0, 0, 0, 0, 0))
    assert round(settle()[2], 1) == 14.0
    # velocity only (LOCAL_NED): 3 m/s east, the altitude kept
    local_target(v, 1, VEL_ONLY, vy=3.0)
    v.step(250 * 2)
    assert v.plant.s[3] == pytest.approx(3.0, abs=0.3) and abs(v.plant.s[4]) < 0.3 and abs(v.pos[2] - 14) < 0.2
    # velocity in BODY_NED: forward 2 m/s, rotated by the heading (East after the last leg)
    local_target(v, 8, VEL_ONLY, vx=2.0)
    v.step(250 * 2)
    psi = float(v.plant.s[8])
    vx, vy = v.plant.s[3], v.plant.s[4]
    assert vx * math.cos(psi) + vy * math.sin(psi) == pytest.approx(2.0, abs=0.3)
    v.step(250 * 4)                                     # GUID_TIMEOUT: stops after 3 s
    assert math.hypot(*v.plant.s[3:5]) < 0.3 and abs(v.pos[2] - 14) < 0.3
    # yaw rate alone: turns clockwise at 20 deg/s
    h0 = heading_deg(v)
    local_target(v, 1, 0b010111111111, yaw_rate=math.radians(20))
    v.step(250 * 2)
    assert math.remainder(heading_deg(v) - h0, 360) == pytest.approx(40, abs=8)
    # BODY_OFFSET_NED yaw is relative: +30 deg
    h0 = heading_deg(v)
    local_target(v, 9, YAW_ONLY, yaw=math.radians(30))
    v.step(250 * 3)
    assert math.remainder(heading_deg(v) - h0, 360) == pytest.approx(30, abs=3)


# the endpoint's input check (endpoint/validate.py) refuses non-finite and out-of-range
# fields first ("... ignored: x = nan m invalid"); navigation's own words otherwise
NAN = ("not a number", "invalid")


@pytest.mark.parametrize("send, why", [
    (lambda v: local_target(v, 1, POS_ONLY, x=math.nan, y=0, z=-10), NAN),
    (lambda v: local_target(v, 1, POS_ONLY, x=10, y=10, z=3.0), ("below the ground",)),
    (lambda v: local_target(v, 9, POS_ONLY, x=0, y=0, z=20.0), ("below the ground",)),
    (lambda v: local_target(v, 1, VEL_ONLY, vx=math.inf), NAN),
    (lambda v: local_target(v, 12, POS_ONLY, x=5), ("frame 12",)),
    (lambda v: local_target(v, 1, 0b110000111111, x=1), ("acceleration",)),
    (lambda v: v.send(mav.MAVLink_set_position_target_global_int_message(
        0, 1, 1, 6, POS_ONLY, int(95e7), 0, 10, 0, 0, 0, 0, 0, 0, 0, 0)), ("latitude", "out of range")),
    (lambda v: v.send(mav.MAVLink_set_position_target_global_int_message(
        0, 1, 1, 6, POS_ONLY, 0, 0, math.nan, 0, 0, 0, 0, 0, 0, 0, 0)), NAN),
])
def test_guided_targets_that_cannot_be_flown_are_refused_with_a_reason(send, why):
    v = Vehicle("paper-2")
    v.guided_takeoff(10.0, settle_s=1)
    local_target(v, 1, POS_ONLY, x=40, y=20, z=-10)       # flying somewhere
    v.step(250)
    before = v.flight.nav.target
    v.texts()
    send(v)
    assert any(w in t for t in v.texts() for w in why)
    assert v.flight.nav.target is before                  # keeps flying what it had
    v.step(250 * 8)
    assert math.hypot(v.pos[0] - 20, v.pos[1] - 40) < 2.5 and abs(v.pos[2] - 10) < 0.3


def test_guided_goes_around_obstacles_and_to_the_safe_point_of_a_target_inside_one():
    # paper-1's square obstacle (145..175, 65..95), its zone 5 m wider
    v = Vehicle("paper-1", start=(120, 50))
    v.step(5)
    scn = v.scenario
    assert v.upload(obstacles_fence_items(scn.obstacles, v.origin), FENCE) == mav.MAV_MISSION_ACCEPTED
    v.guided_takeoff(10.0)
    from uqh_sitl.world.obstacles import World
    world = World(scn.obstacles)
    track = []
    local_target(v, 1, POS_ONLY, x=110, y=200, z=-10)    # behind the square, seen from (120, 50)
    for _ in range(int(30 / 0.04)):
        v.step(10)
        track.append(v.pos)
    xs, ys, _ = zip(*track)
    assert world.clearance(list(xs), list(ys)).min() >= 4.0
    assert math.hypot(v.pos[0] - 200, v.pos[1] - 110) < 2.5
    # the square's centre itself: flown to its nearest safe point, outside the zone
    v.texts()
    local_target(v, 1, POS_ONLY, x=80, y=160, z=-10)
    assert any("nearest safe point" in t for t in v.texts())
    v.step(250 * 25)
    x, y, _ = v.pos
    assert world.clearance([x], [y]).min() >= 4.5
    assert max(abs(x - 160), abs(y - 80)) < 21.5


# -- RTL, rally -----------------------------------------------------------------------------------
def test_rtl_climbs_to_rtl_alt_returns_around_obstacles_and_lands_at_home():
    v = Vehicle("paper-1", start=(120, 50), params={"RTL_ALT": 1500})
    v.step(5)
    scn = v.scenario
    assert v.upload(obstacles_fence_items(scn.obstacles, v.origin), FENCE) == mav.MAV_MISSION_ACCEPTED
    v.guided_takeoff(10.0)
    local_target(v, 1, POS_ONLY, x=110, y=200, z=-10)    # behind the square from home
    v.step(250 * 30)
    assert math.hypot(v.pos[0] - 200, v.pos[1] - 110) < 2.5
    assert v.command(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH) == mav.MAV_RESULT_ACCEPTED
    from uqh_sitl.world.obstacles import World
    track = []
    for _ in range(int(90 / 0.04)):
        v.step(10)
        track.append(v.pos)
        if not v.flight.nav.armed:
            break
    xs, ys, zs = zip(*track)
    assert max(zs) == pytest.approx(15.0, abs=0.3)       # RTL_ALT 1500 cm
    assert World(scn.obstacles).clearance(list(xs), list(ys)).min() >= 4.0
    assert math.hypot(v.pos[0] - 120, v.pos[1] - 50) < 1.5 and v.pos[2] < 0.1


def test_rtl_goes_to_the_nearest_rally_point(tmp_path):
    v = Vehicle("paper-2", start=(0, 0), storage=tmp_path)
    v.step(5)
    assert v.upload(rally_items([(120, 0, 15.0), (60, 80, 15.0)], v.origin), RALLY) == mav.MAV_MISSION_ACCEPTED
    got = v.download(RALLY)
    assert len(got) == 2 and got[0].command == 5100
    again = Vehicle("paper-2", storage=tmp_path)           # persisted
    again.step(5)
    assert [(i.x, i.y, i.z) for i in again.download(RALLY)] == [(i.x, i.y, i.z) for i in got]
    assert len(again.flight.nav.rally) == 2
    v.guided_takeoff(10.0)
    local_target(v, 1, POS_ONLY, x=70, y=70, z=-10)       # north 70, east 70: nearest (60, 80)
    v.step(250 * 15)
    assert v.command(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH) == mav.MAV_RESULT_ACCEPTED
    v.run_until(lambda: not v.flight.nav.armed, 90, "the landing")
    assert math.hypot(v.pos[0] - 60, v.pos[1] - 80) < 1.5


# -- arming, pre-arm, disarm ----------------------------------------------------------------------
def test_prearm_checks_report_and_refuse_with_prearm_reasons():
    v = Vehicle("paper-2", params={"FENCE_ENABLE": 1})
    v.step(5)
    # an inclusion fence that leaves the vehicle (at (5, 20)) outside
    ring = [Polygon(((50, 50), (100, 50), (100, 100), (50, 100)))]
    assert v.upload(inclusion_fence_items(ring, v.origin), FENCE) == mav.MAV_MISSION_ACCEPTED
    assert v.command(mav.MAV_CMD_RUN_PREARM_CHECKS) == mav.MAV_RESULT_ACCEPTED
    assert "PreArm: Vehicle breaching Polygon fence" in v.texts()
    assert v.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_FAILED
    assert "PreArm: Vehicle breaching Polygon fence" in v.texts()
    # inside: armable, and then RUN_PREARM_CHECKS is rejected while armed
    assert v.upload(inclusion_fence_items([Circle((0, 0), 80.0)], v.origin), FENCE) == mav.MAV_MISSION_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_RUN_PREARM_CHECKS) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert any(t.startswith("PreArm:") for t in v.texts())


def test_battery_below_low_voltage_refuses_arming():
    from autopilot.common.messages import BatteryState
    v = Vehicle("paper-2")
    v.step(5)
    v.flight.set_battery(BatteryState(v.t, 10.2, 1.0, 100.0, 60))
    assert v.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_FAILED
    assert "PreArm: Battery 1 below low voltage failsafe" in v.texts()
    v.flight.set_battery(BatteryState(v.t, 12.4, 1.0, 100.0, 95))
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize("checks,battery_checked", [(1, True), (256, True), (256 + 64, True), (0, False),
                                                    (64, False), (2, False)])
def test_arming_check_gates_the_battery_check_and_never_the_fence(checks, battery_checked):
    """ARMING_CHECK as AP_Arming reads it: 1 all, else each check's bit (battery 256);
    the fence (and position) checks are mandatory whatever it says."""
    from autopilot.common.messages import BatteryState
    v = Vehicle("paper-2", params={"ARMING_CHECK": checks, "FENCE_ENABLE": 1})
    v.step(5)
    v.flight.set_battery(BatteryState(v.t, 10.2, 1.0, 100.0, 60))
    assert v.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
    ring = [Polygon(((50, 50), (100, 50), (100, 100), (50, 100)))]     # the vehicle (5, 20) outside it
    assert v.upload(inclusion_fence_items(ring, v.origin), FENCE) == mav.MAV_MISSION_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_FAILED
    assert "PreArm: Vehicle breaching Polygon fence" in v.texts()
    assert v.upload(inclusion_fence_items([Circle((0, 0), 80.0)], v.origin), FENCE) == mav.MAV_MISSION_ACCEPTED
    got = v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert got == (mav.MAV_RESULT_FAILED if battery_checked else mav.MAV_RESULT_ACCEPTED)
    assert ("PreArm: Battery 1 below low voltage failsafe" in v.texts()) == battery_checked


def test_armed_on_the_ground_disarms_after_disarm_delay_and_rtl_is_not_armable():
    v = Vehicle("paper-2", params={"DISARM_DELAY": 4})
    v.step(5)
    assert v.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    t0 = v.t
    v.run_until(lambda: not v.flight.nav.armed, 10, "the auto-disarm")
    assert v.t - t0 == pytest.approx(4.0, abs=0.1)
    assert "Auto disarmed" in v.texts()
    assert v.set_mode("RTL") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_FAILED
    assert "Arm: Mode not armable" in v.texts()


def test_do_fence_enable_switches_the_fence_without_storing_it():
    v = Vehicle("paper-2")
    v.step(5)
    assert v.command(mav.MAV_CMD_DO_FENCE_ENABLE, 1) == mav.MAV_RESULT_ACCEPTED
    assert v.flight.nav.fence.enabled and v.flight.p["FENCE_ENABLE"] == 0
    st = v.flight.nav.status()
    assert st.fence_present and st.fence_enabled and not st.fence_breached
    assert v.command(mav.MAV_CMD_DO_FENCE_ENABLE, 0) == mav.MAV_RESULT_ACCEPTED
    assert not v.flight.nav.status().fence_enabled
    assert v.command(mav.MAV_CMD_DO_FENCE_ENABLE, 7) == mav.MAV_RESULT_DENIED
    assert any("Fence" in t for t in v.texts())


def test_commands_with_nan_or_huge_parameters_are_answered_not_crashed():
    v = Vehicle("paper-2")
    v.step(5)
    for cmd in (400, 176, 22, 300, 21, 20, 178, 511, 510, 512, 224, 179, 401, 207, 195, 197, 201, 115):
        for p in (math.nan, math.inf, -math.inf, 1e30, -1e30):
            res = v.command(cmd, p, p, p, p, p, p, p)
            assert res in (0, 1, 2, 3, 4), (cmd, p, res)
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mav.MAV_RESULT_ACCEPTED   # still answering



# every frame x the parts of type_mask: what the navigator is asked to fly
H_PSI = 40.0     # the vehicle's heading in the table below (NED degrees)


def _body(fwd, right):
    a = math.radians(90 - H_PSI)
    return fwd * math.cos(a) + right * math.sin(a), fwd * math.sin(a) - right * math.cos(a)


@pytest.mark.parametrize("frame, mask, fields, want", [
    # position targets (ENU x, y, z of the leg's end or the hold); the vehicle is at (5, 20, 10)
    (1, POS_ONLY, dict(x=30, y=10, z=-12), ("pos", 10, 30, 12)),
    (1, POS_ONLY | 1, dict(x=30, y=10, z=-12), ("pos", 10, 20, 12)),            # north ignored: kept
    (1, POS_ONLY | 2, dict(x=30, y=10, z=-12), ("pos", 5, 30, 12)),             # east ignored
    (1, POS_ONLY | 4, dict(x=30, y=10, z=0), ("pos", 10, 30, 10)),              # z ignored: kept
    (7, POS_ONLY, dict(x=10, y=-5, z=-2), ("pos", 0, 30, 12)),
    (8, POS_ONLY, dict(x=10, y=0, z=0), ("pos", 5 + _body(10, 0)[0], 20 + _body(10, 0)[1], 10)),
    (9, POS_ONLY, dict(x=0, y=10, z=-3), ("pos", 5 + _body(0, 10)[0], 20 + _body(0, 10)[1], 13)),
    (9, POS_ONLY | 4, dict(x=20, y=0, z=55), ("pos", 5 + _body(20, 0)[0], 20 + _body(20, 0)[1], 10)),
    (5, POS_ONLY, dict(lat=(40, 30), alt=200 + 14), ("pos", 40, 30, 14)),       # AMSL (home 200 m)
    (6, POS_ONLY, dict(lat=(40, 30), alt=14), ("pos", 40, 30, 14)),
    (11, POS_ONLY, dict(lat=(40, 30), alt=14), ("pos", 40, 30, 14)),             # terrain: flat
    (6, POS_ONLY | 4, dict(lat=(40, 30), alt=0), ("pos", 40, 30, 10)),
    # velocity targets (ENU vx, vy, vz)
    (1, VEL_ONLY, dict(vx=2, vy=-1, vz=-0.5), ("vel", -1, 2, 0.5)),
    (7, VEL_ONLY | 32, dict(vx=2, vy=0, vz=-3), ("vel", 0, 2, 0)),               # vz ignored: altitude kept
    (8, VEL_ONLY, dict(vx=3, vy=0, vz=0), ("vel", *_body(3, 0), 0)),
    (9, VEL_ONLY, dict(vx=0, vy=-2, vz=0), ("vel", *_body(0, -2), 0)),
    (6, VEL_ONLY, dict(lat=(0, 0), alt=0, vx=1, vy=1, vz=0), ("vel", 1, 1, 0)),   # NED: north 1, east 1
])
def test_every_frame_and_type_mask_asks_the_navigator_the_right_target(frame, mask, fields, want):
    from autopilot.common.messages import FlyLeg, FlyVelocity, HoldAt
    v = Vehicle("paper-2")
    v.guided_takeoff(10.0)
    local_target(v, 1, YAW_ONLY, yaw=math.radians(H_PSI))
    v.step(250 * 3)
    v.plant.s[0], v.plant.s[1] = 5.0, 20.0                # exactly there, for the table
    v.step(1)
    if "lat" in fields:
        la, lo = v.origin.to_latlon(*fields["lat"])
        v.send(mav.MAVLink_set_position_target_global_int_message(
            0, 1, 1, frame, mask, int(round(la * 1e7)), int(round(lo * 1e7)), fields["alt"],
            fields.get("vx", 0), fields.get("vy", 0), fields.get("vz", 0), 0, 0, 0, 0, 0))
    else:
        local_target(v, frame, mask, **fields)
    tgt = v.flight.nav.target
    b = v.flight.nav.ctx.brake
    if b is not None:                                     # braking first: the leg it will fly
        tgt = FlyLeg(0, 0, b[1][0], b[1][1], b[1][2])
    kind, a, b2, c = want
    if kind == "pos":
        if isinstance(tgt, FlyLeg):
            got = (tgt.x1_m, tgt.y1_m, tgt.z_m)
        else:
            assert isinstance(tgt, HoldAt)
            got = (tgt.x_m, tgt.y_m, tgt.z_m)
        assert got == pytest.approx((a, b2, c), abs=0.1)
    else:
        assert isinstance(tgt, FlyVelocity)
        assert (tgt.vx_mps, tgt.vy_mps, tgt.vz_mps) == pytest.approx((a, b2, c), abs=0.01)
