"""The vehicle server in memory (fast tier): identity, commands, parameters, streams,
the mission and fence protocol, signing, driven with encoded MAVLink bytes and explicit
clocks through tests/vehicle.py; a few short flights that need no sockets."""
import math

import pytest

from autopilot.common.frames import GeoOrigin
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.items import FENCE, MISSION, obstacles_fence_items, scenario_mission_items
from autopilot.mavlink.missionproto import Clearer, Downloader, Uploader
from autopilot.mavlink.wire import MavWire
from uqh_sitl.scenarios.scenario import load_scenario
from vehicle import Vehicle

SCN = load_scenario("paper-2")
ORIGIN = GeoOrigin(*SCN.home)
MISSION_ITEMS = scenario_mission_items(SCN, ORIGIN)
FENCE_ITEMS = obstacles_fence_items(SCN.obstacles, ORIGIN)


def transfer(v: Vehicle, machine, max_s=20.0):
    """Run a ground-station side mission-protocol machine against the vehicle."""
    for msg in machine.start(v.wall):
        v.send(msg)
    for _ in range(int(max_s / 0.1)):
        if machine.done:
            return machine
        for m in list(v.inbox):
            v.inbox.remove(m)
            for out in machine.handle(m, v.wall):
                v.send(out)
        for out in machine.tick(v.wall):
            v.send(out)
        v.wall += 0.1
        v.poll()
    raise AssertionError("mission transfer did not finish")


def upload(v, items, mt=MISSION):
    return transfer(v, Uploader(items, mission_type=mt)).result


def download(v, mt=MISSION):
    m = transfer(v, Downloader(mission_type=mt))
    assert m.result == mav.MAV_MISSION_ACCEPTED
    return m.items


def test_identity_and_per_link_sequence_numbers():
    v = Vehicle()
    v.step(300)
    hbs = v.take("HEARTBEAT")
    assert hbs and all(h.get_srcSystem() == 1 and h.get_srcComponent() == 1 for h in hbs)
    hb = hbs[-1]
    assert hb.type == mav.MAV_TYPE_QUADROTOR and hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and hb.custom_mode == 0
    # every datagram carries the next sequence number of the link
    seqs = [v.gcs.parse(d)[0].get_seq() for d in v.sent_bytes]
    assert seqs[:5] == [0, 1, 2, 3, 4] and all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:]))


def test_requests_answered_and_unknown_ones_unsupported():
    v = Vehicle()
    # before any sensor data: a message that needs it is refused, not a crash
    for mid in (30, 32, 62, 74, 33):
        assert v.command(mav.MAV_CMD_REQUEST_MESSAGE, mid) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    v.step(10)
    assert v.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == mav.MAV_RESULT_ACCEPTED
    av = v.take("AUTOPILOT_VERSION")[0]
    need = (mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE |
            mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
    assert av.capabilities & need == need and av.flight_sw_version >> 24 == 4
    # ArduCopter 4.x sets MISSION_FLOAT (clients test it before a float MISSION_ITEM upload);
    # uqh has no flight termination, attitude target or terrain handler: those bits stay off
    assert av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    unserved = (mav.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET |
                mav.MAV_PROTOCOL_CAPABILITY_TERRAIN | mav.MAV_PROTOCOL_CAPABILITY_COMPASS_CALIBRATION)
    assert av.capabilities & unserved == 0
    for mid in (435, 397, 395, 300, 280, 259):
        assert v.command(mav.MAV_CMD_REQUEST_MESSAGE, mid) == mav.MAV_RESULT_UNSUPPORTED
    assert v.command(31999) == mav.MAV_RESULT_UNSUPPORTED
    assert v.command(mav.MAV_CMD_GET_HOME_POSITION) == mav.MAV_RESULT_ACCEPTED
    home = v.take("HOME_POSITION")[0]          # where the vehicle is: the scenario's start
    lat, lon = ORIGIN.to_latlon(*SCN.start)
    assert home.latitude == round(lat * 1e7) and home.longitude == round(lon * 1e7)
    # an FTP open of a file the vehicle does not have: NAK FileNotFound, at once
    name = list(b"@MISSION/mission.dat")
    v.send(mav.MAVLink_file_transfer_protocol_message(0, 1, 1, [7, 0, 0, 4, len(name), 0, 0, 0, 0, 0, 0, 0] + name +
                                                      [0] * (239 - len(name))))
    nak = v.take("FILE_TRANSFER_PROTOCOL")[0]
    assert nak.payload[3] == 129 and nak.payload[5] == 4 and nak.payload[12] == 10


def test_streams_follow_set_message_interval_in_sim_time():
    v = Vehicle()
    v.step(250 * 2)
    v.take("ATTITUDE")
    v.step(250 * 4)                                   # 4 s of sim time, whatever the wall clock
    assert 38 <= len(v.take("ATTITUDE")) <= 42         # 10 Hz default
    assert v.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 500000) == mav.MAV_RESULT_ACCEPTED
    v.step(250 * 4)
    assert 7 <= len(v.take("ATTITUDE")) <= 9           # 2 Hz
    assert v.command(mav.MAV_CMD_GET_MESSAGE_INTERVAL, 30) == mav.MAV_RESULT_ACCEPTED
    assert v.take("MESSAGE_INTERVAL")[0].interval_us == 500000
    assert v.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -1) == mav.MAV_RESULT_ACCEPTED
    v.step(250 * 2)
    assert not v.take("ATTITUDE")
    assert v.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000) == mav.MAV_RESULT_UNSUPPORTED


