"""Missions and GUIDED with real clients over loopback (process tier): a pymavlink script
flies a 4-waypoint square in AUTO and sees MISSION_ITEM_REACHED 1..4 in order, then
jumps back with MISSION_SET_CURRENT as MAVProxy's `wp set` does; MAVProxy's
`position 20 0 0` flies 20 m ahead at the same altitude; MAVSDK uploads a mission with a
DO_SET_ROI_LOCATION and the nose tracks the ROI."""
import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from autopilot.common.frames import GeoOrigin
from sitl import Sitl, arm_and_take_off, command, connect, free_port, recv
from uqh_sitl.scenarios.scenario import load_scenario

pytestmark = pytest.mark.process

SCN = load_scenario("paper-2")
ORIGIN = GeoOrigin(*SCN.home)
SQUARE = [(20, 20), (70, 20), (70, 70), (20, 70)]


def item_int(seq, cmd, x=None, y=None, z=10.0, frame=6, p1=0.0, p2=0.0, p3=0.0, p4=0.0):
    lat = lon = 0
    if x is not None:
        la, lo = ORIGIN.to_latlon(x, y)
        lat, lon = int(round(la * 1e7)), int(round(lo * 1e7))
    current = 1 if seq == 0 else 0          # item 0, home, is current (MAVSDK checks)
    return mav.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, current, 1, p1, p2, p3, p4, lat, lon, z, 0)


def upload(c, items, timeout=20.0):
    """The MAVLink mission protocol from the script's side -> the MISSION_ACK type."""
    c.mav.mission_count_send(1, 1, len(items), 0)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = recv(c, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 2.0)
        if m is None:
            continue
        if m.get_type() == "MISSION_ACK":
            return m.type
        c.mav.send(items[m.seq])
    raise AssertionError("no MISSION_ACK")


def position(c):
    m = recv(c, "LOCAL_POSITION_NED", 5)
    assert m is not None
    return m.y, m.x, -m.z          # ENU


def test_pymavlink_square_reports_items_1_to_4_and_wp_set_jumps_back(tmp_path):
    port = free_port()
    with Sitl(tmp_path, scenario="paper-2", speed="5", gcs_ports=[port]):
        c = connect(port)
        home = item_int(0, 16, 0, 0, z=SCN.home[2], frame=5)
        items = [home] + [item_int(i + 1, 16, x, y, 10.0) for i, (x, y) in enumerate(SQUARE)]
        assert upload(c, items) == mav.MAV_MISSION_ACCEPTED
        assert command(c, 176, 1, 3) == 0                                  # AUTO
        end = time.monotonic() + 20
        while command(c, 400, 1) != 0:                                     # arm (after the first fix)
            assert time.monotonic() < end
            time.sleep(0.2)
        reached, currents = [], set()
        end = time.monotonic() + 60
        while len(reached) < 4 and time.monotonic() < end:
            m = recv(c, ["MISSION_ITEM_REACHED", "MISSION_CURRENT"], 2)
            if m is not None and m.get_type() == "MISSION_ITEM_REACHED":
                reached.append(m.seq)
            elif m is not None:
                currents.add(m.seq)
        assert reached == [1, 2, 3, 4]
        assert {1, 2, 3, 4} <= currents
        # MAVProxy's `wp set 2`: MISSION_SET_CURRENT, answered with MISSION_CURRENT
        c.mav.mission_set_current_send(1, 1, 2)
        cur = recv(c, "MISSION_CURRENT", 3, lambda m: m.seq == 2)
        assert cur is not None
        got = []
        end = time.monotonic() + 40
        while len(got) < 3 and time.monotonic() < end:
            m = recv(c, "MISSION_ITEM_REACHED", 2)
            if m is not None:
                got.append(m.seq)
        assert got == [2, 3, 4]
        x, y, z = position(c)
        assert math.hypot(x - 20, y - 70) < 3.0 and abs(z - 10) < 0.5


def test_mavproxy_position_20_0_0_flies_20_m_ahead_at_constant_altitude(tmp_path):
    from test_clients import MavProxy
    p_proxy, p_test = free_port(), free_port()
    with Sitl(tmp_path / "st", scenario="paper-2", speed="3", gcs_ports=[p_proxy, p_test]):
        mp = MavProxy(p_proxy, str(tmp_path))
        try:
            mp.expect("Detected vehicle", 20)
            c = connect(p_test)
            mp.send("mode GUIDED")
            mp.expect("DO_SET_MODE: ACCEPTED", 10)
            end = time.monotonic() + 20
            while True:
                mp.send("arm throttle")
                try:
                    mp.expect("COMPONENT_ARM_DISARM: ACCEPTED", 3)
                    break
                except AssertionError:
                    assert time.monotonic() < end
            mp.send("takeoff 10")
            assert recv(c, "GLOBAL_POSITION_INT", 30, lambda m: m.relative_alt > 9900) is not None
            time.sleep(2.0)
            att = recv(c, "ATTITUDE", 5)
            x0, y0, z0 = position(c)
            mp.send("position 20 0 0")
            zs = []
            end = time.monotonic() + 8                       # 24 s of sim time at --speed 3
            while time.monotonic() < end:
                zs.append(position(c)[2])
            x, y, z = position(c)
            psi = math.pi / 2 - att.yaw                    # ENU heading
            ahead = (x - x0) * math.cos(psi) + (y - y0) * math.sin(psi)
            side = -(x - x0) * math.sin(psi) + (y - y0) * math.cos(psi)
            assert ahead == pytest.approx(20.0, abs=1.0) and abs(side) < 1.0
            assert max(abs(q - z0) for q in zs) < 0.4
        finally:
            mp.close()


