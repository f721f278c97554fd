"""The standard clients users connect, driven for real over loopback: MAVSDK 4.1
(native binding) and MAVProxy (through its stdin/stdout)."""
import math
import os
import queue
import shutil
import subprocess
import sys
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from autopilot.common.frames import GeoOrigin
from autopilot.mavlink.items import FENCE, obstacles_fence_items, scenario_mission_items
from groundstation.formats import wpl_text
from sitl import Sitl, connect, free_port, recv
from uqh_sitl.scenarios.scenario import load_scenario
from uqh_sitl.world.obstacles import World

pytestmark = pytest.mark.process


def test_mavsdk_uploads_flies_and_lands_paper_2(tmp_path):
    from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.geofence import FenceType, Geofence, GeofenceData, Point, Polygon
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
    from mavsdk.plugins.telemetry import LandedState, Telemetry

    log_subscribe(lambda *a: True)
    scn = load_scenario("paper-2")
    origin = GeoOrigin(*scn.home)
    items = scenario_mission_items(scn, origin)
    port = free_port()
    with Sitl(tmp_path, scenario="paper-2", speed="8", gcs_ports=[port]):
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            m.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = m.first_autopilot(15.0)
            assert system is not None, "MAVSDK found no autopilot"
            mission = MissionRaw(system)
            fence = Geofence(system)
            action = Action(system)
            tel = Telemetry(system)
            mission.upload_mission([MissionItem(it.seq, it.frame, it.command, it.current, it.autocontinue,
                                                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, 0)
                                    for it in items])
            polys = [Polygon([Point(*origin.to_latlon(*v)) for v in o.vertices], FenceType.EXCLUSION)
                     for o in scn.obstacles]
            fence.upload_geofence(GeofenceData(polys, []))
            down = mission.download_mission()
            wps = [(i.command, i.x, i.y) for i in down if i.command == 16 and i.seq != 0]   # 0 = home
            assert wps == [(i.command, i.x, i.y) for i in items if i.command == 16 and i.seq != 0]
            fdown = mission.download_geofence()
            want = obstacles_fence_items(scn.obstacles, origin)
            assert [(i.command, i.x, i.y) for i in fdown] == [(i.command, i.x, i.y) for i in want]
            track = []
            tel.subscribe_position(lambda p, _ud=None: track.append(origin.to_enu(p.latitude_deg, p.longitude_deg)))
            end = time.monotonic() + 20
            while True:        # the first arm may come before the simulator's first fix
                try:
                    action.arm()
                    break
                except Exception:
                    assert time.monotonic() < end, "arming refused for 20 s"
                    time.sleep(0.5)
            mission.start_mission()
            end = time.monotonic() + 90
            done = False
            while time.monotonic() < end:
                prog = mission.mission_progress()
                if prog.total and prog.current >= prog.total - 1 and tel.landed_state() == LandedState.ON_GROUND \
                        and not tel.armed():
                    done = True
                    break
                time.sleep(0.2)
            assert done, f"mission not finished: progress {mission.mission_progress()}"
        finally:
            m.destroy()
    assert len(track) > 50
    xs, ys = zip(*track)
    assert World(scn.obstacles).clearance(xs, ys).min() >= 4.0
    assert math.hypot(xs[-1] - 250, ys[-1] - 150) < 2.0