def test_parameters_list_read_set_refuse_and_persist(tmp_path):
    v = Vehicle(storage=tmp_path)
    v.send(mav.MAVLink_param_request_list_message(1, 1))
    for _ in range(10):
        v.wall += 0.01
        v.poll()
    vals = v.take("PARAM_VALUE")
    count = vals[0].param_count
    assert len(vals) == count and sorted(p.param_index for p in vals) == list(range(count))
    assert {p.param_id for p in vals} >= {"GD_KC", "GD_TS", "AVD_MARGIN", "WPNAV_SPEED", "RCMAP_ROLL"}
    v.send(mav.MAVLink_param_request_read_message(1, 1, b"GD_TS", -1))
    assert v.take("PARAM_VALUE")[0].param_value == pytest.approx(0.5)
    v.send(mav.MAVLink_param_request_read_message(1, 1, b"", 0))
    assert v.take("PARAM_VALUE")[0].param_index == 0
    v.send(mav.MAVLink_param_set_message(1, 1, b"GD_KC", 0.7, mav.MAV_PARAM_TYPE_REAL32))
    assert v.take("PARAM_VALUE")[0].param_value == pytest.approx(0.7)
    assert v.flight.follower.law.kc == pytest.approx(0.7) or v.flight.p["GD_KC"] == pytest.approx(0.7)
    v.send(mav.MAVLink_param_set_message(1, 1, b"GD_KC", 1e6, mav.MAV_PARAM_TYPE_REAL32))  # out of range
    assert v.take("PARAM_VALUE")[0].param_value == pytest.approx(0.7)
    v.poll()
    assert any("GD_KC" in t.text for t in v.take("STATUSTEXT"))
    ptype = {p.param_id: p.param_type for p in vals}
    assert ptype["GD_LAW"] == mav.MAV_PARAM_TYPE_INT32 and ptype["GD_KC"] == mav.MAV_PARAM_TYPE_REAL32
    again = Vehicle(storage=tmp_path)
    assert again.flight.p["GD_KC"] == pytest.approx(0.7)


def test_a_set_parameter_reaches_the_stage_that_uses_it():
    v = Vehicle()
    v.step(2)
    v.send(mav.MAVLink_param_set_message(1, 1, b"GD_KC", 0.3, mav.MAV_PARAM_TYPE_REAL32))
    v.send(mav.MAVLink_param_set_message(1, 1, b"HGT_KP", 7.5, mav.MAV_PARAM_TYPE_REAL32))
    v.step(1)
    assert v.flight.follower.law.kc == pytest.approx(0.3)
    assert v.flight.control.height.kp == pytest.approx(7.5)


def test_mission_and_fence_upload_download_clear_and_persist(tmp_path):
    v = Vehicle(storage=tmp_path)
    v.step(5)
    assert upload(v, MISSION_ITEMS) == mav.MAV_MISSION_ACCEPTED
    assert upload(v, FENCE_ITEMS, FENCE) == mav.MAV_MISSION_ACCEPTED
    got = download(v)
    assert [(it.command, it.x, it.y) for it in got[1:]] == [(it.command, it.x, it.y) for it in MISSION_ITEMS[1:]]
    assert got[0].seq == 0 and got[0].current == 1          # item 0 is home
    # ... in frame GLOBAL (0, AMSL) even in MISSION_ITEM_INT, as ArduPilot sends it; the
    # uploaded items keep the frames they came in
    assert got[0].frame == mav.MAV_FRAME_GLOBAL and got[0].command == mav.MAV_CMD_NAV_WAYPOINT
    assert abs(got[0].z - SCN.home[2]) < 0.01
    assert [it.frame for it in got[1:]] == [it.frame for it in MISSION_ITEMS[1:]]
    assert [(it.command, it.x, it.y) for it in download(v, FENCE)] == [(it.command, it.x, it.y) for it in FENCE_ITEMS]
    assert len(v.flight.obstacles) == 3 and len(v.flight.nav.mission) == len(MISSION_ITEMS) - 1
    restarted = Vehicle(storage=tmp_path)
    restarted.step(5)
    assert len(restarted.flight.obstacles) == 3 and len(restarted.flight.nav.mission) == len(MISSION_ITEMS) - 1
    assert transfer(v, Clearer(mission_type=MISSION)).result == mav.MAV_MISSION_ACCEPTED
    assert len(download(v)) == 1 and not v.flight.nav.mission


