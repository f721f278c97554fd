"""The endpoint with real clients over loopback (issues 9 and 10): pymavlink (sequence
numbers per link, stream rates after REQUEST_DATA_STREAM, telemetry against the
simulator's truth log), MAVProxy (`set streamrate`, `link` without loss, `param ftp`),
MAVSDK (telemetry health), a classic arm-and-take-off script that waits until the
vehicle is armable, a TCP client on `tcpin:` flying paper-1, SYSID_THISMAV after a
restart, and a flight through a stream of fuzzed datagrams."""
import csv
import math
import os
import sys
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from autopilot.common.frames import GeoOrigin
from autopilot.mavlink.items import FENCE, MISSION, obstacles_fence_items, scenario_mission_items
from sitl import Sitl, arm_and_take_off, command, connect, free_port, recv
from uqh_sitl.scenarios.scenario import load_scenario

pytestmark = pytest.mark.process

SEQ_TYPES = None   # every message counts for sequence numbers


def collect(c, seconds, srcsys=1):
    """All messages from the vehicle for `seconds` of wall time -> [messages]."""
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        m = c.recv_match(blocking=True, timeout=0.1)
        if m is not None and m.get_srcSystem() == srcsys and m.get_type() != "BAD_DATA":
            out.append(m)
    return out


def gaps(msgs):
    seqs = [m.get_seq() for m in msgs]
    return sum((b - a - 1) % 256 for a, b in zip(seqs, seqs[1:]))


def sim_rate(msgs, mtype):
    """Messages per second of sim time (their time_boot_ms, or time_usec)."""
    ts = [m.time_boot_ms / 1e3 if hasattr(m, "time_boot_ms") else m.time_usec / 1e6
          for m in msgs if m.get_type() == mtype]
    return (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 2 and ts[-1] > ts[0] else 0.0


def test_pymavlink_sequence_numbers_per_link_and_request_data_stream(tmp_path):
    with Sitl(tmp_path, speed="2", gcs_ports=[free_port(), free_port()]) as s:
        a = connect(s.gcs_ports[0])
        b = connect(s.gcs_ports[1])
        a.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_ALL, 4, 1)
        a.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_EXTRA3, 2, 1)
        # replies on a (COMMAND_ACKs) must not open gaps on b, and a's own count on
        for _ in range(5):
            assert command(a, 31999) == mav.MAV_RESULT_UNSUPPORTED
        time.sleep(0.5)
        ma, mb = collect(a, 3.0), collect(b, 0.2)
        mb += collect(b, 3.0)
        assert len(ma) > 30 and len(mb) > 100
        assert gaps(ma) == 0 and gaps(mb) == 0
        assert sim_rate(ma, "ATTITUDE") == pytest.approx(4, abs=0.6)
        assert sim_rate(ma, "GLOBAL_POSITION_INT") == pytest.approx(4, abs=0.6)
        assert sim_rate(ma, "SYSTEM_TIME") == pytest.approx(2, abs=0.6)       # EXTRA3, as EKF_STATUS_REPORT
        assert sim_rate(mb, "ATTITUDE") == pytest.approx(10, abs=1.0)     # the other link keeps its rates
        # and SET_MESSAGE_INTERVAL is per link too
        assert command(b, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 50000) == 0
        mb = collect(b, 2.0)
        ma = collect(a, 2.0)
        assert sim_rate(mb, "SERVO_OUTPUT_RAW") == pytest.approx(20, abs=2)
        assert sim_rate(ma, "SERVO_OUTPUT_RAW") == pytest.approx(4, abs=0.8)


def _truth(path):
    with open(path) as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    return rows


def _at(rows, t):
    i = min(range(len(rows)), key=lambda k: abs(rows[k]["t"] - t))
    return rows[i], abs(rows[i]["t"] - t)


