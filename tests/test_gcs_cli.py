"""`uqh-gcs` as a user runs it: the main job, file formats round trips, the tlog,
bad input."""
import csv
import json
import math
import os
import subprocess
import sys
import time

import pytest

from autopilot.common.frames import GeoOrigin
from sitl import Sitl, free_port

pytestmark = pytest.mark.process

HOME = (48.6656, 6.1557, 200.0)
O = GeoOrigin(*HOME)


def gcs(*args, timeout=180, cwd=None):
    return subprocess.run([sys.executable, "-m", "groundstation.cli", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def one_line_error(p, needle):
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], p.stderr
    assert "Traceback" not in p.stderr


def rows(path):
    with open(path) as f:
        return list(csv.reader(f))


def test_fly_paper_1_at_max_speed(tmp_path):
    out = tmp_path / "rep"
    p = gcs("fly", "--speed", "max", "--out", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "goal_reached" in p.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "goal_reached" and s["reached_goal"] and not s["collided"]
    assert s["min_clearance_m"] >= 4.0 and s["xtrack_rms_last50_m"] <= 0.05
    for f in ("trajectory.csv", "path.png", "xtrack.png", "height.png", "flight.tlog"):
        assert (out / f).stat().st_size > 1000, f
    # mavlogdump reads the tlog
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "HEARTBEAT,STATUSTEXT",
                           str(out / "flight.tlog")], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, MAVLINK20="1"))
    assert dump.returncode == 0 and "HEARTBEAT" in dump.stdout and "Landed" in dump.stdout
    # the same flight as `uqh-sitl run` in one process (lockstep, same seed)
    run = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "uqh_sitl.cli", "run", "paper-1", "--out", str(run), "--no-plots"],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0
    a = {x[0]: x for x in rows(run / "trajectory.csv")[1:]}
    b = {x[0]: x for x in rows(out / "trajectory.csv")[1:]}
    common = [t for t in a if t in b]
    assert len(common) > 0.95 * len(a)
    assert max(abs(float(a[t][i]) - float(b[t][i])) for t in common for i in (1, 2, 3)) < 2e-4
    # the mode column too (it said STABILIZE for the take-off's first second; the ':avoid'
    # flag comes with the 10 Hz telemetry, so only the mode is compared)
    assert [a[t][12].split(":")[0] for t in common] == [b[t][12].split(":")[0] for t in common]
    # plot from the folder and from the tlog
    for src in (out, out / "flight.tlog"):
        pp = gcs("plot", str(src), "--out", str(tmp_path / ("p" + src.name)))
        assert pp.returncode == 0, pp.stderr
        assert (tmp_path / ("p" + src.name) / "path.png").exists()