def test_mavsdk_mission_with_roi_points_the_nose_at_it(tmp_path):
    from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
    from mavsdk.plugins.telemetry import Telemetry

    log_subscribe(lambda *a: True)
    roi = (60, -40)
    raw = [item_int(0, 16, 0, 0, z=SCN.home[2], frame=5),
           item_int(1, 22, z=10.0),
           item_int(2, 195, *roi, z=0.0),                              # DO_SET_ROI_LOCATION
           item_int(3, 16, 20, 20, 10.0), item_int(4, 16, 110, 20, 10.0),
           item_int(5, 21, 110, 20, 0.0)]
    port = free_port()
    with Sitl(tmp_path, scenario="paper-2", speed="4", gcs_ports=[port]):
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            m.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = m.first_autopilot(15.0)
            assert system is not None
            mission, action, tel = MissionRaw(system), Action(system), Telemetry(system)
            mission.upload_mission([MissionItem(i.seq, i.frame, i.command, i.current, i.autocontinue, i.param1,
                                                i.param2, i.param3, i.param4, i.x, i.y, i.z, 0) for i in raw])
            down = mission.download_mission()
            assert [i.command for i in down] == [i.command for i in raw]
            samples = []

            def on_pos(p, _ud=None):
                samples.append(("p", ORIGIN.to_enu(p.latitude_deg, p.longitude_deg)))

            def on_head(h, _ud=None):
                samples.append(("h", h.heading_deg))
            tel.subscribe_position(on_pos)
            tel.subscribe_heading(on_head)
            end = time.monotonic() + 20
            while True:
                try:
                    action.arm()
                    break
                except Exception:
                    assert time.monotonic() < end
                    time.sleep(0.5)
            mission.start_mission()
            end = time.monotonic() + 60
            while time.monotonic() < end and not (tel.landed_state().value == 1 and not tel.armed()
                                                   and len(samples) > 100):
                time.sleep(0.2)
        finally:
            m.destroy()
    errs = []
    last = None
    for kind, val in samples:
        if kind == "p":
            last = val
        elif last is not None and 40 < last[0] < 100 and abs(last[1] - 20) < 3:
            want = math.degrees(math.atan2(roi[0] - last[0], roi[1] - last[1])) % 360
            errs.append(abs(math.remainder(val - want, 360)))
    assert len(errs) > 10
    assert sorted(errs)[len(errs) // 2] < 10.0          # the median heading error on the leg


def test_pymavlink_sees_arducopter_mission_details(tmp_path):
    """Over loopback (issue 18): MISSION_FLOAT in the capabilities, a CONDITION_YAW of
    640 deg accepted, home downloaded in frame 0, MISSION_CURRENT's state and total, and a
    second NAV_TAKEOFF in the air FAILED."""
    port = free_port()
    with Sitl(tmp_path, scenario="paper-2", speed="3", gcs_ports=[port]):
        c = connect(port)
        assert command(c, 512, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0      # REQUEST_MESSAGE
        av = recv(c, "AUTOPILOT_VERSION", 5)
        assert av is not None and av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        items = [item_int(0, 16, 0, 0, z=SCN.home[2], frame=5), item_int(1, 16, 20, 20, 10.0),
                 item_int(2, mav.MAV_CMD_CONDITION_YAW, frame=2, z=0.0, p1=640.0, p2=30.0)]
        assert upload(c, items) == mav.MAV_MISSION_ACCEPTED
        assert recv(c, "GLOBAL_POSITION_INT", 10) is not None              # the origin is known: home too
        c.mav.mission_request_int_send(1, 1, 0, 0)
        home = recv(c, "MISSION_ITEM_INT", 5, lambda m: m.seq == 0)
        assert home is not None and home.frame == mav.MAV_FRAME_GLOBAL and home.current == 1
        assert abs(home.z - SCN.home[2]) < 0.01
        cur = recv(c, "MISSION_CURRENT", 5)
        assert cur is not None and (cur.total, cur.mission_state, cur.mission_mode) == \
            (2, mav.MISSION_STATE_NOT_STARTED, 0)
        arm_and_take_off(c, 5.0)
        assert command(c, 22, 0, 0, 0, 0, 0, 0, 15.0) == mav.MAV_RESULT_FAILED     # NAV_TAKEOFF again
