"""Telemetry as ArduCopter sends it (issue 10), in memory: every new message with real
values against the plant's truth and the stages' statuses, ArduCopter's stream groups
(REQUEST_DATA_STREAM, SRn_*) beside SET_MESSAGE_INTERVAL and per link, REQUEST_MESSAGE
for every message, TIMESYNC, SYSTEM_TIME, DO_SEND_BANNER, the reboot, SYSID_THISMAV,
and MAVLink FTP of the parameter file (decoded with MAVProxy's own decoder)."""
import json
import math
import struct
import zlib

import pytest

from autopilot.common.frames import GRAVITY_MPS2, GeoOrigin, yaw_enu_to_ned
from autopilot.common.messages import ImuSample, Measurement
from autopilot.endpoint import ftp as F
from autopilot.endpoint.parameters import pack_params, unpack_params
from autopilot.endpoint.server import VehicleServer
from autopilot.endpoint.storage import Storage
from autopilot.endpoint.streams import DEFAULT_RATES, GROUPS, isa_pressure_pa
from autopilot.flight import FlightStack
from autopilot.mavlink.dialect import mav
from autopilot.params import Params
from vehicle import Vehicle


def hover(alt=10.0, scenario="paper-2"):
    v = Vehicle(scenario)
    v.step(5)
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == mav.MAV_RESULT_ACCEPTED
    v.run_until(lambda: v.pos[2] > alt - 0.3, 30, "the climb")
    v.step(250 * 4)
    return v


def request(v, msgid):
    assert v.command(mav.MAV_CMD_REQUEST_MESSAGE, msgid) == mav.MAV_RESULT_ACCEPTED
    got = [m for m in v.inbox if m.get_msgId() == msgid]
    assert got, f"message {msgid} did not follow its ACK"
    return got[-1]


def test_request_message_serves_every_message_the_vehicle_streams():
    v = Vehicle()
    v.step(5)
    for mid in list(DEFAULT_RATES) + [mav.MAVLINK_MSG_ID_HEARTBEAT, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                      mav.MAVLINK_MSG_ID_SYSTEM_TIME, mav.MAVLINK_MSG_ID_SCALED_IMU,
                                      mav.MAVLINK_MSG_ID_ATTITUDE_TARGET, mav.MAVLINK_MSG_ID_RAW_IMU,
                                      mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT, mav.MAVLINK_MSG_ID_VIBRATION,
                                      mav.MAVLINK_MSG_ID_RC_CHANNELS, mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
                                      mav.MAVLINK_MSG_ID_SCALED_PRESSURE]:
        if mid in (mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, mav.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT,
                   mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, mav.MAVLINK_MSG_ID_OBSTACLE_DISTANCE,
                   mav.MAVLINK_MSG_ID_DISTANCE_SENSOR, mav.MAVLINK_MSG_ID_ADSB_VEHICLE):
            continue                       # need a target / a leg: below (a proximity scan: test_sensed.py)
        request(v, mid)
    # before a target exists: not yet available, as the spec says
    assert v.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED) == \
        mav.MAV_RESULT_TEMPORARILY_REJECTED


def test_ekf_status_report_tells_what_the_estimator_has():
    v = Vehicle()
    v.step(2)
    e = request(v, mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT)
    good = (mav.EKF_ATTITUDE | mav.EKF_VELOCITY_HORIZ | mav.EKF_VELOCITY_VERT | mav.EKF_POS_HORIZ_REL |
            mav.EKF_POS_HORIZ_ABS | mav.EKF_POS_VERT_ABS | mav.EKF_PRED_POS_HORIZ_REL | mav.EKF_PRED_POS_HORIZ_ABS)
    assert e.flags == good and not e.flags & mav.EKF_CONST_POS_MODE
    assert e.velocity_variance < 0.1 and e.pos_horiz_variance < 0.1      # noise-free: tiny residuals
    srv = v.server
    origin, srv.origin = srv.origin, None
    assert not request(v, mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT).flags & mav.EKF_PRED_POS_HORIZ_ABS
    srv.origin = origin
    m = srv.meas
    srv.on_measurement(Measurement(m.t + 0.004, m.x, m.y, m.z, pos_valid=False))
    f = request(v, mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT).flags
    assert f & mav.EKF_CONST_POS_MODE and f & mav.EKF_ATTITUDE and not f & mav.EKF_POS_HORIZ_ABS
    # and GPS_RAW_INT says no fix then
    assert request(v, mav.MAVLINK_MSG_ID_GPS_RAW_INT).fix_type == mav.GPS_FIX_TYPE_NO_FIX
    fresh = VehicleServer(FlightStack(Params()))
    assert fresh.streams.ekf_status().flags == mav.EKF_UNINITIALIZED


