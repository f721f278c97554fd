"""The autopilot over MAVLink, driven by raw pymavlink: identity, streams, commands,
parameters, the mission/fence protocol and its corners, robustness, persistence,
signing. Each test starts its own processes on free loopback ports."""
import hashlib
import math
import random
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from autopilot.common.frames import GeoOrigin
from autopilot.mavlink.items import FENCE, MISSION, Item, obstacles_fence_items, scenario_mission_items
from autopilot.endpoint.parameters import unpack_params
from autopilot.mavlink.missionproto import Uploader
from uqh_sitl.scenarios.scenario import load_scenario
from sitl import Sitl, arm_and_take_off, command, connect, recv

pytestmark = pytest.mark.process

SCN = load_scenario("paper-2")
ORIGIN = GeoOrigin(*SCN.home)
MISSION_ITEMS = scenario_mission_items(SCN, ORIGIN)
FENCE_ITEMS = obstacles_fence_items(SCN.obstacles, ORIGIN)


def send_count(c, n, mt=MISSION):
    c.mav.mission_count_send(1, 1, n, mt)


def upload_raw(c, items, mt=MISSION, legacy=False, timeout=10.0):
    """A by-the-book upload answering every request; returns the final MISSION_ACK."""
    send_count(c, len(items), mt)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = recv(c, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 2.0)
        if m is None:
            continue
        if m.get_type() == "MISSION_ACK":
            return m
        c.mav.send(items[m.seq].to_msg(1, 1, legacy=legacy))
    raise AssertionError("upload did not end")


def download_raw(c, mt=MISSION, legacy=False):
    c.mav.mission_request_list_send(1, 1, mt)
    cnt = recv(c, "MISSION_COUNT", 3.0, lambda m: m.mission_type == mt)
    assert cnt is not None
    items = []
    for i in range(cnt.count):
        if legacy:
            c.mav.mission_request_send(1, 1, i, mt)
            m = recv(c, "MISSION_ITEM", 3.0, lambda m: m.seq == i)
        else:
            c.mav.mission_request_int_send(1, 1, i, mt)
            m = recv(c, "MISSION_ITEM_INT", 3.0, lambda m: m.seq == i)
        assert m is not None, f"item {i} not sent"
        items.append(Item.from_msg(m))
    c.mav.mission_ack_send(1, 1, 0, mt)
    return items


def commands_of(items):
    return [(it.command, it.x, it.y, round(it.z, 3)) for it in items[1:]]