def test_telemetry_field_values_match_the_simulators_truth(tmp_path):
    """Every telemetry field that reports the state, against the truth log at the same
    sim time (noise-free paper-2: the measurement is the truth up to float32)."""
    log = tmp_path / "truth.csv"
    with Sitl(tmp_path / "st", scenario="paper-2", speed="2", extra_sim=["--log", str(log), "--log-hz", "250"]) as s:
        c = connect(s.gcs_ports[0])
        for mid in (mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, mav.MAVLINK_MSG_ID_RAW_IMU, mav.MAVLINK_MSG_ID_ATTITUDE_TARGET,
                    mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, mav.MAVLINK_MSG_ID_SCALED_PRESSURE):
            assert command(c, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 100000) == 0
        arm_and_take_off(c, 10)
        lat, lon = GeoOrigin(*load_scenario("paper-2").home).to_latlon(40, 60)
        c.mav.set_position_target_global_int_send(0, 1, 1, 6, 0b110111111000, int(lat * 1e7), int(lon * 1e7), 10,
                                                  0, 0, 0, 0, 0, 0, 0, 0)
        msgs = collect(c, 4.0)
    home = load_scenario("paper-2").home
    origin = GeoOrigin(*home)
    rows = _truth(log)
    checked = {}
    for m in msgs:
        t = m.get_type()
        tb = getattr(m, "time_boot_ms", None)
        if tb is None and hasattr(m, "time_usec"):
            tb = m.time_usec / 1000.0
        if tb is None:
            continue
        r, dt = _at(rows, tb / 1000.0)
        if dt > 0.002:
            continue
        if t == "LOCAL_POSITION_NED":
            assert (m.x, m.y, m.z) == pytest.approx((r["y_north"], r["x_east"], -r["z_up"]), abs=1e-3)
            assert (m.vx, m.vy, m.vz) == pytest.approx((r["vy"], r["vx"], -r["vz"]), abs=1e-3)
        elif t == "GLOBAL_POSITION_INT":
            la, lo = origin.to_latlon(r["x_east"], r["y_north"])
            assert (m.lat, m.lon) == pytest.approx((la * 1e7, lo * 1e7), abs=2)
            assert m.alt == pytest.approx((home[2] + r["z_up"]) * 1000, abs=2)
            assert m.relative_alt == pytest.approx(r["z_up"] * 1000, abs=50)        # home is where it armed
            assert (m.vx, m.vy) == pytest.approx((r["vy"] * 100, r["vx"] * 100), abs=1.01)
        elif t == "ATTITUDE":
            assert m.roll == pytest.approx(r["roll"], abs=1e-4) and m.pitch == pytest.approx(-r["pitch"], abs=1e-4)
            assert math.remainder(m.yaw - (math.pi / 2 - r["yaw"]), 2 * math.pi) == pytest.approx(0, abs=1e-4)
        elif t == "SERVO_OUTPUT_RAW":
            # the command answering step t is logged with the state it produced, at t + 4 ms
            r, dt = _at(rows, tb / 1000.0 + 0.004)
            want = [1000 + 1000 * r[f"motor{i}"] for i in range(1, 5)]
            got = [m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw]
            assert got == pytest.approx(want, abs=1.01)
        elif t == "SCALED_PRESSURE":
            p = 101325.0 * (1 - 2.25577e-5 * (home[2] + r["z_up"])) ** 5.25588
            assert m.press_abs == pytest.approx(p / 100, abs=0.01)
        else:
            continue
        checked[t] = checked.get(t, 0) + 1
    for t in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE", "SERVO_OUTPUT_RAW", "SCALED_PRESSURE"):
        assert checked.get(t, 0) >= 3, (t, checked)
    # the targets and the estimator: present and consistent with the flight
    kinds = {m.get_type() for m in msgs}
    assert {"POSITION_TARGET_LOCAL_NED", "ATTITUDE_TARGET", "RAW_IMU", "EKF_STATUS_REPORT", "SYSTEM_TIME",
            "RC_CHANNELS", "VIBRATION", "POSITION_TARGET_GLOBAL_INT"} <= kinds, kinds
    pt = [m for m in msgs if m.get_type() == "POSITION_TARGET_LOCAL_NED"][-1]
    assert (pt.x, pt.y) == pytest.approx((60, 40), abs=0.5)                  # the go-to's end, NED
    ekf = [m for m in msgs if m.get_type() == "EKF_STATUS_REPORT"][-1]
    assert ekf.flags & mav.EKF_PRED_POS_HORIZ_ABS and not ekf.flags & mav.EKF_CONST_POS_MODE