def test_servo_output_raw_is_the_motor_commands_and_rc_channels_the_transmitter():
    v = hover()
    s = request(v, mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW)
    pwm = v.flight.pwm
    servos = [s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw]
    assert all(abs(a - (1000 + 1000 * u)) <= 1 for a, u in zip(servos, pwm))
    assert 1000 < s.servo1_raw < 2000 and s.servo5_raw == 0 and s.port == 0
    rc = request(v, mav.MAVLINK_MSG_ID_RC_CHANNELS)      # the simulated transmitter (issue 17)
    assert rc.chancount == 18 and rc.chan1_raw == 1500 and rc.chan3_raw == 1100 and rc.rssi == 254


def test_position_and_attitude_targets_come_from_the_setpoints():
    v = hover(10.0)
    lp = request(v, mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED)
    tgt = v.flight.nav.target                                    # HoldAt after the climb
    assert (lp.x, lp.y) == pytest.approx((tgt.y_m, tgt.x_m), abs=1e-3)           # NED
    assert lp.z == pytest.approx(-v.flight.guidance.sp.z_m, abs=1e-3)
    assert lp.coordinate_frame == mav.MAV_FRAME_LOCAL_NED and lp.type_mask & 0b111 == 0
    gp = request(v, mav.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT)
    lat, lon = GeoOrigin(*v.home).to_latlon(tgt.x_m, tgt.y_m)
    assert gp.lat_int == round(lat * 1e7) and gp.lon_int == round(lon * 1e7)
    assert gp.alt == pytest.approx(v.home[2] + v.flight.guidance.sp.z_m, abs=1e-3)
    at = request(v, mav.MAVLINK_MSG_ID_ATTITUDE_TARGET)
    c = v.flight.control.status
    w, x, y, z = at.q
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert yaw == pytest.approx(yaw_enu_to_ned(c.psi_d), abs=1e-4)
    hover_share = 1.4 * GRAVITY_MPS2 / (4 * v.flight.p["VEH_KM"] * v.flight.p["VEH_UC_MAX"])
    assert at.thrust == pytest.approx(hover_share, rel=0.05)


def test_imu_pressure_and_vibration_derived_from_the_measurement_then_from_the_simulator():
    v = hover(10.0)
    raw = request(v, mav.MAVLINK_MSG_ID_RAW_IMU)
    assert raw.zacc == pytest.approx(-1000, abs=30) and abs(raw.xacc) < 30 and abs(raw.yacc) < 30   # mG
    assert abs(raw.xgyro) < 20 and abs(raw.zgyro) < 20                                           # mrad/s
    assert math.hypot(raw.xmag, raw.ymag) == pytest.approx(220, abs=5) and raw.zmag == pytest.approx(420, abs=5)
    sc = request(v, mav.MAVLINK_MSG_ID_SCALED_IMU)
    assert (sc.xacc, sc.zacc) == (raw.xacc, raw.zacc)
    pr = request(v, mav.MAVLINK_MSG_ID_SCALED_PRESSURE)
    assert pr.press_abs == pytest.approx(isa_pressure_pa(v.home[2] + v.pos[2]) / 100, abs=0.05)
    assert pr.press_abs == pytest.approx(988.2, abs=0.5)            # ISA at 210 m AMSL
    vib = request(v, mav.MAVLINK_MSG_ID_VIBRATION)
    assert max(vib.vibration_x, vib.vibration_y, vib.vibration_z) < 0.5       # a calm hover, noise-free
    # the simulator's ImuSample, once it comes, is what the messages carry
    for k in range(300):
        v.flight.set_imu(ImuSample(v.t + k * 0.004, 0.1, -0.2, -9.7 + (0.5 if k % 2 else -0.5), 0.01, 0.02, 0.03,
                                   95000.0, 21.5))
        v.server.streams.observe(v.server.meas)
    raw = request(v, mav.MAVLINK_MSG_ID_RAW_IMU)
    last_az = -9.7 + 0.5                                   # the last sample's (k = 299)
    want = [a * 1000 / GRAVITY_MPS2 for a in (0.1, -0.2, last_az)]          # milli-g
    assert all(abs(g - w) <= 1 for g, w in zip((raw.xacc, raw.yacc, raw.zacc), want))
    assert (raw.xgyro, raw.ygyro, raw.zgyro) == (10, 20, 30) and raw.temperature == 2150
    assert request(v, mav.MAVLINK_MSG_ID_SCALED_PRESSURE).press_abs == pytest.approx(950.0)
    assert request(v, mav.MAVLINK_MSG_ID_VIBRATION).vibration_z == pytest.approx(0.5, abs=0.1)