def test_identity_version_and_unknown_requests(tmp_path):
    with Sitl(tmp_path) as s:
        c = connect(s.gcs_ports[0])
        hb = recv(c, "HEARTBEAT", 5, lambda m: m.get_srcSystem() == 1)
        assert hb.get_srcComponent() == 1 and hb.type == mav.MAV_TYPE_QUADROTOR
        assert hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and hb.custom_mode == 0
        assert command(c, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == mav.MAV_RESULT_ACCEPTED
        v = recv(c, "AUTOPILOT_VERSION", 3)
        need = (mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE |
                mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 |
                mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
        assert v.capabilities & need == need and v.flight_sw_version >> 24 == 4
        assert v.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY     # rally points are served
        for mid in (435, 397, 395, 300, 280, 259):
            assert command(c, mav.MAV_CMD_REQUEST_MESSAGE, mid) == mav.MAV_RESULT_UNSUPPORTED
        assert command(c, 31999) == mav.MAV_RESULT_UNSUPPORTED
        assert command(c, mav.MAV_CMD_GET_HOME_POSITION) == mav.MAV_RESULT_ACCEPTED
        home = recv(c, "HOME_POSITION", 3)
        assert abs(home.latitude * 1e-7 - ORIGIN.to_latlon(*SCN.start)[0]) < 1e-6
        # COMMAND_INT gets acks too
        c.mav.command_int_send(1, 1, 0, 31998, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        ack = recv(c, "COMMAND_ACK", 3, lambda m: m.command == 31998)
        assert ack.result == mav.MAV_RESULT_UNSUPPORTED


def test_streams_follow_set_message_interval_in_sim_time(tmp_path):
    with Sitl(tmp_path, speed="4") as s:
        c = connect(s.gcs_ports[0])
        assert command(c, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, 20000) == 0
        first = recv(c, "ATTITUDE", 3)
        n, last = 0, first
        while last.time_boot_ms - first.time_boot_ms < 2000:
            last = recv(c, "ATTITUDE", 3)
            n += 1
        # 50 Hz of sim time, at 4x real time
        assert 95 <= n <= 105
        assert command(c, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, -1) == 0
        c.recv_match(type="ATTITUDE", blocking=True, timeout=0.3)
        assert recv(c, "ATTITUDE", 1.0) is None
        for t in ("SYS_STATUS", "EXTENDED_SYS_STATE", "GLOBAL_POSITION_INT", "BATTERY_STATUS",
                  "VFR_HUD", "MISSION_CURRENT", "LOCAL_POSITION_NED", "HOME_POSITION"):
            assert recv(c, t, 4) is not None, t
        st = recv(c, "SYS_STATUS", 3)
        assert st.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK


def test_parameters_list_read_set_and_ftp(tmp_path):
    with Sitl(tmp_path, sim=False) as s:
        c = connect(s.gcs_ports[0])
        c.mav.param_request_list_send(1, 1)
        got = {}
        end = time.monotonic() + 10
        count = None
        while (count is None or len(got) < count) and time.monotonic() < end:
            m = recv(c, "PARAM_VALUE", 2)
            if m:
                got[m.param_index] = m
                count = m.param_count
        assert count and sorted(got) == list(range(count))
        names = {m.param_id: m for m in got.values()}
        for name in ("GD_KC", "GD_T1", "EKF_Q_U", "AVD_MARGIN", "YAW_KP_MAX", "RCMAP_ROLL", "RC1_MIN",
                     "COMPASS_DEV_ID", "INS_ACCOFFS_X", "BATT_MONITOR", "FS_GCS_ENABLE", "RTL_ALT"):
            assert name in names, name
        assert names["GD_LAW"].param_type == mav.MAV_PARAM_TYPE_INT32
        assert names["GD_KC"].param_type == mav.MAV_PARAM_TYPE_REAL32
        assert names["INS_ACCOFFS_X"].param_value != 0
        c.mav.param_request_read_send(1, 1, b"", names["GD_T2"].param_index)
        assert recv(c, "PARAM_VALUE", 3, lambda m: m.param_id == "GD_T2").param_value == pytest.approx(1.5)
        c.mav.param_set_send(1, 1, b"GD_KC", 1.25, mav.MAV_PARAM_TYPE_REAL32)
        assert recv(c, "PARAM_VALUE", 3, lambda m: m.param_id == "GD_KC").param_value == pytest.approx(1.25)
        c.mav.param_set_send(1, 1, b"GD_KC", 1e9, mav.MAV_PARAM_TYPE_REAL32)      # out of range
        assert recv(c, "PARAM_VALUE", 3, lambda m: m.param_id == "GD_KC").param_value == pytest.approx(1.25)
        assert "GD_KC" in recv(c, "STATUSTEXT", 3).text
        # MAVLink FTP: the parameter file, as ArduPilot serves it (tests/test_links.py has more)
        data = ftp_fetch(c, "@PARAM/param.pck")
        packed = {n: v for n, v, _d in unpack_params(data)}
        assert set(packed) == set(names) and packed["GD_KC"] == pytest.approx(1.25)


def ftp_fetch(c, path, timeout=5.0):
    """OpenFileRO + BurstReadFile + TerminateSession with raw FILE_TRANSFER_PROTOCOL."""
    import struct

    def req(seq, op, size=0, offset=0, data=b""):
        payload = struct.pack("<HBBBBBBI", seq, 0, op, size, 0, 0, 0, offset) + data
        c.mav.file_transfer_protocol_send(0, 1, 1, list(payload.ljust(251, b"\0")))
    req(0, 4, len(path), 0, path.encode())
    ack = recv(c, "FILE_TRANSFER_PROTOCOL", timeout, lambda m: m.payload[5] == 4)
    assert ack is not None and ack.payload[3] == 128, "OpenFileRO refused"
    req(1, 15, 239, 0)
    got = {}
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = recv(c, "FILE_TRANSFER_PROTOCOL", 2, lambda m: m.payload[5] == 15)
        assert m is not None, "burst read stalled"
        p = bytes(m.payload)
        _seq, _s, op, size, _r, burst_complete, _pad, offset = struct.unpack_from("<HBBBBBBI", p)
        if op == 129:
            break
        got[offset] = p[12:12 + size]
        if burst_complete:
            break
    req(2, 1)
    return b"".join(got[k] for k in sorted(got))


def test_mission_and_fence_upload_download_clear(tmp_path):
    with Sitl(tmp_path, sim=False) as s:
        c = connect(s.gcs_ports[0])
        assert upload_raw(c, MISSION_ITEMS).type == mav.MAV_MISSION_ACCEPTED
        assert upload_raw(c, FENCE_ITEMS, FENCE).type == mav.MAV_MISSION_ACCEPTED
        assert commands_of(download_raw(c)) == commands_of(MISSION_ITEMS)
        assert [(i.command, i.x, i.y, i.param1) for i in download_raw(c, FENCE)] == \
            [(i.command, i.x, i.y, i.param1) for i in FENCE_ITEMS]
        # legacy MISSION_ITEM both ways
        assert upload_raw(c, MISSION_ITEMS, legacy=True).type == mav.MAV_MISSION_ACCEPTED
        legacy = download_raw(c, legacy=True)
        assert [(i.command, round(i.z, 3)) for i in legacy[1:]] == [(i.command, round(i.z, 3)) for i in MISSION_ITEMS[1:]]
        # float32 degrees both ways: ~3e-6 deg each (docs/clients.md, pymavlink), ~0.7 m
        assert all(abs(a.x - b.x) <= 60 and abs(a.y - b.y) <= 60 for a, b in zip(legacy[1:], MISSION_ITEMS[1:]))
        c.mav.mission_clear_all_send(1, 1, FENCE)
        assert recv(c, "MISSION_ACK", 3).type == mav.MAV_MISSION_ACCEPTED
        assert download_raw(c, FENCE) == []
        # only item 0 means empty (MAVSDK's clear)
        assert upload_raw(c, MISSION_ITEMS[:1]).type == mav.MAV_MISSION_ACCEPTED
        assert len(download_raw(c)) == 1


@pytest.mark.parametrize("bad,code", [
    ("polygon2", mav.MAV_MISSION_INVALID_PARAM1),
    ("command", mav.MAV_MISSION_UNSUPPORTED),
    ("frame", mav.MAV_MISSION_UNSUPPORTED_FRAME),
    ("lat", mav.MAV_MISSION_INVALID_PARAM5_X),
    ("radius", mav.MAV_MISSION_INVALID_PARAM2),
    ("bowtie", mav.MAV_MISSION_INVALID),
    ("circle", mav.MAV_MISSION_INVALID_PARAM1),
])
def test_invalid_uploads_get_the_spec_error_and_keep_the_old(tmp_path, bad, code):
    with Sitl(tmp_path, sim=False) as s:
        c = connect(s.gcs_ports[0])
        assert upload_raw(c, MISSION_ITEMS).type == mav.MAV_MISSION_ACCEPTED
        assert upload_raw(c, FENCE_ITEMS, FENCE).type == mav.MAV_MISSION_ACCEPTED
        mt, items = MISSION, list(MISSION_ITEMS)
        w = items[3]
        if bad == "command":
            items[3] = Item(**{**w.__dict__, "command": 31999})     # no MAV_CMD (31000 is USER_1)
        elif bad == "frame":
            items[3] = Item(**{**w.__dict__, "frame": 1})
        elif bad == "lat":
            items[3] = Item(**{**w.__dict__, "x": 95 * 10 ** 7})
        elif bad == "radius":
            items[3] = Item(**{**w.__dict__, "param2": -3.0})
        else:
            mt = FENCE
            f = FENCE_ITEMS[0]
            if bad == "polygon2":
                items = [Item(**{**f.__dict__, "seq": i, "param1": 2.0}) for i in range(2)]
            elif bad == "circle":
                items = [Item(**{**f.__dict__, "seq": 0, "command": 5004, "param1": 0.0})]
            else:
                v = [ORIGIN.to_latlon(*p) for p in ((0, 50), (10, 60), (10, 50), (0, 60))]
                items = [Item(i, 5, 5002, 4.0, 0, 0, 0, int(la * 1e7), int(lo * 1e7), 0.0, mission_type=FENCE)
                         for i, (la, lo) in enumerate(v)]
        assert upload_raw(c, items, mt).type == code
        assert commands_of(download_raw(c)) == commands_of(MISSION_ITEMS)
        assert len(download_raw(c, FENCE)) == len(FENCE_ITEMS)


def test_out_of_sequence_and_duplicate_items(tmp_path):
    with Sitl(tmp_path, sim=False) as s:
        c = connect(s.gcs_ports[0])
        send_count(c, len(MISSION_ITEMS))
        r = recv(c, "MISSION_REQUEST_INT", 3)
        assert r.seq == 0
        c.mav.send(MISSION_ITEMS[2].to_msg(1, 1))          # out of sequence
        assert recv(c, "MISSION_REQUEST_INT", 3).seq == 0   # asked again for 0
        c.mav.send(MISSION_ITEMS[0].to_msg(1, 1))
        assert recv(c, "MISSION_REQUEST_INT", 3).seq == 1
        c.mav.send(MISSION_ITEMS[0].to_msg(1, 1))          # duplicate
        assert recv(c, "MISSION_REQUEST_INT", 3).seq == 1
        for i in range(1, len(MISSION_ITEMS)):
            c.mav.send(MISSION_ITEMS[i].to_msg(1, 1))
            m = recv(c, ["MISSION_REQUEST_INT", "MISSION_ACK"], 3)
        assert m.get_type() == "MISSION_ACK" and m.type == mav.MAV_MISSION_ACCEPTED
        assert commands_of(download_raw(c)) == commands_of(MISSION_ITEMS)


def test_client_that_stops_mid_upload_keeps_the_old_mission(tmp_path):
    with Sitl(tmp_path, sim=False) as s:
        c = connect(s.gcs_ports[0])
        assert upload_raw(c, MISSION_ITEMS).type == mav.MAV_MISSION_ACCEPTED
        other = MISSION_ITEMS[:3] + MISSION_ITEMS[4:]
        send_count(c, len(other))
        for i in range(2):
            r = recv(c, "MISSION_REQUEST_INT", 3)
            c.mav.send(other[r.seq].to_msg(1, 1))
        # silence: the vehicle re-requests every 250 ms (the mission-item timeout) and
        # gives up after 9 s (a try and 5 retries at the default timeout) without an item
        reqs = []
        t_stop = time.monotonic()
        end = time.monotonic() + 12
        ack = None
        while time.monotonic() < end and ack is None:
            m = recv(c, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 2)
            if m is not None and m.get_type() == "MISSION_ACK":
                ack = m
            elif m is not None:
                reqs.append((m.seq, m.get_type()))
        # the request for item 2, then its re-requests (legacy every other one, as
        # ArduPilot asks), until the cancel 9 s later
        assert {q for q, _ in reqs} == {2} and 25 <= len(reqs) <= 37, reqs
        assert abs(sum(k == "MISSION_REQUEST" for _, k in reqs) - len(reqs) / 2) <= 1, reqs
        assert ack is not None and ack.type == mav.MAV_MISSION_OPERATION_CANCELLED
        assert 8.5 < time.monotonic() - t_stop < 11
        assert commands_of(download_raw(c)) == commands_of(MISSION_ITEMS)


def test_upload_completes_through_20_percent_packet_loss(tmp_path):
    rng = random.Random(4)
    with Sitl(tmp_path, sim=False) as s:
        c = connect(s.gcs_ports[0])
        # each lost message costs a 1.5 s timeout on one side: 25 items take ~20 s
        big = MISSION_ITEMS[:3] + [Item(**{**MISSION_ITEMS[3].__dict__, "seq": i + 3}) for i in range(21)] + \
            [Item(**{**MISSION_ITEMS[-1].__dict__, "seq": 24})]
        up = Uploader(big, target_system=1, target_component=1, mission_type=MISSION)
        lost = sent = 0

        def lossy(msgs):
            nonlocal lost, sent
            for m in msgs:
                sent += 1
                if rng.random() < 0.2:
                    lost += 1
                else:
                    c.mav.send(m)
        lossy(up.start(time.monotonic()))
        end = time.monotonic() + 120
        while not up.done and time.monotonic() < end:
            m = c.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=0.05)
            now = time.monotonic()
            if m is not None and rng.random() >= 0.2:      # the way back loses too
                lossy(up.handle(m, now))
            lossy(up.tick(now))
        assert up.done and up.result == mav.MAV_MISSION_ACCEPTED and lost > 5
        assert len(download_raw(c)) == len(big)


def test_garbage_and_random_messages_do_not_stop_the_vehicle(tmp_path):
    rng = random.Random(7)
    with Sitl(tmp_path, speed="2") as s:
        c = connect(s.gcs_ports[0])
        arm_and_take_off(c, 8)
        # at 8 m first: take-off returns at 90 %, and on a loaded machine the climb's last
        # metre could still be under way after the junk (7.46 m seen in a full run)
        assert recv(c, "GLOBAL_POSITION_INT", 20, lambda m: abs(m.relative_alt - 8000) < 200) is not None
        sock = c.port
        addr = next(iter(c.clients))        # the autopilot's address
        for _ in range(300):
            sock.sendto(bytes(rng.randrange(256) for _ in range(rng.randint(1, 300))), addr)
        names = [n for n in dir(mav) if n.startswith("MAVLink_") and n.endswith("_message")]
        sent = 0
        for _ in range(300):
            cls = getattr(mav, rng.choice(names))
            if cls.msgname in ("COMMAND_LONG", "COMMAND_INT", "SET_MODE", "MISSION_CLEAR_ALL", "MISSION_COUNT",
                               "PARAM_SET", "SETUP_SIGNING", "SET_POSITION_TARGET_LOCAL_NED",
                               "SET_POSITION_TARGET_GLOBAL_INT", "MISSION_SET_CURRENT"):
                continue
            try:
                args = [_rand_field(rng, t, l) for t, l in zip(cls.fieldtypes, cls.array_lengths)]
                c.mav.send(cls(*args))
                sent += 1
            except Exception:
                pass
        assert sent > 100
        time.sleep(1.0)
        hb = recv(c, "HEARTBEAT", 3, lambda m: m.get_srcSystem() == 1)
        assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 4
        pos = recv(c, "GLOBAL_POSITION_INT", 3)
        assert abs(pos.relative_alt - 8000) < 500


def _rand_field(rng, t, n):
    def one():
        if t == "char":
            return b"x"
        if t in ("float", "double"):
            return rng.uniform(-100, 100)
        bits = int("".join(ch for ch in t if ch.isdigit()) or 8)
        return rng.randrange(0, 2 ** bits) if t.startswith("uint") else rng.randrange(-2 ** (bits - 1), 2 ** (bits - 1))
    if t == "char":
        return b"x" * max(n, 1)
    return [one() for _ in range(n)] if n else one()


def test_restart_restores_mission_fence_and_parameters(tmp_path):
    with Sitl(tmp_path, sim=False) as s:
        c = connect(s.gcs_ports[0])
        assert upload_raw(c, MISSION_ITEMS).type == 0
        assert upload_raw(c, FENCE_ITEMS, FENCE).type == 0
        c.mav.param_set_send(1, 1, b"AVD_MARGIN", 6.5, mav.MAV_PARAM_TYPE_REAL32)
        assert recv(c, "PARAM_VALUE", 3, lambda m: m.param_id == "AVD_MARGIN").param_value == 6.5
        s.stop_autopilot()
        c.close()
        s.start_autopilot()
        c = connect(s.gcs_ports[0])
        assert commands_of(download_raw(c)) == commands_of(MISSION_ITEMS)
        assert len(download_raw(c, FENCE)) == len(FENCE_ITEMS)
        c.mav.param_request_read_send(1, 1, b"AVD_MARGIN", -1)
        assert recv(c, "PARAM_VALUE", 3, lambda m: m.param_id == "AVD_MARGIN").param_value == 6.5


def test_signing_refuses_unsigned_and_accepts_signed(tmp_path):
    key = hashlib.sha256(b"uqh test key").digest()
    with Sitl(tmp_path, sim=False, extra_ap=["--signing-key", key.hex()]) as s:
        c = connect(s.gcs_ports[0])
        assert upload_raw(c, MISSION_ITEMS).type == mav.MAV_MISSION_DENIED
        assert command(c, mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_DENIED
        assert "unsigned" in recv(c, "STATUSTEXT", 3).text
        c.setup_signing(key, sign_outgoing=True)
        assert upload_raw(c, MISSION_ITEMS).type == mav.MAV_MISSION_ACCEPTED
        assert command(c, mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED
        hb = recv(c, "HEARTBEAT", 3, lambda m: m.get_srcSystem() == 1)
        assert hb.get_signed()


def test_several_ground_stations_at_once(tmp_path):
    from sitl import free_port, mavutil
    with Sitl(tmp_path, sim=False, gcs_ports=[free_port(), free_port()]) as s:
        a = connect(s.gcs_ports[0])
        b = connect(s.gcs_ports[1])            # a second --gcs link
        # a third station talks to the first link from its own port: it is served too
        vehicle = next(iter(a.clients))
        c = mavutil.mavlink_connection(f"udpout:{vehicle[0]}:{vehicle[1]}", source_system=253)
        try:
            c.mav.heartbeat_send(6, 8, 0, 0, 0)
            assert c.recv_match(type="HEARTBEAT", blocking=True, timeout=3) is not None
            assert command(c, 31999) == mav.MAV_RESULT_UNSUPPORTED
            assert command(b, 31998) == mav.MAV_RESULT_UNSUPPORTED
        finally:
            c.close()


def test_guided_goto_and_land(tmp_path):
    with Sitl(tmp_path, speed="max", scenario="paper-1") as s:
        c = connect(s.gcs_ports[0])
        arm_and_take_off(c, 10)
        lat, lon = ORIGIN.to_latlon(60, 60)
        c.mav.set_position_target_global_int_send(0, 1, 1, 6, 0b110111111000, int(lat * 1e7), int(lon * 1e7),
                                                  10, 0, 0, 0, 0, 0, 0, 0, 0)
        p = recv(c, "LOCAL_POSITION_NED", 60, lambda m: math.hypot(m.x - 60, m.y - 60) < 2 and
                 math.hypot(m.vx, m.vy) < 0.5)
        assert p is not None
        # and a local NED target
        c.mav.set_position_target_local_ned_send(0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                                 40.0, 70.0, -10.0, 0, 0, 0, 0, 0, 0, 0, 0)
        p = recv(c, "LOCAL_POSITION_NED", 60, lambda m: math.hypot(m.x - 40, m.y - 70) < 2 and
                 math.hypot(m.vx, m.vy) < 0.5)
        assert p is not None and abs(p.z + 10) < 1.0
        assert command(c, mav.MAV_CMD_NAV_LAND) == 0
        st = recv(c, "EXTENDED_SYS_STATE", 60, lambda m: m.landed_state == mav.MAV_LANDED_STATE_ON_GROUND)
        assert st is not None
        hb = recv(c, "HEARTBEAT", 5, lambda m: m.get_srcSystem() == 1)
        assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED


def test_too_many_items_is_no_space(tmp_path):
    with Sitl(tmp_path, sim=False) as s:
        c = connect(s.gcs_ports[0])
        send_count(c, 5000)
        assert recv(c, "MISSION_ACK", 3).type == mav.MAV_MISSION_NO_SPACE


def test_simulator_holds_its_state_through_an_autopilot_restart(tmp_path):
    with Sitl(tmp_path, speed="4") as s:
        c = connect(s.gcs_ports[0])
        before = arm_and_take_off(c, 5)
        s.stop_autopilot()
        c.close()
        time.sleep(1.0)          # the simulator waits, re-sending its step
        s.start_autopilot()
        c = connect(s.gcs_ports[0])
        after = recv(c, "LOCAL_POSITION_NED", 10)
        # sim time and the vehicle's state went on from where they were, not from 0
        assert after.time_boot_ms >= before.time_boot_ms
        assert -after.z > 3.0
        assert s.sim.poll() is None


def test_setup_signing_turns_signing_on(tmp_path):
    with Sitl(tmp_path, sim=False) as s:
        c = connect(s.gcs_ports[0])
        key = hashlib.sha256(b"set up over the link").digest()
        c.mav.setup_signing_send(1, 1, list(key), 0)
        assert recv(c, "STATUSTEXT", 3, lambda m: "signing on" in m.text) is not None
        assert command(c, mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_DENIED
        c.setup_signing(key, sign_outgoing=True)
        assert command(c, mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED
        # the key survives a restart (--storage)
        s.stop_autopilot()
        c.close()
        s.start_autopilot()
        c = connect(s.gcs_ports[0])
        assert command(c, mav.MAV_CMD_DO_SET_MODE, 1, 5) == mav.MAV_RESULT_DENIED


def test_a_lost_final_ack_is_sent_again():
    """The uploader repeats its last item when the MISSION_ACK is lost: it gets the ACK
    again instead of timing out on an upload that succeeded (sans-IO, no sockets)."""
    from autopilot.mavlink.missionproto import MissionServer

    class Store:
        def __init__(self):
            self.items = {MISSION: []}

        def items_of(self, mt):
            return self.items[mt]

        def commit(self, mt, items):
            self.items[mt] = list(items)
            return mav.MAV_MISSION_ACCEPTED, ""
    srv = MissionServer(Store())
    up = Uploader(MISSION_ITEMS, target_system=1, target_component=1, mission_type=MISSION)
    link = mav.MAVLink(None, 255, 190)

    def deliver(msgs, to, now, drop_acks=False):
        out = []
        for m in msgs:
            m2 = mav.MAVLink(None).parse_buffer(m.pack(link))[0]   # as received
            if to == "vehicle":
                out += [x for _, x in srv.handle(m2, "gcs", now)]
            else:
                if drop_acks and m2.get_type() == "MISSION_ACK":
                    continue
                out += up.handle(m2, now)
        return out
    now = 0.0
    to_vehicle = up.start(now)
    first_ack_dropped = False
    for _ in range(200):
        back = deliver(to_vehicle, "vehicle", now)
        drop = not first_ack_dropped and any(m.get_type() == "MISSION_ACK" for m in back)
        first_ack_dropped |= drop
        to_vehicle = deliver(back, "gcs", now, drop_acks=drop)
        if up.done:
            break
        if not to_vehicle:
            now += 1.6
            to_vehicle = up.tick(now)
    assert first_ack_dropped and up.done and up.result == mav.MAV_MISSION_ACCEPTED
