"""Mission, fence and rally items (autopilot/mavlink/items.py), fast: every MAVLink
mission command is stored, frames and parameters checked as AP_Mission does, and the
conversions never raise, whatever the fields hold (hypothesis); plus the sequencer's
AP_Mission rules driven without a vehicle (DO commands, conditions, jumps)."""
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from tools.examples import n_examples

from autopilot.common.frames import GeoOrigin
from autopilot.common.mission import (CONDITION_DELAY, DO_CHANGE_SPEED, DO_JUMP, DO_SET_ROI_LOCATION,
                                      NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, MissionItem, yaw_is_relative)
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.items import (FENCE, INT32_MAX, MISSION, MISSION_COMMANDS, RALLY, RALLY_POINT, Item,
                                     home_item, mission_item_to_enu, mission_to_enu, rally_items, rally_to_enu,
                                     validate_fence, validate_mission, validate_rally)
from autopilot.mavlink.wire import MavWire

O = GeoOrigin(48.6656, 6.1557, 200.0)
H = home_item(O)


def wp(seq, x, y, z=10.0, cmd=NAV_WAYPOINT, frame=6, **kw):
    lat, lon = O.to_latlon(x, y)
    return Item(seq, frame, cmd, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=z, **kw)


def test_every_mavlink_mission_command_is_stored_and_only_those():
    # QGC / MAVProxy missions carry camera, ROI, yaw, servo commands: all accepted
    for c in (mav.MAV_CMD_CONDITION_YAW, mav.MAV_CMD_DO_SET_ROI, mav.MAV_CMD_DO_DIGICAM_CONTROL,
              mav.MAV_CMD_DO_SET_SERVO, mav.MAV_CMD_IMAGE_START_CAPTURE, mav.MAV_CMD_DO_MOUNT_CONTROL,
              mav.MAV_CMD_NAV_VTOL_TAKEOFF, mav.MAV_CMD_DO_SET_CAM_TRIGG_DIST):
        it = wp(1, 10, 10, cmd=c, frame=2 if c not in (84,) else 6)
        assert validate_mission([H, it]) == (mav.MAV_MISSION_ACCEPTED, ""), c
    assert len(MISSION_COMMANDS) > 150
    # a number that is no MAV_CMD, or a fence / rally command in a mission: UNSUPPORTED
    for c in (0, 1, 31999, 5001, 5100):
        assert validate_mission([H, Item(1, 2, c)])[0] == mav.MAV_MISSION_UNSUPPORTED, c


@pytest.mark.parametrize("item, err", [
    (wp(1, 10, 10, frame=1), mav.MAV_MISSION_UNSUPPORTED_FRAME),             # local frame for a location
    (wp(1, 10, 10, frame=9), mav.MAV_MISSION_UNSUPPORTED_FRAME),
    (Item(1, 6, NAV_WAYPOINT, x=int(91e7), y=0, z=10), mav.MAV_MISSION_INVALID_PARAM5_X),
    (Item(1, 6, NAV_WAYPOINT, x=int(45e7), y=int(181e7), z=10), mav.MAV_MISSION_INVALID_PARAM6_Y),
    (wp(1, 10, 10, z=20000.0), mav.MAV_MISSION_INVALID_PARAM7),
    (wp(1, 10, 10, z=math.inf), mav.MAV_MISSION_INVALID_PARAM7),
    (wp(1, 10, 10, param1=-1.0), mav.MAV_MISSION_INVALID_PARAM1),           # hold time
    (wp(1, 10, 10, param2=-3.0), mav.MAV_MISSION_INVALID_PARAM2),           # acceptance radius
    (wp(1, 10, 10, param3=math.inf), mav.MAV_MISSION_INVALID_PARAM3),       # infinities always refused
    (wp(1, 10, 10, param4=-math.inf), mav.MAV_MISSION_INVALID_PARAM4),
    (wp(1, 0, 0, cmd=NAV_TAKEOFF, z=-5.0), mav.MAV_MISSION_INVALID_PARAM7),
    (Item(1, 2, DO_CHANGE_SPEED, 1, 80), mav.MAV_MISSION_INVALID_PARAM2),
    (Item(1, 2, DO_JUMP, 9, 2), mav.MAV_MISSION_INVALID_PARAM1),             # no item 9
    (Item(1, 2, DO_JUMP, 1.5, 2), mav.MAV_MISSION_INVALID_PARAM1),
    (Item(1, 2, DO_JUMP, 1, -2), mav.MAV_MISSION_INVALID_PARAM2),
    (Item(1, 2, CONDITION_DELAY, -4), mav.MAV_MISSION_INVALID_PARAM1),
    (Item(1, 2, mav.MAV_CMD_CONDITION_YAW, math.inf), mav.MAV_MISSION_INVALID_PARAM1),
    (Item(1, 2, mav.MAV_CMD_CONDITION_YAW, 640, -5), mav.MAV_MISSION_INVALID_PARAM2),   # negative rate
    (Item(1, 40, DO_CHANGE_SPEED, 1, 5), mav.MAV_MISSION_UNSUPPORTED_FRAME),  # no such frame
])
def test_invalid_items_get_the_spec_error(item, err):
    assert validate_mission([H, item])[0] == err