def test_system_time_timesync_and_the_banner():
    v = Vehicle()
    v.step(250)
    st = request(v, mav.MAVLINK_MSG_ID_SYSTEM_TIME)
    assert st.time_boot_ms == round(v.server.t_sim * 1000)
    assert st.time_unix_usec == pytest.approx(1.7e9 * 1e6, abs=2e6)
    v.send(mav.MAVLink_timesync_message(0, 123456789))
    ts = v.take("TIMESYNC")[0]
    assert ts.ts1 == 123456789 and ts.tc1 == pytest.approx(v.server.t_sim * 1e9, abs=1e3)
    v.send(mav.MAVLink_timesync_message(5, 6))            # a reply to someone: no answer
    assert not v.take("TIMESYNC")
    assert v.command(mav.MAV_CMD_DO_SEND_BANNER) == mav.MAV_RESULT_ACCEPTED
    texts = [t.text for t in v.take("STATUSTEXT")]
    assert texts[0].startswith("ArduCopter V4.6.0") and "(uqh " in texts[0] and "Frame: QUAD/PLUS" in texts


def rate(v, mtype, seconds=4.0):
    v.take(mtype)
    v.step(int(250 * seconds))
    return len(v.take(mtype)) / seconds


def test_request_data_stream_and_srn_parameters_set_the_groups(tmp_path):
    v = Vehicle(storage=tmp_path)
    v.step(250)
    assert rate(v, "ATTITUDE") == pytest.approx(10, abs=0.5)
    v.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_ALL, 2, 1))
    assert rate(v, "ATTITUDE") == pytest.approx(2, abs=0.5) and rate(v, "VFR_HUD") == pytest.approx(2, abs=0.5)
    v.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_EXTRA1, 20, 1))
    assert rate(v, "ATTITUDE") == pytest.approx(20, abs=0.5)
    v.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_POSITION, 5, 0))     # stop
    assert rate(v, "GLOBAL_POSITION_INT") == 0 and rate(v, "LOCAL_POSITION_NED") == 0
    v.send(mav.MAVLink_param_request_read_message(1, 1, b"SR0_EXTRA1", -1))
    assert v.take("PARAM_VALUE")[0].param_value == 20            # shown live ...
    assert not (tmp_path / "params.json").exists()              # ... not stored (ArduCopter)
    # SET_MESSAGE_INTERVAL overrides one message; a later group request replaces it
    assert v.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, 250000) == 0
    assert rate(v, "ATTITUDE") == pytest.approx(4, abs=0.5)
    v.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_EXTRA1, 8, 1))
    assert rate(v, "ATTITUDE") == pytest.approx(8, abs=0.5)
    # unknown stream ids and start_stop values change nothing
    v.send(mav.MAVLink_request_data_stream_message(1, 1, 77, 1, 1))
    v.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_EXTRA1, 1, 9))
    assert rate(v, "ATTITUDE") == pytest.approx(8, abs=0.5)
    # a stored SRn_* applies at boot
    (tmp_path / "params.json").write_text(json.dumps({"SR0_EXTRA1": 5, "SR0_EXTRA3": 4}))
    v2 = Vehicle(storage=tmp_path)
    v2.step(250)
    assert rate(v2, "ATTITUDE") == pytest.approx(5, abs=0.5)
    assert rate(v2, "EKF_STATUS_REPORT") == pytest.approx(4, abs=0.5)
    assert rate(v2, "VIBRATION") == pytest.approx(4, abs=0.5)