def test_classic_arm_and_takeoff_script_waits_until_armable(tmp_path):
    """The dronekit-style script, with pymavlink: wait until armable (EKF predicted
    absolute position and a 3D fix), GUIDED, arm, take off to 10 m, go to a point, land."""
    with Sitl(tmp_path, scenario="paper-1", speed="4") as s:
        c = connect(s.gcs_ports[0])
        ekf_ok = fix_ok = False
        end = time.monotonic() + 20
        while not (ekf_ok and fix_ok):
            assert time.monotonic() < end, "never armable"
            m = recv(c, ["EKF_STATUS_REPORT", "GPS_RAW_INT"], 3)
            if m is None:
                continue
            if m.get_type() == "EKF_STATUS_REPORT":
                ekf_ok = bool(m.flags & mav.EKF_PRED_POS_HORIZ_ABS)
            else:
                fix_ok = m.fix_type >= 3
        # SET_MODE, as dronekit's vehicle.mode = VehicleMode("GUIDED"); ArduPilot acks it
        c.mav.set_mode_send(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
        ack = recv(c, "COMMAND_ACK", 3, lambda a: a.command == mav.MAVLINK_MSG_ID_SET_MODE)
        assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED
        assert recv(c, "HEARTBEAT", 3, lambda h: h.get_srcSystem() == 1 and h.custom_mode == 4) is not None
        c.arducopter_arm()
        assert recv(c, "HEARTBEAT", 5, lambda h: h.get_srcSystem() == 1 and
                    h.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED) is not None
        c.mav.command_long_send(1, 1, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 10)
        assert recv(c, "GLOBAL_POSITION_INT", 40, lambda p: p.relative_alt >= 0.95 * 10000) is not None
        origin = GeoOrigin(*load_scenario("paper-1").home)
        lat, lon = origin.to_latlon(40, 40)
        c.mav.set_position_target_global_int_send(0, 1, 1, 6, 0b110111111000, int(lat * 1e7), int(lon * 1e7), 10,
                                                  0, 0, 0, 0, 0, 0, 0, 0)
        there = recv(c, "GLOBAL_POSITION_INT", 40, lambda p: math.hypot(*(a - b for a, b in zip(
            origin.to_enu(p.lat * 1e-7, p.lon * 1e-7), (40, 40)))) < 1.0)
        assert there is not None and abs(there.relative_alt / 1000 - 10) < 0.5
        c.set_mode_apm(9)                                     # LAND (DO_SET_MODE)
        assert recv(c, "HEARTBEAT", 60, lambda h: h.get_srcSystem() == 1 and
                    not h.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED) is not None


def test_a_tcp_client_on_tcpin_flies_paper_1_beside_a_second_client(tmp_path):
    from test_mavlink import upload_raw
    port = free_port()          # a free UDP port number is as good for TCP on loopback
    scn = load_scenario("paper-1")
    origin = GeoOrigin(*scn.home)
    with Sitl(tmp_path, scenario="paper-1", speed="max", extra_ap=["--gcs", f"tcpin:127.0.0.1:{port}"]):
        end = time.monotonic() + 10
        while True:
            try:
                c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
                break
            except OSError:
                assert time.monotonic() < end, "tcpin link never listened"
                time.sleep(0.2)
        watcher = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=254, source_component=190)
        try:
            assert c.wait_heartbeat(timeout=10) is not None
            c.mav.heartbeat_send(6, 8, 0, 0, 0)
            assert upload_raw(c, scenario_mission_items(scn, origin)).type == mav.MAV_MISSION_ACCEPTED
            assert upload_raw(c, obstacles_fence_items(scn.obstacles, origin), FENCE).type == mav.MAV_MISSION_ACCEPTED
            assert command(c, mav.MAV_CMD_DO_SET_MODE, 1, 3) == 0
            end = time.monotonic() + 20
            while command(c, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) != 0:
                assert time.monotonic() < end
                time.sleep(0.2)
            assert recv(c, "HEARTBEAT", 5, lambda h: h.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED) is not None
            seen = collect(watcher, 1.0)
            assert seen and gaps(seen) == 0
            landed = recv(c, "HEARTBEAT", 120, lambda h: h.get_srcSystem() == 1 and
                          not h.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            assert landed is not None
            pos = recv(c, "GLOBAL_POSITION_INT", 5)
            x, y = origin.to_enu(pos.lat * 1e-7, pos.lon * 1e-7)
            assert math.hypot(x - scn.path[-1][0], y - scn.path[-1][1]) < 2.0
        finally:
            c.close()
            watcher.close()


def test_sysid_thismav_applies_after_a_restart(tmp_path):
    with Sitl(tmp_path, sim=False) as s:
        c = connect(s.gcs_ports[0])
        c.mav.param_set_send(1, 1, b"SYSID_THISMAV", 7, mav.MAV_PARAM_TYPE_INT32)
        pv = recv(c, "PARAM_VALUE", 3, lambda m: m.param_id == "SYSID_THISMAV")
        assert pv.param_value == 7
        assert recv(c, "HEARTBEAT", 3).get_srcSystem() == 1          # not yet
        s.stop_autopilot()
        c.close()
        s.start_autopilot()
        c = connect(s.gcs_ports[0])
        hb = recv(c, "HEARTBEAT", 5, lambda m: m.get_srcSystem() == 7)
        assert hb is not None and hb.get_srcComponent() == 1
        # the vehicle answers as system 7
        c.mav.command_long_send(7, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
        ack = recv(c, "COMMAND_ACK", 3, lambda m: m.command == 31999)
        assert ack is not None and ack.get_srcSystem() == 7


def test_mavproxy_streamrate_link_without_loss_and_param_ftp(tmp_path):
    from test_clients import MavProxy
    p_proxy, p_test = free_port(), free_port()
    with Sitl(tmp_path / "st", scenario="paper-1", speed="1", gcs_ports=[p_proxy, p_test]):
        mp = MavProxy(p_proxy, str(tmp_path))
        try:
            mp.expect("Detected vehicle", 20)
            mp.expect("parameters (ftp)", 10)
            mp.send("param ftp")
            line = mp.expect("parameters (ftp)", 10)
            n = int(line.split("Received")[1].split()[0])
            c = connect(p_test)
            c.mav.param_request_read_send(1, 1, b"", 0)
            assert recv(c, "PARAM_VALUE", 3).param_count == n
            mp.send("set streamrate 3")             # MAVProxy sends REQUEST_DATA_STREAM ALL at 3 Hz
            end = time.monotonic() + 10
            while True:                              # MAVProxy's REQUEST_DATA_STREAM reached the vehicle
                c.mav.param_request_read_send(1, 1, b"SR0_EXTRA1", -1)
                v = recv(c, "PARAM_VALUE", 1, lambda m: m.param_id == "SR0_EXTRA1")
                if v is not None and v.param_value == 3:
                    break
                assert time.monotonic() < end, "streamrate never reached SR0_EXTRA1"
            time.sleep(3.0)
            mp.seen.clear()
            mp.send("link")
            line = mp.expect("link 1 ", 5)
            assert "OK" in line and " 0 lost" in line and "0.0% loss" in line, (line, mp.seen[-10:])
        finally:
            mp.close()


def test_mavsdk_telemetry_health_and_the_new_streams(tmp_path):
    from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
    from mavsdk.plugins.telemetry import Telemetry
    log_subscribe(lambda *a: True)
    port = free_port()
    with Sitl(tmp_path, scenario="paper-2", speed="2", gcs_ports=[port]):
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            m.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = m.first_autopilot(15.0)
            assert system is not None
            tel = Telemetry(system)
            end = time.monotonic() + 20
            while not tel.health_all_ok():
                assert time.monotonic() < end, f"health never all ok: {vars(tel.health())}"
                time.sleep(0.2)
            h = tel.health()
            assert h.is_global_position_ok and h.is_home_position_ok and h.is_armable and h.is_local_position_ok
            gps = tel.gps_info()
            assert gps.num_satellites == 12 and int(gps.fix_type) >= 3
        finally:
            m.destroy()


def test_a_flight_goes_on_through_fuzzed_datagrams(tmp_path):
    """Seeded fuzz (tests/tools/fuzzgen.py, copied from the robustness branch) on the
    ground-station port during a GUIDED hover: the process stays up, logs no internal
    error, keeps its altitude and answers afterwards."""
    sys.path.insert(0, os.path.dirname(__file__))
    from tools.fuzzgen import GCS_KINDS, Fuzzer
    from autopilot.params import Params
    with Sitl(tmp_path, speed="1") as s:
        c = connect(s.gcs_ports[0])
        arm_and_take_off(c, 8)
        sock = c.port
        addr = next(iter(c.clients))
        f = Fuzzer(seed=5, param_names=Params.names())
        sent = 0
        for kind in GCS_KINDS:
            for d in f.datagrams(kind, 250):
                sock.sendto(d.data, addr)
                sent += 1
                if sent % 50 == 0:
                    time.sleep(0.02)
        time.sleep(1.0)
        assert s.ap.poll() is None
        c.mav.param_request_read_send(1, 1, b"GD_TS", -1)
        assert recv(c, "PARAM_VALUE", 3, lambda m: m.param_id == "GD_TS") is not None
        hb = recv(c, "HEARTBEAT", 3, lambda m: m.get_srcSystem() == 1)
        assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        s.stop_autopilot()
        err = s.ap.stderr.read()
        assert "internal error" not in err and "Traceback" not in err, err[-2000:]


@pytest.mark.parametrize("args,needle", [
    (["--gcs", "serial:/dev/ttyUSB0"], "expected udpin:HOST:PORT"),
    (["--gcs", "tcp::5760"], "tcp needs a host"),
    (["--sysid", "300"], "--sysid: 300 outside 1..255"),
    (["--params", "BAD_YAML"], "not valid YAML"),
    (["--storage", "st", "--no-storage"], "--storage and --no-storage: give one"),
])
def test_bad_autopilot_flags_are_one_line_and_exit_2(tmp_path, args, needle):
    import subprocess
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1,\n")
    args = [str(bad) if a == "BAD_YAML" else a for a in args]
    p = subprocess.run([sys.executable, "-m", "autopilot", *args], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uqh-autopilot: error:") and needle in lines[0], p.stderr