def test_valid_corner_cases_are_accepted():
    ok = [wp(1, 10, 10, param2=math.nan, param4=math.nan),                  # NaN: default
          Item(2, 2, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH),                    # QGC's RTL: frame MISSION
          wp(3, 10, 10, frame=2), wp(4, 10, 10, frame=0),                   # MISSION, GLOBAL (AMSL)
          Item(5, 2, DO_JUMP, 1, -1), Item(6, 0, DO_CHANGE_SPEED, 1, -1),
          Item(7, 3, NAV_WAYPOINT, z=10.0),                                 # lat = lon = 0: "here"
          Item(8, 2, mav.MAV_CMD_CONDITION_YAW, 640, 30, 1, 0),             # > 360: ArduPilot wraps it
          Item(9, 2, mav.MAV_CMD_CONDITION_YAW, -90, 0, 0, 0),
          Item(10, 2, mav.MAV_CMD_CONDITION_YAW, 720, 0, -1, 1),
          Item(11, 3, mav.MAV_CMD_CONDITION_YAW, 2, 22, 1, 3)]              # dronekit's suite: param4 3
    assert validate_mission([H] + ok) == (mav.MAV_MISSION_ACCEPTED, "")


def test_condition_yaw_s_relative_flag_is_read_as_arducopter_s_byte():
    assert [yaw_is_relative(v) for v in (0, 0.5, 1, 3, 255, -1, 1.5, math.nan)] == \
        [False, False, True, True, True, True, True, False]
    assert validate_mission([H, Item(1, 2, mav.MAV_CMD_CONDITION_YAW, 90, 0, 1, math.inf)])[0] == \
        mav.MAV_MISSION_INVALID_PARAM4


def test_conversion_to_enu_frames_and_jump_targets():
    items = [H, wp(1, 30, 40, z=10.0, frame=6), wp(2, 30, 40, z=215.0, frame=5),
             Item(3, 2, DO_JUMP, 1, 3), Item(4, 2, DO_SET_ROI_LOCATION), wp(5, 5, 5, cmd=NAV_LAND, z=0.0)]
    got = mission_to_enu(items, O)
    assert got[0].x == pytest.approx(30, abs=0.02) and got[0].y == pytest.approx(40, abs=0.02) and got[0].alt == 10.0
    assert got[1].alt == pytest.approx(15.0)                  # AMSL -> above home
    assert got[2].command == DO_JUMP and got[2].param1 == 0.0 and got[2].param2 == 3.0   # seq 1 -> index 0
    assert not got[3].has_position                            # no location: "here" / cancel
    assert got[4].command == NAV_LAND and got[4].alt == 0.0


def test_rally_points_validate_and_convert():
    pts = rally_items([(50, 60, 15.0), (-20, 10, 30.0)], O)
    assert validate_rally(pts) == (mav.MAV_MISSION_ACCEPTED, "")
    r = rally_to_enu(pts, O)
    assert (round(r[0].x, 1), round(r[0].y, 1), r[0].alt) == (50.0, 60.0, 15.0)
    bad = [Item(0, 6, RALLY_POINT, x=int(95e7), y=0, z=10, mission_type=RALLY)]
    assert validate_rally(bad)[0] == mav.MAV_MISSION_INVALID_PARAM5_X
    assert validate_rally([Item(0, 6, NAV_WAYPOINT, mission_type=RALLY)])[0] == mav.MAV_MISSION_UNSUPPORTED
    assert validate_rally([Item(0, 1, RALLY_POINT, mission_type=RALLY)])[0] == mav.MAV_MISSION_UNSUPPORTED_FRAME


def test_fence_items_refuse_infinite_or_nonsense_vertex_counts():
    f = [Item(0, 5, 5001, math.inf, x=int(48e7), y=int(6e7), mission_type=FENCE)]
    assert validate_fence(f)[0] == mav.MAV_MISSION_INVALID_PARAM1
    f = [Item(0, 5, 5003, 1e30, x=int(48e7), y=int(6e7), mission_type=FENCE)]
    assert validate_fence(f)[0] == mav.MAV_MISSION_INVALID_PARAM1