def test_two_fly_runs_are_identical(tmp_path):
    outs, sums = [], []
    for k in range(2):
        out = tmp_path / f"r{k}"
        p = gcs("fly", "paper-2-noisy", "--seed", "3", "--out", str(out))
        assert p.returncode == 0, p.stderr
        outs.append(rows(out / "trajectory.csv"))
        sums.append(json.loads((out / "summary.json").read_text()))
    a, b = ({r[0]: r[1:4] for r in x[1:]} for x in outs)
    common = [t for t in a if t in b]
    assert len(common) > 0.95 * len(a) and all(a[t] == b[t] for t in common)
    # the figures of the flight, not of the wall clock: take-off and landing from the
    # simulator's truth at every step, as `uqh-sitl run` measures them
    keys = ("flight_time_s", "sim_time_s", "path_length_m", "time_to_goal_s", "min_clearance_m", "xtrack_rms_last50_m")
    assert [sums[0][k] for k in keys] == [sums[1][k] for k in keys]
    r = subprocess.run([sys.executable, "-m", "uqh_sitl.cli", "run", "paper-2-noisy", "--seed", "3", "--out",
                        str(tmp_path / "run"), "--no-plots"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    ref = json.loads((tmp_path / "run" / "summary.json").read_text())
    for k in ("flight_time_s", "sim_time_s", "path_length_m", "time_to_goal_s", "min_clearance_m"):
        assert sums[0][k] == pytest.approx(ref[k], abs=1e-3), k
    assert sums[0]["gd_ts_s"] == 0.5 and sums[0]["avd_margin_m"] == 5.0 and sums[0]["guidance_law"] == "paper"


PLAN = {
    "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
    "mission": {
        "version": 2, "firmwareType": 3, "vehicleType": 2, "cruiseSpeed": 15, "hoverSpeed": 5,
        "plannedHomePosition": [HOME[0], HOME[1], HOME[2]],
        "items": [
            {"type": "SimpleItem", "autoContinue": True, "command": 22, "doJumpId": 1, "frame": 3,
             "params": [0, 0, 0, None, *O.to_latlon(5, 20), 10], "AMSLAltAboveTerrain": None, "Altitude": 10, "AltitudeMode": 1},
            {"type": "SimpleItem", "autoContinue": True, "command": 16, "doJumpId": 2, "frame": 3,
             "params": [0, 3, 0, None, *O.to_latlon(100, 40), 10], "AMSLAltAboveTerrain": None, "Altitude": 10, "AltitudeMode": 1},
            {"type": "SimpleItem", "autoContinue": True, "command": 178, "doJumpId": 3, "frame": 2,
             "params": [1, 8, -1, 0, 0, 0, 0], "AMSLAltAboveTerrain": None, "Altitude": 0, "AltitudeMode": 1},
            {"type": "SimpleItem", "autoContinue": True, "command": 16, "doJumpId": 4, "frame": 3,
             "params": [0, 0, 0, None, *O.to_latlon(250, 150), 12], "AMSLAltAboveTerrain": None, "Altitude": 12, "AltitudeMode": 1},
            {"type": "SimpleItem", "autoContinue": True, "command": 21, "doJumpId": 5, "frame": 3,
             "params": [0, 0, 0, None, *O.to_latlon(250, 150), 0], "AMSLAltAboveTerrain": None, "Altitude": 0, "AltitudeMode": 1},
        ]},
    "geoFence": {"version": 2,
                 "polygons": [{"inclusion": False, "version": 1,
                               "polygon": [list(O.to_latlon(x, y)) for x, y in ((145, 65), (175, 65), (175, 95), (145, 95))]}],
                 "circles": [{"inclusion": False, "version": 1,
                              "circle": {"center": list(O.to_latlon(95, 60)), "radius": 8}}]},
    "rallyPoints": {"version": 2, "points": []},
}


def _items(plan):
    out = []
    for it in plan["mission"]["items"]:
        out.append((it["command"], it["frame"],
                    [None if v is None or (isinstance(v, float) and math.isnan(v)) else round(v, 7) for v in it["params"]]))
    return out


def _fence(plan):
    gf = plan["geoFence"]
    return ([(p["inclusion"], [[round(v, 7) for v in xy] for xy in p["polygon"]]) for p in gf["polygons"]],
            [(c["inclusion"], [round(v, 7) for v in c["circle"]["center"]], c["circle"]["radius"]) for c in gf["circles"]])


def test_plan_and_wpl_upload_download_round_trips(tmp_path):
    port = free_port()
    with Sitl(tmp_path / "st", scenario="paper-1", gcs_ports=[port]):
        url = f"udpin:127.0.0.1:{port}"
        f = tmp_path / "hand.plan"
        f.write_text(json.dumps(PLAN))
        p = gcs("upload", str(f), "--connect", url, "--timeout", "20")
        assert p.returncode == 0, p.stderr
        assert "4 mission items... " not in p.stdout and "verified" in p.stdout
        p = gcs("--connect", url, "download", "--out", str(tmp_path / "back.plan"))
        assert p.returncode == 0, p.stderr
        back = json.loads((tmp_path / "back.plan").read_text())
        assert _items(back) == _items(PLAN)
        assert _fence(back) == _fence(PLAN)
        # WPL, mission then fence
        wpl = tmp_path / "m.waypoints"
        lines = ["QGC WPL 110",
                 "0\t1\t0\t16\t0\t0\t0\t0\t48.6656000\t6.1557000\t200.000000\t1",
                 "1\t0\t3\t22\t0.000000\t0.000000\t0.000000\t0.000000\t0.0000000\t0.0000000\t15.000000\t1"]
        for i, (x, y) in enumerate([(0, 0), (80, 40), (250, 150)]):
            la, lo = O.to_latlon(x, y)
            lines.append(f"{i + 2}\t0\t3\t16\t0.000000\t2.000000\t0.000000\t0.000000\t{la:.7f}\t{lo:.7f}\t15.000000\t1")
        wpl.write_text("\n".join(lines) + "\n")
        assert gcs("upload", str(wpl), "--connect", url).returncode == 0
        assert gcs("download", "--out", str(tmp_path / "m2.waypoints"), "--what", "mission", "--connect", url).returncode == 0
        got = (tmp_path / "m2.waypoints").read_text().splitlines()
        assert got[0] == lines[0] and got[2:] == lines[2:]        # line 1 is home: where the vehicle is
        fw = tmp_path / "f.waypoints"
        fl = ["QGC WPL 110"]
        for i, (x, y) in enumerate(((145, 65), (175, 65), (175, 95))):
            la, lo = O.to_latlon(x, y)
            fl.append(f"{i}\t0\t5\t5002\t3.000000\t0.000000\t0.000000\t0.000000\t{la:.7f}\t{lo:.7f}\t0.000000\t1")
        fw.write_text("\n".join(fl) + "\n")
        assert gcs("upload", str(fw), "--connect", url).returncode == 0
        assert gcs("download", "--out", str(tmp_path / "f2.waypoints"), "--what", "fence", "--connect", url).returncode == 0
        assert (tmp_path / "f2.waypoints").read_text().splitlines() == fl
        # a scenario cannot hold this plan (no speed before the first waypoint, then an
        # acceptance radius): the YAML download says so and writes nothing
        assert gcs("upload", str(f), "--connect", url).returncode == 0
        one_line_error(gcs("download", "--out", str(tmp_path / "back.yaml"), "--connect", url),
                       "a scenario cannot hold mission item 2 (NAV_WAYPOINT: a scenario's mission has "
                       "DO_CHANGE_SPEED here)")
        assert not (tmp_path / "back.yaml").exists()
        # clear
        assert gcs("clear", "--what", "fence", "--connect", url).returncode == 0
        assert gcs("download", "--out", str(tmp_path / "none.plan"), "--connect", url).returncode == 0
        cleared = json.loads((tmp_path / "none.plan").read_text())
        assert cleared["geoFence"]["polygons"] == [] and len(cleared["mission"]["items"]) == 5
        # commands, params
        p = gcs("param", "get", "GD_KC", "--connect", url)
        assert p.returncode == 0 and p.stdout.split() == ["GD_KC", "1"]
        p = gcs("param", "set", "GD_KC", "1.5", "--connect", url)
        assert p.returncode == 0 and p.stdout.split() == ["GD_KC", "1.5"]
        p = gcs("--connect", url, "param", "list")
        assert p.returncode == 0 and "AVD_MARGIN" in p.stdout and len(p.stdout.splitlines()) > 60
        assert gcs("mode", "guided", "--connect", url).returncode == 0
        p = gcs("watch", "--duration", "1.5", "--connect", url)
        assert p.returncode == 0 and "GUIDED" in p.stdout
        # bad input against a live vehicle
        one_line_error(gcs("mode", "CIRCUS", "--connect", url), "CIRCUS")
        one_line_error(gcs("param", "get", "NO_SUCH", "--connect", url), "NO_SUCH")
        one_line_error(gcs("param", "set", "GD_KC", "1e9", "--connect", url), "GD_KC")
        # an INT8 parameter (ArduCopter's types): an integer, and a fraction is refused as such
        p = gcs("param", "set", "MOT_PWM_TYPE", "2", "--connect", url)
        assert p.returncode == 0 and p.stdout.split() == ["MOT_PWM_TYPE", "2"], p.stderr
        one_line_error(gcs("param", "set", "MOT_PWM_TYPE", "2.5", "--connect", url), "is an integer")
        bad = dict(PLAN, geoFence={"version": 2, "circles": [], "polygons": [
            {"inclusion": False, "version": 1, "polygon": [list(O.to_latlon(0, 50)), list(O.to_latlon(1, 50))]}]})
        f2 = tmp_path / "bad.plan"
        f2.write_text(json.dumps(bad))
        one_line_error(gcs("upload", str(f2), "--connect", url), "INVALID_PARAM1")


@pytest.mark.parametrize("name,text,needle", [
    ("missing.yaml", None, "no such file"),
    ("bad.yaml", "start: [5, 20\npath: :", "not valid YAML"),
    ("bad.plan", "{ not json", "not valid JSON"),
    ("bad.waypoints", "QGC WPL 110\n0\t1\t0\t16\n", "expected 12 fields"),
    ("other.waypoints", "hello\n", "not a QGC WPL"),
])
def test_bad_files_are_one_line_exit_2(tmp_path, name, text, needle):
    f = tmp_path / name
    if text is not None:
        f.write_text(text)
    one_line_error(gcs("upload", str(f), "--connect", f"udpin:127.0.0.1:{free_port()}", "--timeout", "1"), needle)


def test_no_vehicle_and_bad_fly_input(tmp_path):
    t0 = time.monotonic()
    one_line_error(gcs("arm", "--connect", f"udpin:127.0.0.1:{free_port()}", "--timeout", "1.5"), "no vehicle")
    assert time.monotonic() - t0 < 30
    one_line_error(gcs("fly", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o")), "no such file")
    assert not (tmp_path / "o").exists()
    one_line_error(gcs("fly", "--speed", "fast", "--out", str(tmp_path / "o")), "--speed")
    one_line_error(gcs("frobnicate"), "invalid choice")
    one_line_error(gcs("takeoff", "-5", "--connect", f"udpin:127.0.0.1:{free_port()}"), "takeoff")
    # nothing left running
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    assert str(tmp_path) not in ps


def test_vehicle_commands(tmp_path):
    port = free_port()
    # one uqh-gcs process per command takes seconds of sim time at --speed 4: keep the
    # vehicle from disarming by itself on the ground between `arm` and `takeoff`
    pfile = tmp_path / "params.yaml"
    pfile.write_text("DISARM_DELAY: 0\n")
    with Sitl(tmp_path / "st", scenario="paper-1", speed="4", gcs_ports=[port], extra_ap=["--params", str(pfile)]):
        url = f"udpin:127.0.0.1:{port}"
        one_line_error(gcs("start", "--connect", url, "--timeout", "20"), "mission start")   # no mission
        assert gcs("mode", "GUIDED", "--connect", url).returncode == 0
        for _ in range(20):           # until the simulator's first fix
            p = gcs("arm", "--connect", url)
            if p.returncode == 0:
                break
        assert p.returncode == 0 and "armed" in p.stdout
        assert gcs("takeoff", "6", "--connect", url).returncode == 0
        one_line_error(gcs("disarm", "--connect", url), "disarming refused")   # in the air
        p = gcs("watch", "--duration", "3", "--connect", url)
        assert "ARMED" in p.stdout
        assert gcs("rtl", "--connect", url).returncode == 0
        assert gcs("land", "--connect", url).returncode == 0
        assert gcs("disarm", "--force", "--connect", url).returncode == 0


@pytest.mark.parametrize("signame,rc,count", [("SIGINT", 130, 1), ("SIGTERM", 143, 1), ("SIGHUP", 129, 1),
                                              ("SIGINT", 130, 4), ("SIGTERM", 143, 4)])
def test_fly_stops_its_processes_and_removes_its_folder_on_ctrl_c_kill_and_hangup(tmp_path, signame, rc, count):
    """One vehicle, and a fleet of four (`--count 4`: SIGTERM is what `timeout` sends):
    no child left, no temporary folder."""
    import signal
    fleet = []
    if count > 1:
        from sitl import free_instances
        fleet = ["--count", str(count), "--instance", str(free_instances(count, 20 + os.getpid() % 40))]
    p = subprocess.Popen([sys.executable, "-m", "groundstation.cli", "fly", "--speed", "1", "--out",
                          str(tmp_path / "o"), *fleet], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    tree, folders = [], set()
    try:
        end = time.monotonic() + 60 + 30 * (count - 1)
        flying = set()
        while len(flying) < count:              # every vehicle flying
            assert time.monotonic() < end and p.poll() is None
            line = p.stderr.readline()
            if "progress" in line:
                flying.add(line.split(":")[0])
        tree = _descendants(p.pid)              # the simulators and autopilots (and their ground stations)
        # a fleet's one world: its hub, stopped with the rest
        hubs = [c for c in tree if "uqh_sitl.runner.worldhub" in open(f"/proc/{c}/cmdline").read()]
        assert len(hubs) == (0 if count == 1 else 1), tree
        pairs = [c for c in tree if _children(c) == [] and c not in hubs]
        assert len(pairs) == 2 * count and len(tree) == (2 if count == 1 else 3 * count + 1), tree
        args = [a for c in pairs for a in open(f"/proc/{c}/cmdline").read().split("\0")]
        folders = {a for a in args if "uqh-fly-" in a and "/" in a and not a.endswith(".csv")}
        assert len(folders) == count and all(os.path.isdir(f) for f in folders), folders
        p.send_signal(getattr(signal, signame))
        assert p.wait(30 + 10 * count) == rc
        assert signame.replace("SIGINT", "interrupted").replace("SIGTERM", "terminated").replace(
            "SIGHUP", "terminated") in p.stderr.read()
    finally:
        if p.poll() is None:
            p.kill()
    alive = [c for c in tree if _alive(c)]
    for c in alive:                              # do not leave them to the next test
        os.kill(c, signal.SIGKILL)
    assert alive == []
    assert not any(os.path.exists(f) for f in folders)


def _descendants(pid):
    out = []
    for c in _children(pid):
        out += [c, *_descendants(c)]
    return out


def _children(pid):
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(x) for x in out.split()]


def _alive(pid):
    """Running (not a zombie waiting to be reaped)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


# -- issue 10: nothing dropped silently ------------------------------------------------------------------
RALLY_WPL = "QGC WPL 110\n0\t0\t3\t5100\t0\t0\t0\t0\t{}\t{}\t30.000000\t0\n".format(*(f"{v:.7f}" for v in O.to_latlon(40, 40)))


def test_download_writes_what_a_wpl_mission_cannot_hold_beside_it(tmp_path):
    port = free_port()
    with Sitl(tmp_path / "st", scenario="paper-1", gcs_ports=[port]):
        url = f"udpin:127.0.0.1:{port}"
        p = gcs("upload", "paper-2", "--connect", url, "--timeout", "20")
        assert p.returncode == 0, p.stderr
        assert p.stdout.strip() == "uploaded and verified: 12 fence items, 5 mission items"
        out = tmp_path / "m.waypoints"
        p = gcs("download", "--out", str(out), "--connect", url)
        assert p.returncode == 0, p.stderr
        assert p.stdout.strip() == f"downloaded 5 mission items -> {out}, 12 fence items -> {tmp_path / 'm.fence.waypoints'}"
        assert sorted(f.name for f in tmp_path.glob("m*")) == ["m.fence.waypoints", "m.waypoints"]
        # both files load back as they were: clear, upload each, the vehicle has them again
        assert gcs("clear", "--connect", url).returncode == 0
        for f in ("m.fence.waypoints", "m.waypoints"):
            q = gcs("upload", str(tmp_path / f), "--connect", url)
            assert q.returncode == 0, q.stderr
        p = gcs("download", "--out", str(tmp_path / "again.waypoints"), "--connect", url)
        assert (tmp_path / "again.waypoints").read_text().splitlines()[1:] == out.read_text().splitlines()[1:]
        assert (tmp_path / "again.fence.waypoints").read_text() == (tmp_path / "m.fence.waypoints").read_text()


def test_a_rally_file_is_never_a_mission(tmp_path):
    """A WPL file holding only a rally point uploads as rally points, and the mission
    and fence stay as they were."""
    port = free_port()
    with Sitl(tmp_path / "st", scenario="paper-1", gcs_ports=[port]):
        url = f"udpin:127.0.0.1:{port}"
        assert gcs("upload", "paper-2", "--connect", url, "--timeout", "20").returncode == 0
        before = tmp_path / "before.plan"
        assert gcs("download", "--out", str(before), "--connect", url).returncode == 0
        r = tmp_path / "r.rally"
        r.write_text(RALLY_WPL)
        p = gcs("upload", str(r), "--connect", url)
        assert p.returncode == 0 and p.stdout.strip() == "uploaded and verified: 1 rally point"
        after = tmp_path / "after.plan"
        assert gcs("download", "--out", str(after), "--connect", url).returncode == 0
        a, b = json.loads(before.read_text()), json.loads(after.read_text())
        assert a["mission"] == b["mission"] and a["geoFence"] == b["geoFence"]
        assert len(b["rallyPoints"]["points"]) == 1


def test_rally_points_upload_and_download_as_rally(tmp_path):
    port = free_port()
    with Sitl(tmp_path / "st", scenario="paper-1", gcs_ports=[port]):
        url = f"udpin:127.0.0.1:{port}"
        r = tmp_path / "r.rally"
        r.write_text(RALLY_WPL)
        p = gcs("upload", str(r), "--connect", url, "--timeout", "20")
        assert p.returncode == 0, p.stderr
        assert gcs("download", "--out", str(tmp_path / "b.rally"), "--what", "rally", "--connect", url).returncode == 0
        from groundstation.formats import read_plan
        got, sent = read_plan(tmp_path / "b.rally").rally, read_plan(r).rally
        assert [(i.command, i.frame, i.x, i.y, i.z) for i in got] == [(i.command, i.frame, i.x, i.y, i.z) for i in sent]
        assert len(got) == 1


SCENARIO_3D = """name: three-d
start: [5, 20]
altitude: 12
speed: 8
path: [[0, 0], [100, 0, 20], {xy: [100, 100], speed: 4}, {xy: [0, 100], alt: 15, speed: 12}]
obstacles:
  - polygon: [[40, -10], [60, -10], [60, 10], [40, 10]]
  - circle: {center: [100, 50], radius: 6}
"""


def test_yaml_download_round_trips_start_altitudes_and_speeds(tmp_path):
    from uqh_sitl.scenarios.scenario import load_scenario
    port = free_port()
    src = tmp_path / "three-d.yaml"
    src.write_text(SCENARIO_3D)
    with Sitl(tmp_path / "st", scenario="paper-1", gcs_ports=[port]):
        url = f"udpin:127.0.0.1:{port}"
        p = gcs("upload", str(src), "--connect", url, "--timeout", "20")
        assert p.returncode == 0, p.stderr
        p = gcs("download", "--out", str(tmp_path / "back.yaml"), "--connect", url)
        assert p.returncode == 0, p.stderr
    a, b = load_scenario(src), load_scenario(tmp_path / "back.yaml")
    assert b.start == a.start and b.home == a.home and b.path == a.path          # start = the vehicle's home
    assert [b.waypoint_alt(i) for i in range(4)] == [12, 20, 12, 15]
    assert [b.waypoint_speed(i) for i in range(4)] == [8, 8, 4, 12]
    assert b.altitude == 12 and b.speed == 8
    assert [(type(o).__name__, getattr(o, "radius", None)) for o in b.obstacles] == [("Polygon", None), ("Circle", 6)]


ZURICH_SCENARIO = """name: zurich
home: {lat: 47.3769, lon: 8.5417, alt: 408}
start: [5, 20]
path: [[0, 0], [250, 150]]
obstacles:
  - polygon: [[145, 65], [175, 65], [175, 95], [145, 95]]
"""


def test_a_scenario_about_another_home_is_refused_unless_rebased(tmp_path):
    from uqh_sitl.scenarios.scenario import load_scenario
    port = free_port()
    z = tmp_path / "zurich.yaml"
    z.write_text(ZURICH_SCENARIO)
    with Sitl(tmp_path / "st", scenario="paper-1", gcs_ports=[port]):
        url = f"udpin:127.0.0.1:{port}"
        assert gcs("upload", "paper-2", "--connect", url, "--timeout", "20").returncode == 0
        p = gcs("upload", str(z), "--connect", url)
        one_line_error(p, "the scenario's home (47.376900, 8.541700, 408 m) is ")
        assert "km and +208.0 m in altitude from the vehicle's (48.665600, 6.155700, 200 m): pass --rebase" in p.stderr
        p = gcs("download", "--out", str(tmp_path / "kept.yaml"), "--connect", url)
        assert load_scenario(tmp_path / "kept.yaml").path == load_scenario("paper-2").path   # nothing uploaded
        p = gcs("upload", str(z), "--rebase", "--connect", url)
        assert p.returncode == 0, p.stderr
        p = gcs("download", "--out", str(tmp_path / "moved.yaml"), "--connect", url)
        moved = load_scenario(tmp_path / "moved.yaml")
        assert moved.home == (48.6656, 6.1557, 200.0) and moved.path == [(0, 0), (250, 150)]
        assert moved.obstacles[0].vertices == ((145, 65), (175, 65), (175, 95), (145, 95))
        assert gcs("download", "--out", str(tmp_path / "abs.plan"), "--connect", url).returncode == 0
        one_line_error(gcs("upload", str(tmp_path / "abs.plan"), "--rebase", "--connect", url), "absolute positions")


def test_param_list_into_head_ends_quietly(tmp_path):
    port = free_port()
    with Sitl(tmp_path / "st", scenario="paper-1", gcs_ports=[port]):
        url = f"udpin:127.0.0.1:{port}"
        assert gcs("param", "get", "GD_KC", "--connect", url, "--timeout", "20").returncode == 0
        sh = subprocess.run(f"{sys.executable} -m groundstation.cli --connect {url} param list | head -2",
                            shell=True, capture_output=True, text=True, timeout=60,
                            env=dict(os.environ, PYTHONPATH=os.getcwd()))
        assert len(sh.stdout.splitlines()) == 2
        assert sh.stderr == "", sh.stderr
        p = subprocess.run(["bash", "-c", f"set -o pipefail; {sys.executable} -m groundstation.cli --connect {url} "
                            f"param list | head -1; echo rc=${{PIPESTATUS[0]}}"], capture_output=True, text=True,
                           timeout=60)
        # 141 when head had gone before we wrote (as a command ended by SIGPIPE), 0 when
        # our lines were already in the pipe; never an error message
        assert p.stdout.splitlines()[-1] in ("rc=141", "rc=0") and p.stderr == "", p.stderr
        # a reader that has gone before the first line: the write meets a closed pipe
        p = subprocess.run(["bash", "-c", f"{sys.executable} -m groundstation.cli --connect {url} param list | true; "
                            f"echo rc=${{PIPESTATUS[0]}}"], capture_output=True, text=True, timeout=60)
        assert p.stdout.splitlines()[-1] == "rc=141" and p.stderr == "", (p.stdout, p.stderr)


def test_connect_urls_as_mavproxy_spells_them(tmp_path):
    port, listen = free_port(), free_port()
    with Sitl(tmp_path / "st", scenario="paper-1", gcs_ports=[port], extra_ap=["--gcs", f"udpin:127.0.0.1:{listen}"]):
        p = gcs("param", "get", "GD_KC", "--connect", f"udp:127.0.0.1:{port}", "--timeout", "20")
        assert p.returncode == 0 and p.stdout.split() == ["GD_KC", "1"], p.stderr
        # the vehicle listens: we send first (our heartbeat), it answers
        p = gcs("param", "get", "GD_KC", "--connect", f"udpout:127.0.0.1:{listen}", "--timeout", "20")
        assert p.returncode == 0 and p.stdout.split() == ["GD_KC", "1"], p.stderr
    one_line_error(gcs("arm", "--connect", "serial:/dev/ttyS0"), "expected udpin:HOST:PORT")
    one_line_error(gcs("arm", "--connect", "udpin:127.0.0.1:99999"), "udpin:127.0.0.1:99999")


@pytest.mark.parametrize("scheme", ["tcp", "tcpin"])
def test_connect_over_tcp(tmp_path, scheme):
    """tcp: we connect to the autopilot's tcpin server (ArduPilot SITL's 5760 style);
    tcpin: we listen and the autopilot connects to us."""
    port = free_port()
    ap_url = {"tcp": f"tcpin:127.0.0.1:{port}", "tcpin": f"tcp:127.0.0.1:{port}"}[scheme]
    cmd = [sys.executable, "-m", "groundstation.cli", "param", "get", "GD_KC", "--connect",
           f"{scheme}:127.0.0.1:{port}", "--timeout", "30"]
    if scheme == "tcpin":
        client = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    with Sitl(tmp_path / "st", scenario="paper-1", extra_ap=["--gcs", ap_url]):
        if scheme == "tcp":
            client = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            out, err = client.communicate(timeout=60)
        finally:
            if client.poll() is None:
                client.kill()
    assert client.returncode == 0 and out.split() == ["GD_KC", "1"], err


def test_tcp_to_nobody_is_one_line(tmp_path):
    port = free_port()          # nothing listens there
    one_line_error(gcs("arm", "--connect", f"tcp:127.0.0.1:{port}", "--timeout", "1"),
                   f"no vehicle at tcp:127.0.0.1:{port}")


# -- issue 8: fly --connect ------------------------------------------------------------------------------
def _ref(port):
    from groundstation.client import Gcs
    g = Gcs(f"udpin:127.0.0.1:{port}")
    g.connect(20)
    return g


def test_fly_connect_flies_a_running_vehicle_and_reports_it(tmp_path):
    port, ref_port = free_port(), free_port()
    out = tmp_path / "rep"
    # at 5x real time: the report's trajectory is the 50 Hz telemetry, and at --speed max a
    # slower machine's ground station drops most of it (369 of ~2400 rows here, also on the
    # round's first commit); the flight itself is the same at any speed (lockstep)
    with Sitl(tmp_path / "st", scenario="paper-2", speed="5", gcs_ports=[port, ref_port]):
        p = gcs("fly", "paper-2", "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "20", "--out", str(out),
                timeout=300)
        assert p.returncode == 0, p.stderr
        assert "goal_reached" in p.stdout and "matplotlib" not in p.stderr.lower()
        g = _ref(ref_port)
        try:
            g.pump(1.5)
            assert not g.armed()                      # landed and disarmed by itself
        finally:
            g.close()
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "goal_reached" and s["reached_goal"] and not s["collided"]
    # the same flight as `uqh-sitl run paper-2`, measured from telemetry (50 Hz samples)
    r = subprocess.run([sys.executable, "-m", "uqh_sitl.cli", "run", "paper-2", "--out", str(tmp_path / "run"),
                        "--no-plots"], capture_output=True, text=True, timeout=300)
    ref = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["flight_time_s"] == pytest.approx(ref["flight_time_s"], abs=0.15)
    assert s["min_clearance_m"] >= 4.0 and s["xtrack_rms_last50_m"] <= 0.1
    traj = rows(out / "trajectory.csv")
    assert 0.0 <= float(traj[1][0]) < 1.0 and len(traj) > 1000          # sim time from arming, 50 Hz
    assert any(r_[12].endswith(":avoid") for r_ in traj[1:])
    assert any(abs(float(r_[9])) > 0.1 for r_ in traj[1:])               # attitudes from ATTITUDE
    for f in ("path.png", "xtrack.png", "flight.tlog"):
        assert (out / f).stat().st_size > 1000, f


def test_fly_connect_refuses_an_armed_vehicle_and_one_without_position(tmp_path):
    port = free_port()
    with Sitl(tmp_path / "st", scenario="paper-1", speed="2", gcs_ports=[port]):
        url = f"udpin:127.0.0.1:{port}"
        assert gcs("mode", "GUIDED", "--connect", url, "--timeout", "20").returncode == 0
        for _ in range(20):
            if gcs("arm", "--connect", url).returncode == 0:
                break
        assert gcs("takeoff", "6", "--connect", url).returncode == 0
        p = gcs("fly", "paper-1", "--connect", url, "--out", str(tmp_path / "o"))
        one_line_error(p, "is armed (mode GUIDED)")
        assert not (tmp_path / "o").exists()
        w = gcs("watch", "--duration", "1.5", "--connect", url)
        assert "GUIDED" in w.stdout and "ARMED" in w.stdout            # untouched
    with Sitl(tmp_path / "st2", sim=False, gcs_ports=[port]):
        t0 = time.monotonic()
        p = gcs("fly", "paper-1", "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "20", "--out",
                str(tmp_path / "o2"))
        one_line_error(p, "reports no position")
        assert time.monotonic() - t0 < 60 and not (tmp_path / "o2").exists()
    one_line_error(gcs("fly", "paper-1", "--rebase", "--out", str(tmp_path / "o3")), "--rebase needs --connect")


WALLED = """name: walled
start: [0, 0]
path: [[0, 0], [100, 0]]
speed: 6
duration: 120
obstacles:
  - polygon: [[84, -16], [116, -16], [116, -12], [84, -12]]
  - polygon: [[84, 12], [116, 12], [116, 16], [84, 16]]
  - polygon: [[84, -12], [88, -12], [88, 12], [84, 12]]
  - polygon: [[112, -12], [116, -12], [116, 12], [112, 12]]
"""


def test_fly_connect_on_a_mission_it_cannot_fly_lands_the_vehicle_and_says_so(tmp_path):
    port, ref_port = free_port(), free_port()
    f = tmp_path / "walled.yaml"
    f.write_text(WALLED)
    with Sitl(tmp_path / "st", scenario=str(f), speed="max", gcs_ports=[port, ref_port]):
        p = gcs("fly", str(f), "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "20",
                "--out", str(tmp_path / "o"), timeout=300)
        assert p.returncode == 3, (p.stdout, p.stderr)
        assert "no_path" in p.stdout and "commanded LAND" in p.stderr
        g = _ref(ref_port)
        try:
            g.pump(1.5)
            assert g.mode_name() == "LAND" or not g.armed()
            assert g.param_get("WPNAV_SPEED")[0] == 1000.0      # cm/s: the scenario's 6 m/s was for the flight only
        finally:
            g.close()
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["outcome"] == "no_path"


def test_fly_connect_interrupted_commands_rtl(tmp_path):
    import signal
    port, ref_port = free_port(), free_port()
    with Sitl(tmp_path / "st", scenario="paper-2", speed="1", gcs_ports=[port, ref_port]):
        p = subprocess.Popen([sys.executable, "-m", "groundstation.cli", "fly", "paper-2", "--connect",
                              f"udpin:127.0.0.1:{port}", "--timeout", "20", "--out", str(tmp_path / "o")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            end = time.monotonic() + 90
            line = ""
            while "progress  25 %" not in line:           # well on the way
                assert time.monotonic() < end and p.poll() is None
                line = p.stderr.readline()
            p.send_signal(signal.SIGINT)
            assert p.wait(30) == 130
            err = p.stderr.read()
            assert "interrupted: commanded RTL: the vehicle returns to launch and lands" in err
        finally:
            if p.poll() is None:
                p.kill()
        g = _ref(ref_port)
        try:
            g.pump(1.5)
            assert g.armed() and g.mode_name() == "RTL"
        finally:
            g.close()


def test_an_upload_refused_halfway_puts_back_what_it_replaced(tmp_path):
    port = free_port()
    with Sitl(tmp_path / "st", scenario="paper-1", gcs_ports=[port]):
        url = f"udpin:127.0.0.1:{port}"
        assert gcs("upload", "paper-2", "--connect", url, "--timeout", "20").returncode == 0
        before = tmp_path / "before.plan"
        assert gcs("download", "--out", str(before), "--connect", url).returncode == 0
        bad = json.loads(json.dumps(PLAN))
        bad["mission"]["items"][1]["frame"] = 1          # MAV_FRAME_LOCAL_NED: the vehicle refuses it
        f = tmp_path / "half.plan"
        f.write_text(json.dumps(bad))
        p = gcs("upload", str(f), "--connect", url)
        one_line_error(p, "vehicle refused the mission: MAV_MISSION_UNSUPPORTED_FRAME")
        # the item that was refused, as the vehicle numbers it (home is 0), and its reason
        assert "at item 2 (items 0..5): item 2: frame 1" in p.stderr
        assert "the previous fence put back" in p.stderr
        after = tmp_path / "after.plan"
        assert gcs("download", "--out", str(after), "--connect", url).returncode == 0
        assert json.loads(after.read_text())["geoFence"] == json.loads(before.read_text())["geoFence"]
        assert json.loads(after.read_text())["mission"]["items"] == json.loads(before.read_text())["mission"]["items"]
        one_line_error(gcs("download", "--out", str(tmp_path / "x.kml"), "--connect", url), "unknown format .kml")


def test_watch_names_every_avoid_state():
    """`uqh-gcs watch` reads NAMED_VALUE_INT "avoid" as the autopilot sends it
    (autopilot/endpoint/streams.py: 1 detour, 2 no path, + SAFETY_ACTING while the safety
    layer limits): the safety layer's bit alone or with a detour is named too."""
    from autopilot.endpoint.streams import SAFETY_ACTING
    from groundstation.cli import avoid_label
    assert avoid_label(0) == ""
    assert avoid_label(1) == "AVOIDING" and avoid_label(2) == "NO PATH"
    assert avoid_label(SAFETY_ACTING) == "SAFETY LIMIT"
    assert avoid_label(1 | SAFETY_ACTING) == "AVOIDING SAFETY LIMIT"
