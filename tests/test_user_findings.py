"""What a user found by hand (docs/notes/h-user.md), each pinned in memory on the whole
vehicle (tests/vehicle.py): no sockets, no processes."""
import pytest

from autopilot.mavlink.dialect import mav
from vehicle import Vehicle

pytestmark = pytest.mark.fast


def test_upload_of_an_unknown_mission_type_is_refused_at_its_count():
    # found: MISSION_COUNT with mission_type 77 started a transfer (MISSION_REQUEST_INT
    # for type 77) that timed out 9 s later; ArduPilot answers UNSUPPORTED at once
    v = Vehicle()
    v.send(mav.MAVLink_mission_count_message(1, 1, 5, 77))
    assert not v.take("MISSION_REQUEST_INT") and not v.take("MISSION_REQUEST")
    acks = v.take("MISSION_ACK")
    assert [(a.type, a.mission_type) for a in acks] == [(mav.MAV_MISSION_UNSUPPORTED, 77)]


def test_download_of_an_unknown_mission_type_is_refused():
    v = Vehicle()
    v.send(mav.MAVLink_mission_request_list_message(1, 1, 77))
    assert not v.take("MISSION_COUNT")
    acks = v.take("MISSION_ACK")
    assert [(a.type, a.mission_type) for a in acks] == [(mav.MAV_MISSION_UNSUPPORTED, 77)]


def test_known_types_still_transfer():
    v = Vehicle()
    for mt in (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_RALLY):
        v.send(mav.MAVLink_mission_count_message(1, 1, 2, mt))
        req = v.take("MISSION_REQUEST_INT")
        assert [(r.seq, r.mission_type) for r in req] == [(0, mt)]
        v.send(mav.MAVLink_mission_request_list_message(1, 1, mt))
        assert [c.mission_type for c in v.take("MISSION_COUNT")] == [mt]


def test_a_new_auto_flies_at_wpnav_speed_after_a_do_change_speed():
    # found by hand: an ArduPilot autotest mission (no DO_CHANGE_SPEED) flown at 4 m/s,
    # the speed of the previous mission's DO_CHANGE_SPEED, not WPNAV_SPEED (10 m/s).
    # ArduCopter's ModeAuto::init calls wp_nav->wp_and_spline_init(), which sets the
    # WPNAV_SPEED again
    from autopilot.common.mission import DO_CHANGE_SPEED, NAV_TAKEOFF, NAV_WAYPOINT
    v = Vehicle()
    v.step(50)
    assert v.upload(v.mission(v.item(NAV_TAKEOFF, alt=10), v.item(DO_CHANGE_SPEED, p1=1, p2=4, frame=2),
                              v.item(NAV_WAYPOINT, 0, 40, alt=10))) == mav.MAV_MISSION_ACCEPTED
    assert v.set_mode("AUTO") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    v.run_until(lambda: v.flight.nav.speed_mps == 4.0, 60, "the DO_CHANGE_SPEED")
    assert v.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
    assert v.upload(v.mission(v.item(NAV_TAKEOFF, alt=10),
                              v.item(NAV_WAYPOINT, 0, -60, alt=10))) == mav.MAV_MISSION_ACCEPTED
    assert v.set_mode("AUTO") == mav.MAV_RESULT_ACCEPTED
    v.step(10)
    assert v.flight.nav.speed_mps == pytest.approx(10.0)       # WPNAV_SPEED 1000 cm/s


@pytest.mark.parametrize("no_path,safety,expected", [(False, False, (0, False)), (True, False, (2, False)),
                                                     (True, True, (2, True)), (False, True, (0, True))])
def test_the_ground_station_reads_the_avoid_value_the_vehicle_sends(no_path, safety, expected):
    # found reading uqh-gcs: `fly` took only avoid == 1 as a detour and == 2 as no path, and
    # `watch` likewise, so with the safety layer's bit (+4) a no-path (6) went unseen
    from groundstation.client import avoid_state
    v = Vehicle()
    v.step(10)
    v.flight.nav.no_path = no_path
    if safety:
        v.flight.safety.acted_t = v.flight.t
    msg = v.server.streams.avoid_state()
    assert msg.value == (2 if no_path else 0) + (4 if safety else 0)
    assert avoid_state(msg.value) == expected


def test_a_detour_with_the_safety_layer_acting_is_a_detour():
    from groundstation.client import avoid_state
    assert avoid_state(5) == (1, True) and avoid_state(1) == (1, False) and avoid_state(6) == (2, True)