class MavProxy:
    """mavproxy.py as a child: commands on stdin, output lines matched on stdout."""

    def __init__(self, port, state_dir):
        exe = shutil.which("mavproxy.py") or os.path.join(os.path.dirname(sys.executable), "mavproxy.py")
        self.p = subprocess.Popen(
            [sys.executable, exe, f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={state_dir}",
             "--default-modules=log,signing,wp,rally,fence,ftp,param,arm,mode,cmdlong,misc,output"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=dict(os.environ, PYTHONUNBUFFERED="1"), cwd=state_dir)
        self.lines = queue.Queue()
        self.seen = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for ln in self.p.stdout:
            self.lines.put(ln.rstrip())

    def send(self, cmd):
        self.p.stdin.write(cmd + "\n")
        self.p.stdin.flush()

    def expect(self, text, timeout):
        end = time.monotonic() + timeout
        for ln in self.seen:
            if text in ln:
                self.seen.remove(ln)
                return ln
        while time.monotonic() < end:
            try:
                ln = self.lines.get(timeout=max(0.0, min(0.2, end - time.monotonic())))
            except queue.Empty:
                continue
            if text in ln:
                return ln
            self.seen.append(ln)
        raise AssertionError(f"MAVProxy never printed {text!r}; last lines: {self.seen[-8:]}")

    def close(self):
        try:
            self.p.stdin.close()
        except OSError:
            pass
        try:
            self.p.wait(10)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait(5)


def test_mavproxy_loads_files_gets_params_and_flies(tmp_path):
    scn = load_scenario("paper-1")
    origin = GeoOrigin(*scn.home)
    wp = tmp_path / "mission.txt"
    wp.write_text(wpl_text(scenario_mission_items(scn, origin)))
    fe = tmp_path / "fence.txt"
    fe.write_text(wpl_text(obstacles_fence_items(scn.obstacles, origin)))
    p_proxy, p_test = free_port(), free_port()
    with Sitl(tmp_path / "st", scenario="paper-1", speed="2", gcs_ports=[p_proxy, p_test]):
        mp = MavProxy(p_proxy, str(tmp_path))
        try:
            mp.expect("Detected vehicle", 20)
            t0 = time.monotonic()
            # the detected vehicle's parameters (MAVProxy also fetches for system 0 before
            # detection, saved as mav_0_1.parm), by MAVLink FTP, within 3 s
            line = mp.expect("parameters to", 3)
            while not line.endswith("mav.parm"):
                line = mp.expect("parameters to", 3 - (time.monotonic() - t0))
            assert time.monotonic() - t0 < 3
            mp.send("wp load " + str(wp))
            mp.expect("Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 15)
            mp.send("fence load " + str(fe))
            mp.expect("Got MISSION_ACK: TYPE_FENCE: ACCEPTED", 15)
            # a guidance gain set through MAVProxy takes effect: Kc = 0 gives no correction
            mp.send("param set GD_KC 0")
            c = connect(p_test)
            end = time.monotonic() + 10
            while True:          # MAVProxy sends the PARAM_SET in its own time
                c.mav.param_request_read_send(1, 1, b"GD_KC", -1)
                v = recv(c, "PARAM_VALUE", 1, lambda m: m.param_id == "GD_KC")
                if v is not None and v.param_value == 0.0:
                    break
                assert time.monotonic() < end, "GD_KC never became 0 on the vehicle"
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
            mp.send("mode AUTO")
            mp.expect("DO_SET_MODE: ACCEPTED", 10)
            # flying the leg for 6 s of sim time: with Kc = 0 it stays 14.6 m off the path
            # the follower on the leg (during the climb there is no leg, xtrack 0)
            nav = recv(c, "NAV_CONTROLLER_OUTPUT", 30, lambda m: m.xtrack_error < -10)
            start_t = recv(c, "ATTITUDE", 5).time_boot_ms
            errs = []
            while True:
                m = recv(c, ["NAV_CONTROLLER_OUTPUT", "ATTITUDE"], 5)
                if m.get_type() == "ATTITUDE":
                    if m.time_boot_ms - start_t > 6000:
                        break
                else:
                    errs.append(m.xtrack_error)
            assert nav is not None and errs
            assert all(-15.5 < e < -13.5 for e in errs), (min(errs), max(errs))
        finally:
            mp.close()



def _qgc_wpl(origin, rows):
    """A QGC WPL 110 file as QGC exports it: (command, frame, p1..p4, east, north, alt)."""
    lines = ["QGC WPL 110"]
    for i, (cmd, frame, p1, p2, p3, p4, e, n, alt) in enumerate(rows):
        lat, lon = origin.to_latlon(e, n) if (e, n) != (None, None) else (0.0, 0.0)
        lines.append("\t".join([str(i), "1" if i == 0 else "0", str(frame), str(cmd),
                                *(f"{p:.8f}" for p in (p1, p2, p3, p4)), f"{lat:.8f}", f"{lon:.8f}",
                                f"{alt:.6f}", "1"]))
    return "\n".join(lines) + "\n"


def test_mavproxy_wp_load_of_a_qgc_mission_with_yaw_roi_camera_and_a_rally_file(tmp_path):
    """The issue-10 client check: MAVProxy `wp load` of a QGC-made mission holding
    CONDITION_YAW, DO_SET_ROI_LOCATION, the legacy DO_SET_ROI and a camera trigger is
    accepted and stored item for item; `rally load` stores the rally point as rally (the
    mission untouched); `wp set 3` makes item 3 current."""
    scn = load_scenario("paper-1")
    origin = GeoOrigin(*scn.home)
    rel = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT
    rows = [(16, 0, 0, 0, 0, 0, 0.0, 0.0, 0.0),                 # home
            (22, rel, 0, 0, 0, 0, 0.0, 0.0, 10.0),              # NAV_TAKEOFF
            (115, 2, 90, 20, 1, 0, None, None, 0.0),            # CONDITION_YAW 90 deg at 20 deg/s
            (195, rel, 0, 0, 0, 0, 40.0, 40.0, 0.0),            # DO_SET_ROI_LOCATION
            (16, rel, 0, 2, 0, 0, 30.0, 0.0, 10.0),             # NAV_WAYPOINT
            (201, rel, 3, 0, 0, 0, 40.0, 40.0, 0.0),            # DO_SET_ROI (legacy), ROI_LOCATION mode
            (203, 2, 0, 0, 0, 0, None, None, 0.0),              # DO_DIGICAM_CONTROL (skipped when reached)
            (16, rel, 0, 2, 0, 0, 30.0, 30.0, 10.0),
            (20, 2, 0, 0, 0, 0, None, None, 0.0)]               # RTL
    wp = tmp_path / "qgc.waypoints"
    wp.write_text(_qgc_wpl(origin, rows))
    lat, lon = origin.to_latlon(-20.0, 10.0)
    rally = tmp_path / "rally.txt"
    rally.write_text(f"QGC WPL 110\n0\t0\t3\t5100\t0\t0\t0\t0\t{lat:.7f}\t{lon:.7f}\t30.000000\t1\n")
    p_proxy, p_test = free_port(), free_port()
    with Sitl(tmp_path / "st", scenario="paper-1", speed="2", gcs_ports=[p_proxy, p_test]):
        mp = MavProxy(p_proxy, str(tmp_path))
        try:
            mp.expect("Detected vehicle", 20)
            mp.send("wp load " + str(wp))
            mp.expect("Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 15)
            mp.send("rally load " + str(rally))
            mp.expect("Got MISSION_ACK: TYPE_RALLY: ACCEPTED", 15)
            c = connect(p_test)

            def download(mt):
                c.mav.mission_request_list_send(1, 1, mt)
                n = recv(c, "MISSION_COUNT", 5, lambda m: m.mission_type == mt).count
                out = []
                for i in range(n):
                    c.mav.mission_request_int_send(1, 1, i, mt)
                    out.append(recv(c, "MISSION_ITEM_INT", 5, lambda m, i=i: m.seq == i and m.mission_type == mt))
                c.mav.mission_ack_send(1, 1, 0, mt)
                return out

            items = download(0)
            assert [it.command for it in items[1:]] == [r[0] for r in rows[1:]]
            assert (items[2].param1, items[2].param2, items[2].param3) == (90, 20, 1)
            roi = items[3]
            assert abs(roi.x / 1e7 - origin.to_latlon(40.0, 40.0)[0]) < 2e-7
            rp = download(mav.MAV_MISSION_TYPE_RALLY)
            assert len(rp) == 1 and rp[0].command == 5100 and abs(rp[0].x / 1e7 - lat) < 2e-7
            assert len(download(0)) == len(rows)                 # the rally load left the mission
            mp.send("wp set 3")
            cur = recv(c, "MISSION_CURRENT", 10, lambda m: m.seq == 3)
            assert cur is not None
        finally:
            mp.close()