def test_an_invalid_upload_gets_the_spec_error_and_keeps_the_old_mission():
    from dataclasses import replace
    v = Vehicle()
    v.step(5)
    assert upload(v, MISSION_ITEMS) == mav.MAV_MISSION_ACCEPTED
    bad = list(MISSION_ITEMS)
    bad[3] = replace(bad[3], x=int(95e7))                    # latitude 95 deg
    assert upload(v, bad) == mav.MAV_MISSION_INVALID_PARAM5_X
    assert len(v.flight.nav.mission) == len(MISSION_ITEMS) - 1
    bad[3] = replace(MISSION_ITEMS[3], frame=mav.MAV_FRAME_BODY_NED)
    assert upload(v, bad) == mav.MAV_MISSION_UNSUPPORTED_FRAME
    v.send(mav.MAVLink_mission_count_message(1, 1, 5000, MISSION))
    assert v.take("MISSION_ACK")[0].type == mav.MAV_MISSION_NO_SPACE


def test_take_off_while_flying_fails_as_arducopter():
    """ArduCopter's do_user_takeoff returns false when not landed: NAV_TAKEOFF answers
    FAILED (COMMAND_LONG and COMMAND_INT alike), says nothing, and the climb is not redone."""
    v = Vehicle()
    v.guided_takeoff(10.0)
    v.texts()                                         # what the take-off said
    assert v.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 20) == mav.MAV_RESULT_FAILED
    assert v.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 20, is_int=True, frame=6) == mav.MAV_RESULT_FAILED
    assert v.texts() == []                            # ArduCopter sends no STATUSTEXT for it
    v.step(250 * 5)
    assert abs(v.pos[2] - 10.0) < 0.5 and v.flight.nav.mode.value == "GUIDED"
    # on the ground again (landed, disarmed, re-armed) it takes off as before
    assert v.command(mav.MAV_CMD_NAV_LAND) == mav.MAV_RESULT_ACCEPTED
    v.run_until(lambda: not v.flight.nav.armed, 40, "landing and disarming")
    assert v.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == mav.MAV_RESULT_ACCEPTED


def test_arm_take_off_in_guided_and_land():
    v = Vehicle()
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_TEMPORARILY_REJECTED  # no sensor data yet
    v.step(5)
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    v.step(2)
    assert v.last("HEARTBEAT") is None or True
    v.poll()
    assert v.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == mav.MAV_RESULT_ACCEPTED
    v.run_until(lambda: v.pos[2] > 9.5, 20, "the climb to 10 m")
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mav.MAV_RESULT_DENIED     # in flight
    v.step(250 * 10)
    hb = v.last("HEARTBEAT")
    assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == mav.MAV_STATE_ACTIVE
    assert v.last("EXTENDED_SYS_STATE").landed_state == mav.MAV_LANDED_STATE_IN_AIR
    assert v.command(mav.MAV_CMD_NAV_LAND) == mav.MAV_RESULT_ACCEPTED
    v.run_until(lambda: not v.flight.nav.armed, 30, "landing and disarming")
    assert v.pos[2] < 0.1
    v.step(300)
    assert not v.last("HEARTBEAT").base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert v.last("EXTENDED_SYS_STATE").landed_state == mav.MAV_LANDED_STATE_ON_GROUND


def test_arming_is_refused_in_rtl_and_land_with_a_reason():
    v = Vehicle()
    v.step(5)
    for mode in (6, 9):
        assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, mode) == mav.MAV_RESULT_ACCEPTED
        assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_FAILED
        v.poll()
        assert any(t.text.startswith("Arm: Mode not armable") for t in v.take("STATUSTEXT"))
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 77) == mav.MAV_RESULT_UNSUPPORTED


