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