# -- property tests: the conversions never raise, round trips keep every field ---------------
floats = st.floats(allow_nan=True, allow_infinity=True, width=32)
i32 = st.integers(-2 ** 31, 2 ** 31 - 1)
u16 = st.integers(0, 65535)
u8 = st.integers(0, 255)


@st.composite
def items(draw):
    return Item(draw(u16), draw(u8), draw(st.sampled_from(sorted(MISSION_COMMANDS) + [0, 5001, 60000])),
                draw(floats), draw(floats), draw(floats), draw(floats), draw(i32), draw(i32), draw(floats),
                draw(st.integers(0, 1)), draw(st.integers(0, 1)), draw(st.sampled_from([MISSION, FENCE, RALLY])))


def same(a, b):
    return all((x == y) or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
               for x, y in zip(a.__dict__.values(), b.__dict__.values()))


@settings(max_examples=n_examples(300), deadline=None)
@given(items())
def test_item_wire_and_storage_round_trips_never_raise(it):
    wire = MavWire(1, 1)
    peer = MavWire(255, 190)
    msg = peer.parse(wire.pack(it.to_msg(255, 190)))[0]
    back = Item.from_msg(msg)
    assert same(back, Item(**{**it.__dict__, "param1": float(msg.param1), "param2": float(msg.param2),
                              "param3": float(msg.param3), "param4": float(msg.param4), "z": float(msg.z)}))
    assert same(Item.from_json(back.to_json()), back)
    # validation gives a result, the conversion of what validation accepts an item
    res, text = validate_mission([H, back])
    if res == mav.MAV_MISSION_ACCEPTED:
        mi = mission_item_to_enu(back, O)
        assert isinstance(mi, MissionItem)
    else:
        assert text
    validate_fence([back])
    validate_rally([back])


@settings(max_examples=n_examples(300), deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True, width=32), st.floats(allow_nan=True, allow_infinity=True, width=32),
       st.sampled_from([NAV_WAYPOINT, mav.MAV_CMD_DO_DIGICAM_CONTROL]))
def test_legacy_mission_item_with_any_coordinates_never_raises(lat, lon, cmd):
    peer = MavWire(255, 190)
    msg = mav.MAVLink_mission_item_message(1, 1, 1, 6, cmd, 0, 1, 0, 0, 0, 0, lat, lon, 10.0, 0)
    m = MavWire(1, 1).parse(peer.pack(msg))[0]
    it = Item.from_msg(m)
    assert -2 ** 31 <= it.x <= 2 ** 31 - 1 and -2 ** 31 <= it.y <= 2 ** 31 - 1
    res, _ = validate_mission([H, it])
    if cmd == NAV_WAYPOINT and (not math.isfinite(float(m.x)) or abs(float(m.x)) > 90):
        assert res == mav.MAV_MISSION_INVALID_PARAM5_X
    if not math.isfinite(float(m.x)) and cmd == NAV_WAYPOINT:
        assert it.x == INT32_MAX


@pytest.mark.parametrize("bad", [
    {"seq": -1, "frame": 6, "command": 16}, {"seq": 1, "frame": 6, "command": 16, "x": 2 ** 40},
    {"seq": 1, "frame": "six", "command": 16}, {"seq": 1, "frame": 6}, "not a dict",
    {"seq": 1, "frame": 6, "command": 16, "param1": "lots"}, {"seq": 1, "frame": 6, "command": 16, "extra": 1},
])
def test_stored_items_out_of_the_wire_ranges_are_refused_on_load(bad):
    with pytest.raises(ValueError):
        Item.from_json(bad)


def test_a_damaged_stored_mission_is_moved_aside_and_the_vehicle_boots_with_the_rest(tmp_path):
    import json
    from vehicle import Vehicle
    (tmp_path / "mission.json").write_text(json.dumps([{"seq": 0, "frame": 6, "command": 16, "x": 2 ** 40}]))
    (tmp_path / "fence.json").write_text("{not json")
    good = [Item(0, 6, RALLY_POINT, x=int(48.6656e7), y=int(6.1557e7), z=20.0, mission_type=RALLY).to_json()]
    (tmp_path / "rally.json").write_text(json.dumps(good))
    v = Vehicle(storage=tmp_path)
    v.step(5)
    assert (tmp_path / "mission.json.bad-1").exists() and not (tmp_path / "mission.json").exists()
    assert (tmp_path / "fence.json.bad-1").exists()
    t = v.texts()
    assert any(x.startswith("mission.json") for x in t) and any(x.startswith("fence.json") for x in t)
    assert v.flight.nav.mission == [] and len(v.flight.nav.rally) == 1