def test_streams_and_intervals_are_per_link():
    srv = VehicleServer(FlightStack(Params()), Storage(None))
    srv.add_link("a", 0)
    srv.add_link("b", 1)
    srv.flight.p.set("SR1_EXTRA1", 2)
    srv.streams.reset_rates()
    t = 0.0

    def count(seconds, mtype="ATTITUDE"):
        nonlocal t
        n = {"a": 0, "b": 0}
        for _ in range(int(seconds / 0.004)):
            t += 0.004
            srv.on_measurement(Measurement(t))
            for link, _peer, msg in srv.poll(t):
                if msg.get_type() == mtype:
                    n[link] += 1
        return {k: c / seconds for k, c in n.items()}
    assert count(2) == pytest.approx({"a": 10, "b": 2}, abs=0.6)
    cmd = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 30, 20000, 0, 0, 0, 0, 0)
    cmd._signed = False
    out = srv.handle(cmd, "b", "peer", t)
    assert out[0][2].result == mav.MAV_RESULT_ACCEPTED and out[0][0] == "b"
    assert count(2) == pytest.approx({"a": 10, "b": 50}, abs=0.6)


def test_reboot_rereads_storage_keeps_the_link_and_flies_again(tmp_path):
    v = Vehicle(storage=tmp_path)
    v.step(5)
    from test_endpoint import MISSION_ITEMS, upload
    assert upload(v, MISSION_ITEMS) == mav.MAV_MISSION_ACCEPTED
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == mav.MAV_RESULT_FAILED      # armed
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 2) == mav.MAV_RESULT_UNSUPPORTED  # shutdown
    old = v.flight
    (tmp_path / "params.json").write_text(json.dumps({"GD_KC": 0.4}))       # changed behind its back
    assert v.command(mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == mav.MAV_RESULT_ACCEPTED
    assert v.flight is old                                  # the ACK went out first
    seq_before = v.gcs.parse(v.sent_bytes[-1])[0].get_seq()
    v.poll()
    assert v.flight is not old and v.simport.flight is v.flight and v.flight.p["GD_KC"] == pytest.approx(0.4)
    assert v.flight.nav.mode.value == "STABILIZE" and len(v.flight.nav.mission) == len(MISSION_ITEMS) - 1
    texts = [t.text for t in v.take("STATUSTEXT")]
    assert any(t.startswith("ArduCopter V4.6.0") for t in texts)
    assert v.gcs.parse(v.sent_bytes[-1])[0].get_seq() != seq_before       # the link goes on
    v.step(5)
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == mav.MAV_RESULT_ACCEPTED
    v.run_until(lambda: v.pos[2] > 4.5, 20, "the climb after the reboot")


def test_sysid_thismav_applies_at_the_next_boot(tmp_path):
    flight = FlightStack(Params())
    srv = VehicleServer(flight, Storage(tmp_path), sysid=None)
    seen = []
    srv.on_sysid.append(seen.append)
    m = mav.MAVLink_param_set_message(1, 1, b"SYSID_THISMAV", 7, mav.MAV_PARAM_TYPE_INT32)
    m._signed = False
    srv.handle(m, "gcs", "peer", 0.0)
    assert srv.sysid == 1                                    # not before a reboot
    srv.request_reboot()
    srv.poll(1.0)
    assert srv.sysid == 7 and seen == [7]
    again = VehicleServer(FlightStack(Params()), Storage(tmp_path), sysid=None)
    assert again.sysid == 7
    explicit = VehicleServer(FlightStack(Params()), Storage(tmp_path), sysid=3)
    assert explicit.sysid == 3


# -- MAVLink FTP --------------------------------------------------------------------------
def ftp(v, op, seq=0, session=0, size=0, offset=0, data=b""):
    payload = struct.pack("<HBBBBBBI", seq, session, op, size, 0, 0, 0, offset) + data
    v.send(mav.MAVLink_file_transfer_protocol_message(0, 1, 1, list(payload.ljust(251, b"\0"))))
    out = []
    for m in v.take("FILE_TRANSFER_PROTOCOL"):
        p = bytes(m.payload)
        s, sess, opcode, sz, req, burst, _pad, ofs = struct.unpack_from("<HBBBBBBI", p)
        out.append(dict(seq=s, session=sess, opcode=opcode, size=sz, req=req, burst=burst, offset=ofs,
                        data=p[12:12 + sz]))
    return out


def fetch(v, name=b"@PARAM/param.pck", burst=239):
    r = ftp(v, F.OP_OPEN_RO, 0, 1, len(name), 0, name)
    assert r[0]["opcode"] == F.OP_ACK and r[0]["size"] == 4
    size = struct.unpack("<I", r[0]["data"])[0]
    parts = ftp(v, F.OP_BURST, 1, 1, burst, 0)
    assert all(p["opcode"] == F.OP_ACK for p in parts) and parts[-1]["burst"] == 1
    assert [p["seq"] for p in parts] == list(range(2, 2 + len(parts)))
    data = b"".join(p["data"] for p in parts)
    # (the next sequence number after the burst's last reply: a fixed one would repeat a
    # burst reply's once the table grows a block, and be answered as a re-sent request)
    assert ftp(v, F.OP_TERMINATE, parts[-1]["seq"] + 1, 1)[0]["opcode"] == F.OP_ACK
    return data, size


def test_ftp_serves_the_parameter_file_as_ardupilot_packs_it():
    from MAVProxy.modules.lib.param_ftp import ftp_param_decode
    v = Vehicle()
    v.send(mav.MAVLink_param_set_message(1, 1, b"GD_KC", 0.7, mav.MAV_PARAM_TYPE_REAL32))
    data, size = fetch(v)
    assert size == len(data) and data[:2] == struct.pack("<H", 0x671B)
    got = {n.decode(): val for n, val, _t in ftp_param_decode(data).params}       # MAVProxy's decoder
    p = v.flight.p
    assert set(got) == set(p.names()) and len(got) == len(p.names())
    for name in p.names():
        assert got[name] == pytest.approx(p[name], rel=1e-6, abs=1e-6), name
    # with defaults (MAVProxy asks ?withdefaults=1): changed ones carry their default
    data, _ = fetch(v, b"@PARAM/param.pck?withdefaults=1")
    pd = ftp_param_decode(data)
    assert dict((n.decode(), val) for n, val, _t in pd.defaults)["GD_KC"] == pytest.approx(1.0)
    # no value crosses a block of the read size (a re-read block is the same)
    for block in (239, 100, 64):
        raw = pack_params(p, Params(), block)
        assert unpack_params(raw) == unpack_params(pack_params(p, Params(), 239))
        i = 6
        for name, _val, _d in unpack_params(raw):
            while raw[i] == 0:
                i += 1
            size = {1: 1, 2: 2, 3: 4, 4: 4}[raw[i] & 0x0F]       # INT8, INT16, INT32, FLOAT
            end = i + 2 + ((raw[i + 1] >> 4) + 1) + size
            assert (end - size) // block == (end - 1) // block, (name, block)
            i = end


def test_ftp_reads_gaps_repeats_and_answers_everything_else_with_the_right_nak():
    v = Vehicle()
    name = b"@PARAM/param.pck"
    r = ftp(v, F.OP_OPEN_RO, 0, 2, len(name), 0, name)
    full = pack_params(v.flight.p, Params(), 239)
    # a gap read at an offset, then the same request again (its reply was "lost")
    a = ftp(v, F.OP_READ, 1, 2, 239, 239)
    b = ftp(v, F.OP_READ, 1, 2, 239, 239)
    assert a == b and a[0]["data"] == full[239:478] and a[0]["offset"] == 239
    assert ftp(v, F.OP_READ, 2, 2, 239, len(full) + 10)[0]["data"] == bytes([F.ERR_EOF])
    assert ftp(v, F.OP_OPEN_RO, 3, 2, len(name), 0, name)[0]["data"] == bytes([F.ERR_FAIL])   # already open
    ftp(v, F.OP_TERMINATE, 4, 2)
    assert ftp(v, F.OP_READ, 5, 2, 239, 0)[0]["data"] == bytes([F.ERR_NOT_FOUND])             # nothing open
    other = b"@SYS/threads.txt"
    assert ftp(v, F.OP_OPEN_RO, 6, 3, len(other), 0, other)[0]["data"] == bytes([F.ERR_NOT_FOUND])
    assert ftp(v, F.OP_CREATE, 7, 3, len(name), 0, name)[0]["data"] == bytes([F.ERR_PROTECTED])
    assert ftp(v, F.OP_REMOVE, 8, 3, len(name), 0, name)[0]["data"] == bytes([F.ERR_PROTECTED])
    assert ftp(v, 99, 9, 3)[0]["data"] == bytes([F.ERR_UNKNOWN])
    assert ftp(v, F.OP_LIST_TIME, 10, 3, 6, 0, b"@PARAM")[0]["data"] == bytes([F.ERR_UNKNOWN])
    assert ftp(v, F.OP_OPEN_RO, 11, 3, 0)[0]["data"] == bytes([F.ERR_INVALID_SIZE])
    lst = ftp(v, F.OP_LIST, 12, 3, 6, 0, b"@PARAM")[0]
    assert lst["opcode"] == F.OP_ACK and lst["data"] == f"Fparam.pck\t{len(full)}\0".encode()
    assert ftp(v, F.OP_LIST, 13, 3, 6, 1, b"@PARAM")[0]["data"] == bytes([F.ERR_EOF])
    crc = ftp(v, F.OP_CRC32, 14, 3, len(name), 0, name)[0]
    assert struct.unpack("<I", crc["data"])[0] == zlib.crc32(full)
    assert ftp(v, F.OP_RESET, 15, 3)[0]["opcode"] == F.OP_ACK
    # sessions: at most four open at a time
    for s in range(10, 14):
        assert ftp(v, F.OP_OPEN_RO, 20, s, len(name), 0, name)[0]["opcode"] == F.OP_ACK
    assert ftp(v, F.OP_OPEN_RO, 20, 30, len(name), 0, name)[0]["data"] == bytes([F.ERR_NO_SESSIONS])
    assert v.server.errors == 0


def test_autopilot_version_declares_ftp():
    v = Vehicle()
    v.step(3)
    av = request(v, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_FTP


def test_the_stream_groups_are_arducopters():
    assert mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT in GROUPS["EXTRA3"]
    assert mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW in GROUPS["RC_CHAN"] and mav.MAVLINK_MSG_ID_RC_CHANNELS in GROUPS["RC_CHAN"]
    assert mav.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT in GROUPS["EXT_STAT"]
    assert mav.MAVLINK_MSG_ID_RAW_IMU in GROUPS["RAW_SENS"] and mav.MAVLINK_MSG_ID_SCALED_PRESSURE in GROUPS["RAW_SENS"]


def test_battery_messages_carry_the_simulators_battery_once_it_sends_one():
    from autopilot.common.messages import BatteryState
    v = Vehicle()
    v.step(5)
    est = request(v, mav.MAVLINK_MSG_ID_BATTERY_STATUS)
    assert est.voltages[0] == pytest.approx(4200, abs=5)          # the estimate: 12.6 V full, 3 cells
    v.flight.set_battery(BatteryState(v.t, 11.1, 12.5, 1234.0, 61))
    b = request(v, mav.MAVLINK_MSG_ID_BATTERY_STATUS)
    assert b.voltages[:3] == [3700] * 3 and b.current_battery == 1250 and b.current_consumed == 1234
    assert b.battery_remaining == 61
    st = request(v, mav.MAVLINK_MSG_ID_SYS_STATUS)
    assert st.voltage_battery == 11100 and st.current_battery == 1250 and st.battery_remaining == 61