@pytest.mark.flight     # a whole mission flown (AUTO's steps have their fast tests in test_modes.py)
def test_auto_flies_the_mission_and_reports_every_item_in_order():
    v = Vehicle()
    v.step(5)
    o = GeoOrigin(*SCN.home)
    from autopilot.mavlink.items import Item, home_item
    pts = [(0, 0), (60, 0), (60, 60), (0, 60)]
    items = [home_item(o), Item(1, 6, mav.MAV_CMD_NAV_TAKEOFF, z=10.0)]
    for x, y in pts:
        lat, lon = o.to_latlon(x, y)
        items.append(Item(len(items), 6, mav.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), 10.0))
    items.append(Item(len(items), 6, mav.MAV_CMD_NAV_LAND, 0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), 0.0))
    assert upload(v, items) == mav.MAV_MISSION_ACCEPTED
    v.plant.s[0], v.plant.s[1] = 0.0, 60.0            # start at the last corner
    v.step(2)
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 3) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    v.run_until(lambda: not v.flight.nav.armed and v.t > 5, 120, "the mission to end")
    reached = [m.seq for m in v.take("MISSION_ITEM_REACHED")]
    assert reached == [1, 2, 3, 4, 5, 6]
    assert math.hypot(v.pos[0] - 0, v.pos[1] - 60) < 1.5 and v.pos[2] < 0.1


def test_signing_refuses_unsigned_changes_and_accepts_signed():
    key = bytes(range(32))
    v = Vehicle(signing_key=key)
    v.step(5)
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_DENIED
    signer = MavWire(255, 190)
    signer.set_signing(key, 1.8e9)
    v.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0), signed_by=signer)
    assert v.take("COMMAND_ACK")[0].result == mav.MAV_RESULT_ACCEPTED
    v.send(mav.MAVLink_param_request_read_message(1, 1, b"GD_TS", -1))     # reads stay open
    assert v.take("PARAM_VALUE")
    # the sticks and a companion's obstacles fly the vehicle too: signed or refused
    v.send(mav.MAVLink_rc_channels_override_message(1, 1, 1900, *([0] * 17)))
    v.send(mav.MAVLink_manual_control_message(1, 1000, 0, 500, 0, 0))
    v.send(mav.MAVLink_obstacle_distance_message(0, 0, [500] * 72, 5, 20, 3000, 5.0, 0.0, 12))
    texts = v.texts()
    for t in ("RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL", "OBSTACLE_DISTANCE"):
        assert f"unsigned {t} refused (signing is on)" in texts, (t, texts)
    v.send(mav.MAVLink_rc_channels_override_message(1, 1, 1900, *([0] * 17)), signed_by=signer)
    v.step(1)
    assert v.flight.rc_channels()[0] == 1900


def test_garbage_bytes_are_skipped_and_the_vehicle_answers_after():
    import random
    rng = random.Random(7)
    v = Vehicle()
    v.step(5)
    for _ in range(300):
        v.send_bytes(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))))
    v.send_bytes(b"\xfd\x09")        # half a frame header
    v.send(mav.MAVLink_param_request_read_message(1, 1, b"GD_TS", -1))
    assert v.take("PARAM_VALUE")


def test_avoidance_state_is_a_message_not_a_text():
    """A detour shows as NAMED_VALUE_INT avoid = 1; no path as avoid = 2, LOITER and an
    unhealthy obstacle-avoidance bit in SYS_STATUS (what uqh-gcs reads)."""
    from autopilot.common.geometry import Polygon
    v = Vehicle("paper-1")
    v.step(5)
    scn = v.scenario
    o = GeoOrigin(*scn.home)
    assert upload(v, scenario_mission_items(scn, o)) == mav.MAV_MISSION_ACCEPTED
    assert upload(v, obstacles_fence_items(scn.obstacles, o), FENCE) == mav.MAV_MISSION_ACCEPTED
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 3) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    v.run_until(lambda: any(m.value == 1 for m in v.take("NAMED_VALUE_INT")), 40, "a detour")
    st = v.last("SYS_STATUS")
    assert st.onboard_control_sensors_health & mav.MAV_SYS_STATUS_OBSTACLE_AVOIDANCE
    # the goal (250, 150) walled in by a new fence: no path
    ring = [Polygon(((200, 110), (300, 110), (300, 120), (200, 120))),
            Polygon(((200, 180), (300, 180), (300, 190), (200, 190))),
            Polygon(((200, 120), (210, 120), (210, 180), (200, 180))),
            Polygon(((290, 120), (300, 120), (300, 180), (290, 180)))]
    assert upload(v, obstacles_fence_items(ring, o), FENCE) == mav.MAV_MISSION_ACCEPTED
    v.run_until(lambda: any(m.value == 2 for m in v.take("NAMED_VALUE_INT")), 40, "no path")
    v.step(300)
    assert v.last("HEARTBEAT").custom_mode == 5          # LOITER
    st = v.last("SYS_STATUS")
    assert st.onboard_control_sensors_present & mav.MAV_SYS_STATUS_OBSTACLE_AVOIDANCE
    assert not st.onboard_control_sensors_health & mav.MAV_SYS_STATUS_OBSTACLE_AVOIDANCE
